"""`quadftc` command line: reproduce | simulate | bench."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from . import bench, claims, metrics, plots
from .config import ConfigError, load_gains, load_toml
from .params import CONTROLLERS, Params, SimConfig
from .pytree import replace
from .scenarios import SCENARIOS, get, with_noise
from .sim import simulate

NPZ_FIELDS = ("t", "pos", "vel", "att", "omega", "e_pos", "e_att", "att_ref", "U", "Uz", "U_R", "sigma",
              "sigma_hat", "m", "m_hat", "J", "J_hat", "mu", "S", "d_hat", "alive")


def _versions() -> dict:
    import jax
    import jaxlib

    return {"jax": jax.__version__, "jaxlib": jaxlib.__version__, "numpy": np.__version__}


def _write_json(path, obj):
    with open(path, "w") as f:
        json.dump(obj, f, indent=2)


def save_trajectory(path, rec):
    np.savez_compressed(path, **{k: getattr(rec, k) for k in NPZ_FIELDS})


def _run(scen, params, cfg, seed):
    t0 = time.perf_counter()
    rec = simulate(scen, params, cfg, key=seed)
    wall = time.perf_counter() - t0
    m = metrics.run_metrics(rec, scen, params.ppf, cfg)
    return rec, m, wall


def cmd_reproduce(args) -> int:
    out = args.out
    os.makedirs(out, exist_ok=True)
    scen, params = get("paper"), Params.paper()
    recs, mets, out_json = {}, {}, {"scenario": "paper", "seed": args.seed, "versions": _versions()}
    for c in CONTROLLERS:
        cfg = SimConfig(controller=c, log_every=1, dtype="float64" if args.float64 else "float32")
        rec, m, wall = _run(scen, params, cfg, args.seed)
        recs[c], mets[c] = rec, m
        out_json[c] = {**metrics.to_jsonable(m), "wall_s_incl_compile": wall}
        save_trajectory(os.path.join(out, f"trajectory_{c}.npz"), rec)
        print(f"{c:8s} crash={bool(m.crash)} ({metrics.CRASH_REASONS[int(m.crash_reason)]}) "
              f"rms_pos={np.round(m.rms_pos, 4)} m  ppf_ratio={np.round(m.ppf_ratio, 3)}  [{wall:.1f} s]")
    _write_json(os.path.join(out, "metrics.json"), out_json)
    plots.paper_figures(recs, params.ppf, out)
    rows = claims.evaluate(mets, recs)
    claims.write(rows, out)
    for r in rows:
        print(f"  [{r['verdict']:>14s}] {r['id']}: {r['measured']}")
    print(f"wrote figures, metrics.json, claims.md, claims.json to {out}")
    return 0


def cmd_simulate(args) -> int:
    if args.config:
        scen, params, cfg, seed = load_toml(args.config, args.scenario)
    else:
        scen, params, cfg, seed = get(args.scenario), Params.paper(), SimConfig(), 0
    over = {k: v for k, v in (("controller", args.controller), ("horizon", args.horizon), ("dt", args.dt),
                              ("log_every", args.log_every), ("sign", args.sign), ("plant", args.plant),
                              ("observer_model", args.observer_model)) if v is not None}
    if args.float64:
        over["dtype"] = "float64"
    cfg = replace(cfg, **over)
    if args.noise is not None:
        scen = with_noise(scen, args.noise)
    seed = args.seed if args.seed is not None else seed
    if args.gains:
        params = load_gains(args.gains, params)
    rec, m, wall = _run(scen, params, cfg, seed)
    os.makedirs(args.out, exist_ok=True)
    save_trajectory(os.path.join(args.out, "trajectory.npz"), rec)
    _write_json(os.path.join(args.out, "metrics.json"),
                {**metrics.to_jsonable(m), "controller": cfg.controller, "seed": seed, "wall_s_incl_compile": wall,
                 "versions": _versions()})
    plots.single_run(cfg.controller, rec, params.ppf, args.out)
    print(f"{cfg.controller}: crash={bool(m.crash)} ({metrics.CRASH_REASONS[int(m.crash_reason)]}) "
          f"rms_pos={np.round(m.rms_pos, 4)} m ppf_ratio={np.round(m.ppf_ratio, 3)} "
          f"settle_pos={np.round(m.settle_pos, 3)} s  [{wall:.1f} s] -> {args.out}")
    return 0


def cmd_bench(args) -> int:
    if args.repeats is not None and args.repeats < 1:
        raise ValueError(f"--repeats = {args.repeats}; must be >= 1")
    bench.run(args.out, quick=args.quick, repeats=args.repeats, gradient_part=False if args.no_gradient else None,
              select=bench.selection(args))
    print(f"wrote bench.json and bench_steps.png to {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadftc", description="ANFTSMC quadrotor fault-tolerant control in JAX")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("reproduce", help="run the paper's Section 5 (ANFTSMC and ASMC), figures and claims")
    r.add_argument("--out", default="results/reproduce")
    r.add_argument("--seed", type=int, default=0, help="disturbance seed")
    r.add_argument("--float64", action="store_true")
    r.set_defaults(func=cmd_reproduce)
    s = sub.add_parser("simulate", help="one closed-loop run from flags or a TOML file")
    s.add_argument("config", nargs="?", help="TOML run config (e.g. sweeps/paper.toml)")
    s.add_argument("--scenario", choices=sorted(SCENARIOS))
    s.add_argument("--controller", choices=CONTROLLERS)
    s.add_argument("--noise", type=float, help="disturbance bound (0 = deterministic)")
    s.add_argument("--seed", type=int)
    s.add_argument("--horizon", type=float)
    s.add_argument("--dt", type=float)
    s.add_argument("--log-every", type=int, dest="log_every")
    s.add_argument("--sign", choices=("tanh", "exact"))
    s.add_argument("--plant", choices=("coupled", "decoupled"))
    s.add_argument("--observer-model", choices=("true", "adaptive"), dest="observer_model")
    s.add_argument("--float64", action="store_true")
    s.add_argument("--gains", help="gains file (TOML [group] tables, as written by `quadftc tune`) over the config's")
    s.add_argument("--out", default="results/simulate")
    s.set_defaults(func=cmd_simulate)
    b = sub.add_parser("bench", help="closed-loop steps/s against batch size, JAX vs NumPy, on 1 and all cores")
    b.add_argument("--quick", action="store_true", help="float32 ANFTSMC at batch 1 and 4096 only, no gradient (< 1 min)")
    b.add_argument("--out", default="benchmarks/out")
    b.add_argument("--repeats", type=int, help="timed calls per configuration (default 5, quick 3)")
    b.add_argument("--no-gradient", action="store_true", help="skip the 64-run x 25 s gradient measurement")
    bench.add_selection(b)
    b.set_defaults(func=cmd_bench)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "cmd", None) == "simulate" and not args.config and not args.scenario:
        args.scenario = "paper"
    try:
        return args.func(args)
    except (ConfigError, ValueError, FileNotFoundError) as e:
        print(f"quadftc: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
