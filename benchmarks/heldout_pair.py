"""The paired held-out proof of `quadftc tune` for any gain set: a tune config's held-out campaign flown with its
initial gains and with GAINS (a gains file's table of the tuned group, or a gradient-free baseline's result in a tune
folder's baselines.json), then paired run by run as report.md pairs the tuned gains (tune/proof.py), with the
held-out mean cost (deployed sign).

    python benchmarks/heldout_pair.py tune_paper_long RUN_DIR/baselines.json:cmaes [--out DIR]

Writes DIR/heldout/{initial,tuned}/ (resumable campaigns) and DIR/pair.json; prints the headline numbers.
"""

import argparse
import json
import os
import tomllib

import jax
import numpy as np

from quadftc_jax import configs
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.pytree import replace
from quadftc_jax.tune import tconfig
from quadftc_jax.tune.problem import build
from quadftc_jax.tune.run import prove, write_gains


def gains_of(arg: str, group: str) -> dict:
    """{field: values} of a gains file's [group], or of ``baselines.json:METHOD``."""
    if ":" in arg and arg.split(":")[0].endswith(".json"):
        path, method = arg.rsplit(":", 1)
        with open(path) as f:
            return json.load(f)["methods"][method]["gains"]
    with open(arg, "rb") as f:
        return tomllib.load(f)[group]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", help="a quadftc tune config (a file or a shipped config's name)")
    ap.add_argument("gains", help="a gains TOML ([nftsm], or the tuned group) or BASELINES_JSON:METHOD (cmaes, tpe)")
    ap.add_argument("--out", default="results/heldout_pair")
    a = ap.parse_args()
    raw = read_toml(configs.resolve(a.config))
    # the held-out cost needs the normalisers only (initial gains on the training runs), not the screen
    tc = tconfig.from_dict({**raw, "train": {k: v for k, v in raw.get("train", {}).items() if k != "screen"}})
    g = gains_of(a.gains, tc.space.group)
    tuned = replace(tc.base, **{k: np.asarray(v, float) for k, v in g.items()})
    os.makedirs(a.out, exist_ok=True)
    write_gains(os.path.join(a.out, "initial_gains.toml"), tc.base, f"the initial gains of {a.config}", tc.space)
    write_gains(os.path.join(a.out, "gains.toml"), tuned, f"the gains of {a.gains}", tc.space)
    with jax.enable_x64(tc.cfg.dtype == "float64"):
        pair, costs = prove(build(tc), tuned, a.out, True, True)
    cost = np.mean(costs, axis=1)
    pair["mean_cost"] = {"initial": float(cost[0]), "tuned": float(cost[1]), "change": float(cost[1] / cost[0] - 1)}
    with open(os.path.join(a.out, "pair.json"), "w") as f:
        json.dump({"config": a.config, "gains": a.gains, **pair}, f, indent=1, default=float)
    s, r = pair["success"], pair["rms_pos_norm_m"]
    g = lambda v, scale=1.0: "-" if v is None else f"{scale * v:.2f}"  # None: no sample after metrics.RMS_FROM
    print(
        f"success {s['initial']['rate']:.1%} -> {s['tuned']['rate']:.1%} "
        f"(McNemar p = {pair['mcnemar']['mcnemar_p']:.3g}); "
        f"RMS {g(r['initial_mean'], 1e3)} -> {g(r['tuned_mean'], 1e3)} mm ({g(r['ratio_initial_over_tuned'])}x); "
        f"crashes {pair['crashes']['initial']} -> {pair['crashes']['tuned']}; mean cost "
        f"{pair['mean_cost']['change']:+.1%}; -> {a.out}/pair.json"
    )


if __name__ == "__main__":
    main()
