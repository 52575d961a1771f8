"""`quadftc` command line: reproduce | simulate | campaign | plot | tune | falsify | bench | configs | controllers.

Only the parser is built at import (argparse, numpy and the name registry): ``quadftc --help`` answers
without starting JAX; each command imports what it needs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from quadftc_jax import configs
from quadftc_jax.formats.limits import MAX_REPEATS, MAX_SEEDS, SEED_MAX, ConfigError, check_out, number
from quadftc_jax.registry import CONTROLLER_NAMES, ESTIMATOR_NAMES, SCENARIO_NAMES
from quadftc_jax.tools import bench, cache, clock

DEFAULT_TUNE = "tune_paper"  # a shipped config (quadftc_jax/configs)
PAPER_PAIR = ("anftsmc", "asmc")  # the controllers the Section 5 claims compare


def _write_json(path, obj):
    with open(path, "w") as f:
        json.dump(obj, f, indent=2)


def save_trajectory(path, rec):
    """Every ``Record`` field (docs/outputs.md, trajectory.npz)."""
    np.savez_compressed(path, **{k: v for k, v in rec._asdict().items() if v is not None})


def say(msg: str) -> None:
    """A progress line on stdout, flushed."""
    print(msg, flush=True)


def check_seed(seed: int) -> int:
    return number(seed, "--seed", 0, SEED_MAX, integer=True, why="a 32-bit PRNG seed")


def warn_late_faults(scen, cfg) -> None:
    """One warning line on stderr naming the faults whose onset is at or beyond the horizon (they never
    act in this run; ``simulate`` flies it anyway, e.g. a short test of a long scenario)."""
    from quadftc_jax.formats.config import MOTORS
    from quadftc_jax.model.faults import CHANNELS, NONE

    late = [f"{name} (t0 = {t0:g} s)" for fault, names in ((scen.fault, CHANNELS), (scen.motor_fault, MOTORS))
            for name, kind, t0 in zip(names, np.asarray(fault.kind), np.asarray(fault.t0, dtype=float), strict=True)
            if kind != NONE and t0 >= cfg.horizon]
    if late:
        print(f"quadftc: warning: the fault(s) on {', '.join(late)} start at or after the horizon "
              f"{cfg.horizon:g} s: they never act in this run", file=sys.stderr)


def _run(scen, params, cfg, seed, cmd: str):
    """One validated run with progress lines: the compile (with its time), then the flight."""
    from quadftc_jax.loop.sim import simulate
    from quadftc_jax.verdicts import metrics

    what = (f"{cmd}: {cfg.controller} ({cfg.dtype}, {cfg.horizon:g} s at dt {cfg.dt * 1e3:g} ms = {cfg.n_steps} "
            "RK4 steps)")
    say(f"{what}: compiling the closed loop ...")
    t0 = time.perf_counter()
    rec = simulate(scen, params, cfg, key=seed,
                   on_compiled=lambda s: say(f"{what}: compiled in {s:.1f} s; flying ..."))
    wall = time.perf_counter() - t0
    m = metrics.run_metrics(rec, scen, params.ppf, cfg)
    return rec, m, wall


def _run_lane(scen, params, cfg, seed, reqs, layout: dict):
    """One validated run flown as lane 0 of a campaign's batch (``execute.fly_lane``, the run file's
    ``[layout]``): (Record, Metrics, verdict dict, wall s)."""
    import jax

    from quadftc_jax.campaign.execute import fly_lane
    from quadftc_jax.formats.limits import VECTOR
    from quadftc_jax.loop.sim import prepare
    from quadftc_jax.verdicts.requirements import margin_dict

    scen, params = prepare(scen, params, cfg, seed)
    lanes, varied = int(layout.get("lanes", VECTOR)), frozenset(layout.get("varied", []))
    say(f"simulate: {cfg.controller} as lane 0 of {lanes} in a campaign's layout (per run: "
        f"{', '.join(sorted(varied)) or 'nothing'}): compiling and flying ...")
    t0 = time.perf_counter()
    rec, m, marg = fly_lane(scen, params, cfg, jax.random.key(seed), varied, reqs, lanes)
    return rec, m, margin_dict(marg, reqs), time.perf_counter() - t0


def _verdict(req: dict) -> str:
    """'requirements held (margin 0.42)' or 'FAILED tracking, actuators (margin -0.3)'."""
    if req["held"]:
        return f"requirements held (smallest margin {req['margin_min']:.2f})"
    bad = [n for n, v in req["margins"].items() if v is not None and v <= 0]
    return f"FAILED {', '.join(bad)} (smallest margin {req['margin_min']:.2f})"


def reproduce_controllers(arg: str | None) -> tuple[str, ...]:
    """The --controllers of reproduce: the paper pair first, then the extra ones (each a registered name)."""
    if arg is None:
        return PAPER_PAIR
    names = [c.strip() for c in arg.split(",")]
    bad = [c for c in names if c not in CONTROLLER_NAMES]
    if bad or len(set(names)) != len(names):
        raise ConfigError(f"--controllers = {arg!r}; expected distinct names from {list(CONTROLLER_NAMES)}")
    if not set(PAPER_PAIR) <= set(names):
        raise ConfigError(f"--controllers = {arg!r} must include {', '.join(PAPER_PAIR)} (the claims compare them)")
    return PAPER_PAIR + tuple(c for c in names if c not in PAPER_PAIR)


def cmd_reproduce(args) -> int:
    from quadftc_jax.campaign.run import versions
    from quadftc_jax.model.params import Params
    from quadftc_jax.model.scenarios import get
    from quadftc_jax.verdicts import claims, claims_seeds, metrics, plots, requirements

    ctrls = reproduce_controllers(args.controllers)
    seeds = claims_seeds.seed_range(args.seed, args.seeds)
    out = args.out
    check_out(out)
    check_seed(args.seed)
    os.makedirs(out, exist_ok=True)
    scen, params = get("paper"), Params.paper()
    recs, mets, out_json = {}, {}, {"scenario": "paper", "seed": args.seed, "versions": versions()}
    recs_b, mets_b = {}, {}
    if len(seeds) > 1:  # wall_s_incl_compile is then the batch's
        out_json["seeds"] = len(seeds)
    for c, cfg in claims_seeds.paper_configs(args.float64, controllers=ctrls).items():
        with clock.phase("flying"):  # with each run's metrics (its compile: the clock's compile phase)
            if len(seeds) == 1:
                rec, m, wall = _run(scen, params, cfg, args.seed, "reproduce")
            else:  # all seeds in one batched program; the files below are the first seed's
                say(f"reproduce: {c}: compiling and flying {len(seeds)} seeds in one batch ...")
                t0 = time.perf_counter()
                recs_b[c], mets_b[c] = claims_seeds.fly(scen, params, cfg, seeds)
                wall = time.perf_counter() - t0
                rec, m = claims_seeds.pick(recs_b[c], 0), claims_seeds.pick(mets_b[c], 0)
        recs[c], mets[c] = rec, m
        with clock.phase("metrics"):
            req = requirements.run_margins(rec, scen, params, cfg)
        out_json[c] = {**metrics.to_jsonable(m), "requirements": req, "wall_s_incl_compile": wall}
        with clock.phase("writing"):
            save_trajectory(os.path.join(out, f"trajectory_{c}.npz"), rec)
        print(f"{c:8s} {_verdict(req)} rms_pos={np.round(m.rms_pos, 4)} m  ppf_ratio={np.round(m.ppf_ratio, 3)}  "
              f"[{wall:.1f} s]")
    with clock.phase("writing"):
        _write_json(os.path.join(out, "metrics.json"), out_json)
    clock.report(os.path.join(out, "metrics.json"))
    with clock.phase("plots"):
        plots.paper_figures(recs, params.ppf, out, estimates={"TSEKF": recs["anftsmc"].sigma_mon}, scen=scen)
    with clock.phase("metrics"):
        rows = claims.evaluate(mets, recs)
    with clock.phase("writing"):
        claims.write(rows, out)
    for r in rows:
        print(f"  [{r['verdict']:>14s}] {r['id']}: {r['measured']}")
    if len(seeds) > 1:
        pair = lambda d: {c: d[c] for c in PAPER_PAIR}
        with clock.phase("metrics"):
            summary = claims_seeds.summarize(claims_seeds.rows_per_seed(pair(mets_b), pair(recs_b)), seeds)
        with clock.phase("writing"):
            claims_seeds.write(summary, seeds, out)
        print(claims_seeds.table(summary, len(seeds)))
        print(f"wrote claims_seeds.md, claims_seeds.json ({len(seeds)} seeds from {args.seed}) to {out}")
    print(f"wrote figures, metrics.json, claims.md, claims.json to {out}")
    return 0


def cmd_simulate(args) -> int:
    from quadftc_jax import registry
    from quadftc_jax.campaign.run import versions
    from quadftc_jax.formats.config import from_dict, load_gains, load_toml, read_toml
    from quadftc_jax.formats.schema.vehicle import table as vehicle_table
    from quadftc_jax.loop.check import check_flight
    from quadftc_jax.model.params import Params, SimConfig, validate_config
    from quadftc_jax.model.scenarios import get, motor_fault_active, with_noise
    from quadftc_jax.pytree import replace
    from quadftc_jax.verdicts import metrics, plots, requirements

    check_out(args.out)
    if args.seed is not None:
        check_seed(args.seed)
    vehicle = None if args.vehicle is None else vehicle_table(args.vehicle)
    if args.controller is not None:  # a spec loads first: the config's [gains.<its group>] and --gains may set it
        args.controller = registry.controller(args.controller).name
    if args.config:
        scen, params, cfg, seed = load_toml(args.config, args.scenario, vehicle)
    elif vehicle is not None:
        scen, params, cfg, seed = from_dict({"scenario": args.scenario or "paper", "vehicle": vehicle})
    else:
        scen, params, cfg, seed = get(args.scenario), Params.paper(), SimConfig(), 0
    over = {k: v for k, v in (("controller", args.controller), ("horizon", args.horizon), ("dt", args.dt),
                              ("log_every", args.log_every), ("sign", args.sign), ("plant", args.plant),
                              ("observer_model", args.observer_model), ("estimator", args.estimator),
                              ("monitor", args.monitor), ("tsekf_model", args.tsekf_model),
                              ("actuators", args.actuators), ("control_rate", args.control_rate),
                              ("observer_rate", args.observer_rate)) if v is not None}
    if args.float64:
        over["dtype"] = "float64"
    if args.motor_lag:
        over["motor_lag"] = True
    if args.actuators is None and motor_fault_active(scen):  # a motor fault needs the motor layer
        over["actuators"] = "motors"
    cfg = replace(cfg, **over)
    if args.noise is not None:
        scen = with_noise(scen, args.noise)
    seed = args.seed if args.seed is not None else seed
    if args.gains:
        params = load_gains(args.gains, params)
    validate_config(cfg)
    check_flight(cfg.controller, params, scen, cfg)
    warn_late_faults(scen, cfg)
    raw = read_toml(args.config) if args.config else {}  # checked by load_toml
    reqs = requirements.build(raw.get("requirements"))
    if raw.get("layout") is not None:  # as lane 0 of a campaign's batch: its numbers bit for bit
        rec, m, req, wall = _run_lane(scen, params, cfg, seed, reqs, raw["layout"])
    else:
        rec, m, wall = _run(scen, params, cfg, seed, "simulate")
        req = requirements.run_margins(rec, scen, params, cfg, reqs)
    os.makedirs(args.out, exist_ok=True)
    save_trajectory(os.path.join(args.out, "trajectory.npz"), rec)
    excess = motor_excess(rec, params.actuators)
    _write_json(os.path.join(args.out, "metrics.json"),
                {**metrics.to_jsonable(m), "motor_excess_max": excess, "requirements": req,
                 "controller": cfg.controller, "seed": seed, "wall_s_incl_compile": wall, "versions": versions()})
    plots.single_run(cfg.controller, rec, params.ppf, args.out, scen)
    print(f"{cfg.controller}: {_verdict(req)} "
          f"rms_pos={np.round(m.rms_pos, 4)} m ppf_ratio={np.round(m.ppf_ratio, 3)} "
          f"settle_pos={np.round(m.settle_pos, 3)} s  [{wall:.1f} s] -> {args.out}")
    if excess > 0:
        ap = params.actuators
        print(f"motor limits: the demanded motor thrusts leave [{float(ap.f_min):g}, {float(ap.f_max):g}] N in "
              f"{100 * float(m.sat_frac):.1f} % of the samples, by up to {excess:.3g} N"
              + ("; virtual actuators do not enforce them (sim.actuators = \"motors\" does)"
                 if cfg.actuators == "virtual" else "; the motors saturate there"))
    return 0


def motor_excess(rec, ap) -> float:
    """Largest amount [N] by which a logged motor demand (the split of the commanded thrust and torques,
    ``Record.f_cmd``) of an alive sample leaves [f_min, f_max] (0: never)."""
    f, alive = np.asarray(rec.f_cmd, np.float64), np.asarray(rec.alive, bool)
    over = np.maximum(f - float(ap.f_max), float(ap.f_min) - f).max(axis=-1)
    return float(max(0.0, np.max(over[alive], initial=0.0)))


def _use_host_devices(n: int | None) -> None:
    """Split the CPU into n XLA host devices (default: one per core) if JAX has not started its
    backend yet (in a process that already ran JAX, e.g. a notebook, its devices stay as they are)."""
    import jax
    from jax._src import xla_bridge

    if n is not None:
        number(n, "--devices", 1, integer=True)
    if not xla_bridge.backends_are_initialized():
        jax.config.update("jax_num_cpu_devices", n or os.cpu_count() or 1)


def stat(pct: dict, key: str, spec: str) -> str:
    """Entry ``key`` of a ``results.percentiles`` dict formatted with ``spec`` (align, width, precision,
    e.g. ">6.3f"), or "-" in the same place where no run had a finite value (an RMS over a window the
    horizon does not reach): never "nan" in the table."""
    return format(pct[key], spec) if key in pct else format("-", spec[0] + spec[1:].split(".")[0])


def print_summary(s: dict) -> None:
    """The campaign's verdict table: success with both 95 % intervals, the smallest margin, which
    requirements failed how often; success per control rate (``vary.control_rate``); McNemar p of every
    controller pair."""
    names = [n for n, r in s["requirements"].items() if r["enabled"]]
    print(f"{'controller':10s} {'runs':>7s} {'success':>8s} {'wilson95':>15s} {'clopper-pearson95':>17s} "
          f"{'margin p5/p50':>14s}  failed: " + " ".join(names))
    for c, r in s["controllers"].items():
        ok, m = r["success"], r["margin_min"]
        w, cp = ok["wilson95"], ok["clopper_pearson95"]
        fails = " ".join(f"{ok['n'] - r['requirements'][n]['passed']:>{len(n)}d}" for n in names)
        print(f"{c:10s} {r['runs']:7d} {ok['rate']:8.3f} {f'[{w[0]:.3f}, {w[1]:.3f}]':>15s} "
              f"{f'[{cp[0]:.3f}, {cp[1]:.3f}]':>17s} {stat(m, 'p5', '>6.2f')}/{stat(m, 'p50', '<7.2f')}  "
              f"        {fails}")
    for c, r in s["controllers"].items():
        if "success_by_control_rate" in r:
            first = r["first_failing_rate"]
            print(f"{c}: success by control rate [Hz] (0: continuous) "
                  + ", ".join(f"{f} {x['rate']:.3f}" for f, x in r["success_by_control_rate"].items())
                  + f"; first failing rate {'none' if first is None else f'{first:g} Hz'}")
    for pair, t in s.get("paired", {}).items():
        x = t["success"]
        print(f"paired {pair}: both {x['both']}, only first {x['only_first']}, only second {x['only_second']}, "
              f"neither {x['neither']}; exact McNemar p = {x['mcnemar_p']:.3g}")


def cmd_campaign(args) -> int:
    from quadftc_jax import campaign
    from quadftc_jax.campaign.plots import draw
    from quadftc_jax.formats.schema.vehicle import table as vehicle_table

    if args.executor == "local":
        _use_host_devices(args.devices)
    ctrls = args.controllers.split(",") if args.controllers is not None else None
    vehicle = None if args.vehicle is None else vehicle_table(args.vehicle)
    spec = campaign.load(args.config or campaign.spec.DEFAULT, args.runs, ctrls, vehicle)
    out = args.out if args.out is not None else os.path.join("results", spec.name)
    check_out(out)
    try:
        s = campaign.run(spec, out, config_path=args.config, gains_path=args.gains, resume=args.resume,
                         executor=args.executor, devices=args.devices, chunk=args.chunk, address=args.address,
                         n_trajectories=args.save_trajectories, progress=not args.quiet, until_ci=args.until_ci)
    except KeyboardInterrupt:
        print(f"quadftc: interrupted; finished chunks are kept in {out}: rerun with --resume", file=sys.stderr,
              flush=True)
        os._exit(130)  # worker threads may be inside XLA: leave without unwinding them
    print_summary(s)
    with clock.phase("plots"):
        paths = draw(out)
    print(f"wrote runs.csv, summary.json and {len(paths)} plots to {out}")
    return 0


def cmd_plot(args) -> int:
    from quadftc_jax.campaign.plots import draw

    for p in draw(args.dir):
        print(p)
    return 0


def _signals_raise() -> None:
    """SIGTERM behaves like Ctrl-C (finished chunks are on disk already; the run is resumable)."""
    import signal

    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def cmd_tune(args) -> int:
    from quadftc_jax.tune.run import tune

    check_out(args.out)
    t0 = time.perf_counter()
    r = tune(args.config, args.out, resume=args.resume, starts=args.starts, controller=args.controller,
             stream=sys.stdout)
    say(f"tune: done in {time.perf_counter() - t0:.0f} s")
    s = r["heldout"]["paired"]["success"]
    print(f"held-out success {100 * s['initial']['rate']:.1f}% -> {100 * s['tuned']['rate']:.1f}% "
          f"(McNemar p = {r['heldout']['paired']['mcnemar']['mcnemar_p']:.3g}); wrote gains.toml, report.json, "
          f"report.md, heldout/ and plots to {args.out}")
    return 0


def cmd_falsify(args) -> int:
    from quadftc_jax.falsify import cli as falsify_cli

    _use_host_devices(None)
    return falsify_cli.main(args)


def cmd_configs(args) -> int:
    if args.name is not None:
        with open(configs.path(args.name), encoding="utf-8") as f:
            sys.stdout.write(f.read())
        return 0
    rows = [("name", "kind", "what it is"), *configs.table()]
    w = max(len(n) for n, _, _ in rows)
    for name, kind, header in rows:
        print(f"{name:{w}s}  {kind:8s}  {header}")
    return 0


def cmd_controllers(args) -> int:
    """The controllers registered: built-ins and installed entry points (name, label, source)."""
    from quadftc_jax import registry

    rows = [("name", "label", "source")]
    for name, source in registry.installed().items():
        try:
            label = registry.controller(name).label
        except registry.PluginError as e:  # an installed entry point that does not load: say why, list the rest
            label = f"(does not load: {e})"
        kind = "built-in" if name in registry.CONTROLLERS else f"entry point {registry.GROUPS['controller']}"
        rows.append((name, label, f"{source} ({kind})"))
    w = [max(len(r[i]) for r in rows) for i in range(2)]
    for name, label, source in rows:
        print(f"{name:{w[0]}s}  {label:{w[1]}s}  {source}")
    return 0


def cmd_bench(args) -> int:
    check_out(args.out)
    if args.repeats is not None:
        number(args.repeats, "--repeats", 1, MAX_REPEATS, integer=True)
    bench.run(args.out, quick=args.quick, repeats=args.repeats, gradient_part=False if args.no_gradient else None,
              select=bench.selection(args), calibrate_lanes=args.calibrate_lanes)
    print(f"wrote bench.json and bench_steps.png to {args.out}")
    return 0


class Help(argparse.HelpFormatter):
    """Keeps an epilog of examples one command a line, and appends "(default: X)" to an option's help where
    argparse holds a default, 0 included (None and False, meaning "not given" or "off", are not shown; such
    options say what applies in their help)."""

    def _fill_text(self, text, width, indent):
        if text.startswith("examples:"):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)

    def _get_help_string(self, action):
        h = action.help or ""
        shown = action.default is not None and action.default is not False and action.default != argparse.SUPPRESS
        if shown and "%(default)" not in h and action.option_strings:
            h += " (default: %(default)s)"
        return h


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the usage stays under --help) and defaults shown in --help."""

    def __init__(self, *a, **k):
        super().__init__(*a, formatter_class=Help, **k)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def examples(*lines: str) -> str:
    """An epilog of example command lines."""
    return "examples:\n" + "\n".join(f"  {ln}" for ln in lines)


def _simulate_args(s) -> None:
    s.add_argument("config", nargs="?", help="TOML run config, a file or a shipped config's name (e.g. paper); flags "
                                             "override it")
    s.add_argument("--scenario", choices=SCENARIO_NAMES, help="named scenario (default: paper, or the config's)")
    s.add_argument("--controller", metavar="C", help="a registered controller (quadftc controllers lists them) or "
                                                     "a spec of your own: mypkg.pid:PID, ./pid.py:PID (default: "
                                                     "anftsmc)")
    s.add_argument("--noise", type=float, metavar="A",
                   help="disturbance bound |d_i| <= A [m/s^2, rad/s^2] (default: 0.1; 0 = deterministic)")
    s.add_argument("--seed", type=int, help="disturbance seed in [0, 2^32) (default: 0, or the config's)")
    s.add_argument("--horizon", type=float, metavar="T", help="simulated time [s] (default: 25)")
    s.add_argument("--dt", type=float, help="RK4 step [s], at most 0.005 (default: 0.001)")
    s.add_argument("--log-every", type=int, dest="log_every", metavar="K",
                   help="log every K-th step (default: 10, i.e. every 10 ms)")
    s.add_argument("--sign", choices=("tanh", "exact"), help="sign in the sliding-mode laws (default: tanh layer)")
    s.add_argument("--plant", choices=("coupled", "decoupled", "rigid"),
                   help="coupled: thrust along the body z axis, Theta-dot = Omega (the paper's); decoupled: U1..U3 "
                        "act directly; rigid: full ZYX kinematics (default: coupled)")
    s.add_argument("--observer-model", choices=("true", "adaptive"), dest="observer_model",
                   help="m, J the RBFNN observer uses (default: true)")
    s.add_argument("--estimator", choices=ESTIMATOR_NAMES,
                   help="sigma-hat fed to a controller that uses one (ANFTSMC) (default: rbf)")
    s.add_argument("--monitor", choices=ESTIMATOR_NAMES, help="passive estimator, logged as sigma_mon (default: none)")
    s.add_argument("--tsekf-model", choices=("nominal", "true"), dest="tsekf_model",
                   help="m, J the TSEKF trusts (default: nominal, the take-off values)")
    s.add_argument("--actuators", choices=("virtual", "motors"),
                   help="motors: eq 1 mixer with per-motor limits (default: virtual; motors for a motor fault)")
    s.add_argument("--motor-lag", action="store_true", dest="motor_lag",
                   help="first-order motor lag, tau = 30 ms (with --actuators motors)")
    s.add_argument("--control-rate", type=float, dest="control_rate", metavar="HZ",
                   help="sampled-data loop: controller and its states update at this rate [Hz], commands held "
                        "(default: 0, continuous)")
    s.add_argument("--observer-rate", type=float, dest="observer_rate", metavar="HZ",
                   help="with --control-rate: the RBF observer's own update rate [Hz], a whole multiple of it "
                        "(default: 0, at the control rate)")
    s.add_argument("--float64", action="store_true", help="float64 instead of float32")
    s.add_argument("--vehicle", metavar="NAME|FILE", help="airframe: a library name (paper, crazyflie, px4_quadx) or "
                   "a TOML file holding a [vehicle] table (replaces the config's)")
    s.add_argument("--gains", metavar="FILE",
                   help="gains file (TOML [group] tables, as written by `quadftc tune`), or a shipped one's name, over "
                        "the config's")
    s.add_argument("--out", default="results/simulate", help="output folder")


def _campaign_args(c) -> None:
    c.add_argument("config", nargs="?", help="campaign TOML, a file or a shipped config's name (e.g. faults_mc); "
                                             "none: a built-in demo")
    c.add_argument("--runs", type=int, help="number of runs (default: campaign.runs of the file)")
    c.add_argument("--out", help="results folder (default: results/<campaign name>)")
    c.add_argument("--resume", action="store_true", help="finish an interrupted campaign in --out")
    c.add_argument("--executor", choices=("local", "ray"), default="local", help="where the chunks fly")
    c.add_argument("--address", help="Ray cluster address (with --executor ray; default: start a local one)")
    c.add_argument("--devices", type=int, help="local XLA devices (default: one per CPU core)")
    c.add_argument("--chunk", type=int, help="runs per compiled chunk (default: a power of 2 fitting 1 GiB of logs)")
    c.add_argument("--controllers", metavar="A,B,...",
                   help=f"comma-separated: names ({', '.join(CONTROLLER_NAMES)}, quadftc controllers) or specs "
                        "(mypkg.pid:PID, ./pid.py:PID) (default: campaign.controllers of the file)")
    c.add_argument("--gains", metavar="FILE", help="gains file ([group] tables, as written by `quadftc tune`), or a "
                                                   "shipped one's name")
    c.add_argument("--vehicle", metavar="NAME|FILE", help="airframe: a library name or a TOML file holding a "
                   "[vehicle] table (replaces the file's)")
    c.add_argument("--save-trajectories", type=int, default=0, dest="save_trajectories", metavar="K",
                   help="keep the full trajectories of the K worst and K random runs per controller")
    c.add_argument("--until-ci", type=float, dest="until_ci", metavar="W",
                   help="stop once every controller's success-rate Wilson 95%% interval is narrower than W "
                        "(e.g. 0.05), or at --runs; the runs flown are the first n of the same draws")
    c.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="quadftc", description="ANFTSMC quadrotor fault-tolerant control in JAX: the paper run, single "
                                           "runs, Monte-Carlo campaigns, gain tuning, worst-case search and a "
                                           "benchmark. Every command that takes a config file also takes the name "
                                           "of a shipped config (quadftc configs lists them).",
               epilog=examples("quadftc reproduce --out results/reproduce", "quadftc campaign faults_mc --runs 512",
                               "quadftc <command> --help"))
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=Parser)
    r = sub.add_parser("reproduce", help="run the paper's Section 5 (ANFTSMC and ASMC), figures and claims",
                       description="The paper scenario under each controller: Figures 4-10, metrics.json, "
                                   "claims.md / claims.json, trajectory_<controller>.npz.",
                       epilog=examples("quadftc reproduce --out results/reproduce",
                                       "quadftc reproduce --seeds 16 --controllers anftsmc,asmc,se3"))
    r.add_argument("--out", default="results/reproduce", help="output folder")
    r.add_argument("--seed", type=int, default=0, help="disturbance seed (the first one with --seeds)")
    r.add_argument("--seeds", type=int, default=1, metavar="N",
                   help=f"fly seeds SEED..SEED+N-1 in one batch (N <= {MAX_SEEDS}): claims_seeds.md/json "
                        "give each claim's verdict counts and value spread; figures, metrics, claims.md: seed SEED")
    r.add_argument("--controllers", metavar="A,B,...",
                   help=f"comma-separated, from {', '.join(CONTROLLER_NAMES)}; must include anftsmc and asmc (the "
                        "claims compare them), the others are flown and drawn beside them (default: anftsmc,asmc)")
    r.add_argument("--float64", action="store_true", help="float64 instead of float32")
    r.set_defaults(func=cmd_reproduce)
    s = sub.add_parser("simulate", help="one closed-loop run from flags or a TOML file",
                       description="One run: trajectory.npz, metrics.json (with the requirement margins) and plots.",
                       epilog=examples("quadftc simulate --scenario paper --controller asmc --noise 0 --out results/s",
                                       "quadftc simulate paper --horizon 5 --gains results/tune/gains.toml"))
    _simulate_args(s)
    s.set_defaults(func=cmd_simulate)
    c = sub.add_parser("campaign", help="Monte-Carlo / grid fault campaign from a TOML file (default: built-in)",
                       description="Flies every sampled run under each controller (paired): runs.csv, "
                                   "summary.json and plots in the results folder.",
                       epilog=examples("quadftc campaign faults_mc --runs 512",
                                       "quadftc campaign faults_mc --runs 512 --resume --out results/faults_mc"))
    _campaign_args(c)
    c.set_defaults(func=cmd_campaign)
    pl = sub.add_parser("plot", help="redraw a campaign's plots from its results folder",
                        description="Redraws the plots of a finished campaign from its runs.csv and summary.json.",
                        epilog=examples("quadftc plot results/faults_mc"))
    pl.add_argument("dir", help="a campaign's results folder")
    pl.set_defaults(func=cmd_plot)
    t = sub.add_parser("tune", help="tune a controller's gains by gradient descent through the simulation (optax)",
                       description="Gradient descent on a controller's gains (any that declares tunable gains: "
                                   "ANFTSMC, ASMC, SE(3), a plug-in) through the closed loop over a scenario "
                                   "distribution, CMA-ES and Optuna TPE (the tune extra) at the same simulation "
                                   "budget, then a paired held-out campaign of the initial against the tuned gains: "
                                   "gains.toml, report.md / report.json, loss_curve.png, heldout/.",
                       epilog=examples("quadftc tune --out results/tune",
                                       "quadftc tune --controller se3 --out results/tune_se3",
                                       "quadftc tune tune_paper_long --out results/tune_long --resume"))
    t.add_argument("config", nargs="?", default=DEFAULT_TUNE,
                   help="tune config, a file or a shipped config's name (default: %(default)s)")
    t.add_argument("--out", default="results/tune", help="output folder")
    t.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz (same config)")
    t.add_argument("--starts", type=int, default=None, metavar="K",
                   help="K optimisations from different initial gains in one vmapped program (default: train.starts "
                        "of the config)")
    t.add_argument("--controller", default=None, metavar="C",
                   help="the tuned controller: a name (quadftc controllers) or a spec 'mypkg.pid:PID' / 'path.py:PID' "
                        "(default: gains.controller of the config, anftsmc)")
    t.set_defaults(func=cmd_tune)
    from quadftc_jax.falsify.cli import add_parser as add_falsify

    add_falsify(sub).set_defaults(func=cmd_falsify)
    b = sub.add_parser("bench", help="closed-loop steps/s against batch size, JAX vs NumPy, on 1 and all cores",
                       description="Times the closed loop against batch size on one and on all cores, beside the "
                                   "NumPy twin and the gradient: bench.json, bench_steps.png and a table.",
                       epilog=examples("quadftc bench --quick", "quadftc bench --batches 1 64 4096 --dtypes float32"))
    b.add_argument("--quick", action="store_true",
                   help="float32 ANFTSMC at batch 1 and 4096 only, no gradient (< 1 min)")
    b.add_argument("--out", default="benchmarks/out", help="output folder")
    b.add_argument("--repeats", type=int, help="timed calls per configuration (default: 5, quick 3)")
    b.add_argument("--no-gradient", action="store_true", help="skip the 64-run x 25 s gradient measurement")
    b.add_argument("--calibrate-lanes", action="store_true",
                   help="first time lane groups of 64..1024 runs on one core, keep the best for this machine")
    bench.add_selection(b)
    b.set_defaults(func=cmd_bench)
    g = sub.add_parser("configs", help="list the shipped configs, or print one to copy and edit",
                       description="The configs shipped with the package (run, campaign and tune files): their "
                                   "name, kind and what each is. With a NAME, prints that file. Every command that "
                                   "takes a config file also takes a shipped config's name.",
                       epilog=examples("quadftc configs", "quadftc configs faults_mc > my_campaign.toml"))
    g.add_argument("name", nargs="?", help="a shipped config to print (default: list them all)")
    g.set_defaults(func=cmd_configs)
    k = sub.add_parser("controllers", help="list the controllers registered and where each comes from",
                       description="The controllers a command can fly by name: the built-ins and those installed "
                                   "packages publish in the entry-point group quadftc.controllers, with their label "
                                   "and source. Any command also takes a controller of your own as a spec, "
                                   "mypkg.pid:PID or ./pid.py:PID (docs/controllers.md).",
                       epilog=examples("quadftc controllers",
                                       "quadftc simulate --controller examples/pid_controller.py:PID --horizon 5"))
    k.set_defaults(func=cmd_controllers)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "campaign":
        _signals_raise()
    if getattr(args, "cmd", None) == "simulate" and not args.config and not args.scenario:
        args.scenario = "paper"
    clock.start(from_process_start=argv is None)  # where the time goes: the long commands' time_s
    try:
        cache.enable()  # the persistent compilation cache (QUADFTC_CACHE_DIR moves it, =off: none)
        if getattr(args, "config", None) is not None:  # a file, or a shipped config's name
            args.config = configs.resolve(args.config)
        if getattr(args, "gains", None) is not None:  # a gains file, or a shipped one's name
            args.gains = configs.resolve(args.gains)
        rc = args.func(args)
        clock.finish(quiet=getattr(args, "quiet", False))
        return rc
    except (ConfigError, ValueError) as e:
        print(f"quadftc: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except OSError as e:  # a path the user gave (or a folder it implies) that cannot be read or written
        if e.filename is None:
            raise
        print(f"quadftc: error: {e.filename}: {e.strerror}", file=sys.stderr)
        return 2
    finally:
        clock.stop()


if __name__ == "__main__":
    sys.exit(main())
