"""The whole `quadftc tune` pipeline on R independent seed sets: every target's value per replicate, with its
spread. Replicate r draws its training, validation and held-out sets from seeds BASE + 10 r, + 1, + 2 and the
baselines from seed r + 1 (none of them the shipped config's), the rest of the config unchanged. The success
target is judged where success can move: the held-out runs that no gains can fly (``thrust_bound``: the hover
thrust exceeds the motors' range) are counted, and the exact McNemar test is repeated on the other runs.

    python benchmarks/tune_replicates.py tune_paper --replicates 3 [--controller se3] [--out DIR]

Writes DIR/rep<r>/ (each a whole tune folder with its config.toml) and DIR/replicates.json; prints a table.
"""

import argparse
import os

import jax
import numpy as np
from thrust_bound import bound_to_fail

from quadftc_jax import configs
from quadftc_jax.campaign import results, stats
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.tools.bench import meta
from quadftc_jax.tune.proof import dumps
from quadftc_jax.tune.run import tune


def seeded(raw: dict, base: int, r: int) -> dict:
    """The config with replicate r's seeds."""
    s = base + 10 * r
    out = {**raw, "campaign": {**raw.get("campaign", {}), "seed": s},
           "validation": {**raw.get("validation", {}), "seed": s + 1},
           "heldout": {**raw.get("heldout", {}), "seed": s + 2},
           "gradient_free": {**raw.get("gradient_free", {}), "seed": r + 1}}
    return out


def one(config: str, out: str, controller: str | None) -> dict:
    """Tune into ``out`` (resumed where it stopped) and read every target and the success that can move."""
    rep = tune(config, out, resume=True, controller=controller)
    pair, tg = rep["heldout"]["paired"], rep["targets"]
    forced = bound_to_fail(config)
    ok = {s: results.read_runs_csv(os.path.join(out, "heldout", s, "runs.csv"))["success"] > 0.5
          for s in ("initial", "tuned")}
    free = ~forced
    cmp = rep["baselines"].get("cmaes", {})
    return {
        "success_initial": pair["success"]["initial"]["rate"], "success_tuned": pair["success"]["tuned"]["rate"],
        "mcnemar_p": pair["mcnemar"]["mcnemar_p"], "success_met": tg["success"]["met"],
        "bound_to_fail": int(forced.sum()), "heldout_runs": len(forced),
        "mcnemar_p_flyable": stats.mcnemar(ok["tuned"][free], ok["initial"][free])["mcnemar_p"],
        "rms_ratio": tg["rms_ratio"]["value"], "mean_cost_reduction": tg["mean_cost_reduction"]["value"],
        "crashes_initial": tg["crashes"]["initial"], "crashes_tuned": tg["crashes"]["tuned"],
        "margin_median_change": pair["margin_min"]["kept"]["median_change"],
        "margin_noninferior_p": pair["margin_min"]["kept"]["noninferior_p"],
        "margin_kept": tg["margin_kept"]["met"], "margin_bought": pair["margin_min"]["kept"]["bought"],
        "gradient_fraction_of_cmaes": cmp.get("budget_fraction"), "gradient_vs_cmaes": tg["gradient_vs_cmaes"],
        "wall_s": rep["wall_s"],
    }


def spread(rows: list[dict]) -> dict:
    """{key: {min, median, max}} of every numeric value, {key: count true} of every boolean."""
    out = {}
    for k in rows[0]:
        vals = [r[k] for r in rows if r[k] is not None]
        if vals and all(isinstance(v, bool) for v in vals):
            out[k] = {"true": sum(vals), "of": len(rows)}
        elif vals:
            out[k] = {"min": float(np.min(vals)), "median": float(np.median(vals)), "max": float(np.max(vals))}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", help="a tune config (a file or a shipped config's name)")
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--seed-base", type=int, default=100, help="replicate r's sets: seeds BASE + 10 r, + 1, + 2")
    ap.add_argument("--controller", default=None, help="the tuned controller (quadftc tune --controller)")
    ap.add_argument("--out", default="benchmarks/out/tune_replicates")
    a = ap.parse_args()
    raw = read_toml(configs.resolve(a.config))
    rows = []
    for r in range(a.replicates):
        d = os.path.join(a.out, f"rep{r}")
        os.makedirs(d, exist_ok=True)
        cfg = os.path.join(d, "config.toml")
        with open(cfg, "w") as f:
            f.write(f"# {a.config}, replicate {r} (benchmarks/tune_replicates.py)\n"
                    + dumps(seeded(raw, a.seed_base, r)))
        with jax.enable_x64(False):
            rows.append(one(cfg, d, a.controller))
        row = rows[-1]
        print(f"rep {r}: success {row['success_initial']:.1%} -> {row['success_tuned']:.1%} (p {row['mcnemar_p']:.3g}, "
              f"{row['bound_to_fail']} of {row['heldout_runs']} bound to fail, p on the rest "
              f"{row['mcnemar_p_flyable']:.3g}); RMS {row['rms_ratio'] or float('nan'):.2f}x; cost "
              f"{-100 * (row['mean_cost_reduction'] or float('nan')):+.1f} %; crashes {row['crashes_initial']} -> "
              f"{row['crashes_tuned']}; margin kept {row['margin_kept']} (median change "
              f"{row['margin_median_change']:.3g}); gradient at {row['gradient_fraction_of_cmaes']} of CMA-ES's runs",
              flush=True)
    doc = {"config": a.config, "controller": a.controller, "replicates": rows, "spread": spread(rows),
           "seed_base": a.seed_base, **meta()}
    results.write_json(os.path.join(a.out, "replicates.json"), doc)
    print(f"wrote {os.path.join(a.out, 'replicates.json')}")


if __name__ == "__main__":
    main()
