"""`quadftc tune`: gradient tuning of K starts, validation on the mission horizon (the best iterate is
kept), CMA-ES and TPE at the same simulation budget, the held-out proof campaign, and the results folder
(gains.toml: the gradient's best iterate, or under heldout.gains = "best" the lowest validation cost of it and the
baselines; initial_gains.toml, report.json, report.md, checkpoint.npz, screen.json, baselines.json, heldout/,
plots)."""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax import configs, registry
from quadftc_jax.campaign import results
from quadftc_jax.formats.config import ConfigError
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.loop.timing import best_of
from quadftc_jax.pytree import replace
from quadftc_jax.tools import clock
from quadftc_jax.tune import proof
from quadftc_jax.tune.engine import loss_and_grad
from quadftc_jax.tune.gradient_free import cmaes, missing, tpe
from quadftc_jax.tune.loop import init_state, load_checkpoint, make_optimizer, save_checkpoint, train
from quadftc_jax.tune.problem import Problem, batch_of, build, cast_batch
from quadftc_jax.tune.reparam import Space, z_from_gains
from quadftc_jax.tune.report import screen_line, summarise, write_report
from quadftc_jax.tune.tconfig import TuneConfig, anneal_steps, load
from quadftc_jax.verdicts.metrics import json_ready


def write_gains(path: str, gains, note: str, space: Space) -> None:
    """A gains file in the form ``config.load_gains`` reads: one [<group>] table of the tuned group's fields
    (the nftsm group: the tunable gains and eps)."""
    head = ["# (6,) arrays: x, y, z, phi, theta, psi; c: (3,) phi, theta, psi"] if space.coupled else []
    lines = [f"# {note}", *head, f"[{space.group}]"]
    for n in space.fields:
        lines.append(f"{n} = {proof.toml_value(np.asarray(getattr(gains, n)).tolist())}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")



def measure(p: Problem) -> dict:
    """Compile the gradient of the final training stage once, then time one gradient (K starts) and one
    forward pass of the K x B runs at the same horizon (the fastest of 3 each), and read the gradient's XLA
    memory analysis. Measured in the run, on its machine: the budget's exchange rate."""
    cfg = p.stages[-1][1]
    args = (p.u0, jnp.asarray(1.0, p.dtype), p.data, p.train, cfg, p.spec, p.reqs, p.tc.space)
    t0 = time.perf_counter()
    compiled = loss_and_grad.lower(*args).compile()
    t_compile = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    t_grad = best_of(lambda: loss_and_grad(*args).loss, 3)
    g0 = [p.tc.base] * p.K
    p.run(g0, p.train, p.cfg_train_final)  # compile
    t_fwd = best_of(lambda: p.run(g0, p.train, p.cfg_train_final).costs, 3)
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {"runs": p.K * p.n_runs, "horizon_s": cfg.horizon, "remat": cfg.remat, "grad_compile_s": t_compile,
            "grad_s": t_grad, "forward_s": t_fwd, "grad_over_forward": t_grad / t_fwd,
            "grad_temp_bytes": int(getattr(mem, "temp_size_in_bytes", 0)),
            "grad_argument_bytes": int(getattr(mem, "argument_size_in_bytes", 0)),
            "grad_output_bytes": int(getattr(mem, "output_size_in_bytes", 0)), "peak_rss_bytes": int(peak_rss)}


def exchange_rate(timing: dict, runs_per_gradient) -> float:
    """Forward runs one gradient of a run counts: the measured gradient / forward time as it is ("measured",
    not rounded), or the configured number."""
    return float(timing["grad_over_forward"] if runs_per_gradient == "measured" else runs_per_gradient)


def _checkpoint_points(p: Problem, st):
    """Validation and training cost of every start's current iterate; keeps the best by validation."""
    gains = [p.gains({n: np.asarray(v)[k] for n, v in st.u.items()}) for k in range(p.K)]
    val = p.run(gains, p.val, p.cfg_full)
    vc = p.agg(val.costs)
    tr = p.agg(p.run(gains, p.train, p.cfg_train_final).costs)
    ok = np.where(np.isfinite(vc), vc, np.inf)
    k = int(np.argmin(ok))
    point = {"step": st.step, "runs": st.history[-1]["runs"] if st.history else p.screen_runs,
             "validation": [float(x) if np.isfinite(x) else None for x in vc],
             "validation_success": np.mean(val.margin_min > 0, axis=1).tolist(),
             "train": [float(x) if np.isfinite(x) else None for x in tr]}
    st.info.setdefault("points", []).append(point)
    best = st.info.get("best")
    if np.isfinite(ok[k]) and (best is None or ok[k] < best["validation"]):
        st.info["best"] = {"validation": float(ok[k]), "step": st.step, "start": k,
                           "u": {n: np.asarray(v)[k].tolist() for n, v in st.u.items()}}


def tune(config_path: str, out: str, resume: bool = False, starts: int | None = None, stream=None,
         controller: str | None = None) -> dict:
    """Run the whole pipeline; returns the report dict (also written to out/report.json). A baseline whose
    optional package is missing (TPE without Optuna) is skipped, with one warning line on stderr first."""
    tc = load(config_path, starts, controller)
    if tc.dropped:
        print(f"quadftc: warning: --controller {controller}: the config's {', '.join(tc.dropped)} (another "
              f"controller's gains) dropped; {tc.space.controller}'s declared search box is tuned", file=sys.stderr,
              flush=True)
    skipped = missing(tc.gradient_free["methods"])
    if skipped:
        kept = [m for m in tc.gradient_free["methods"] if m not in skipped]
        print(f"quadftc: warning: gradient_free.methods has {', '.join(json.dumps(m) for m in skipped)}, but "
              f"{'; '.join(skipped.values())}: skipped (gradient_free.methods = {json.dumps(kept)} silences this)",
              file=sys.stderr, flush=True)
        tc = dataclasses.replace(tc, gradient_free={**tc.gradient_free, "methods": kept})
    with jax.enable_x64(tc.cfg.dtype == "float64"):
        return _tune(tc, config_path, out, resume, stream, skipped)


def _tune(tc: TuneConfig, config_path: str, out: str, resume: bool, stream, skipped: dict) -> dict:
    os.makedirs(out, exist_ok=True)
    t_start = time.perf_counter()
    screen_cache = os.path.join(out, "screen.json")
    if tc.train["screen"]:
        _say(stream, f"screening {tc.train['screen']} random gain sets and the initial gains on the {tc.train['n']} "
                     f"training runs, then the best on the {tc.val_spec.runs} validation runs (or reading "
                     f"{screen_cache} of this config) ...")
    with clock.phase("flying"):  # the screening flights (compile: the clock's, from jax's spans)
        p = build(tc, screen_cache)
    if p.screen:
        _say(stream, screen_line(p.screen))
    o = tc.optimizer
    opt = make_optimizer(o["name"], o["learning_rate"], o["schedule"], o["steps"], o["clip_norm"])
    steps = int(o["steps"])
    ckpt = os.path.join(out, "checkpoint.npz")
    st = init_state(opt, p.u0)
    if resume and os.path.exists(ckpt):
        st = load_checkpoint(ckpt, st, tc.fingerprint())
        _say(stream, f"resuming from {ckpt} at step {st.step}")
    elif resume:
        _say(stream, f"no checkpoint in {out}; starting afresh")
    if "timing" not in st.info:
        _say(stream, f"compiling and measuring one gradient ({p.K} start(s) x {p.n_runs} runs x "
                     f"{p.stages[-1][1].horizon:g} s) against a forward pass ...")
        with clock.phase("flying"):
            st.info["timing"] = measure(p)
        _say(stream, f"compiled the gradient in {st.info['timing']['grad_compile_s']:.1f} s; training ...")
        st.info["norm"] = np.asarray(p.data.norm, np.float64).tolist()
        with clock.phase("flying"):
            _checkpoint_points(p, st)
    R = exchange_rate(st.info["timing"], tc.gradient_free["runs_per_gradient"])
    if st.history and st.info.get("runs_per_gradient", R) != R:  # its steps so far were charged the stored rate
        raise ConfigError(f"gradient_free.runs_per_gradient gives {R:.4g} runs per gradient, but the checkpoint in "
                          f"{out} charged its {st.step} steps {st.info['runs_per_gradient']:.4g} (another setting or "
                          "an older quadftc): set it to that number to resume, or tune into another --out")
    st.info["runs_per_gradient"] = R
    every = int(tc.train["eval_every"])

    def on_step(s, rec):
        if s.step % every == 0 or s.step == steps:
            _checkpoint_points(p, s)

    anneal = anneal_steps(tc.train["anneal_frac"], steps)

    def checkpoint(s):
        with clock.phase("writing"):
            save_checkpoint(ckpt, s, tc.fingerprint())

    with clock.phase("flying"):  # training steps and validations
        st = train(st, opt, p, steps, float(tc.train["eps_start"]), anneal, R, checkpoint=checkpoint,
                   checkpoint_every=int(o["checkpoint_every"]), on_step=on_step, stream=stream)
        if st.info["points"][-1]["step"] != st.step:  # stopped early between validations
            _checkpoint_points(p, st)
        best = st.info["best"]
        base = _baselines(p, tc, st.history[-1]["runs"], out, stream)
    by = pick(tc.heldout["gains"], best["validation"], base)
    if by == "gradient":
        tuned = p.gains({n: np.asarray(v) for n, v in best["u"].items()})
        how = (f"the gradient's best iterate by validation (step {best['step']} of {steps}, start {best['start']} "
               f"of {p.K})")
    else:
        tuned = replace(tc.base, **{n: np.asarray(v) for n, v in base[by]["gains"].items()})
        how = (f"{by}'s result, the lowest validation cost of the gradient's best iterate and the baselines "
               "(heldout.gains = \"best\")")
    with clock.phase("writing"):
        label = registry.controller(tc.space.controller).label.split(" (")[0]
        c = tc.space.controller
        spec = c if c in registry.CONTROLLERS else tc.raw["gains"]["controller"]
        flag = "" if c == "anftsmc" else f" --controller {spec}"
        _write_tuned(out, tuned, f"{label} gains tuned by `quadftc tune {configs.shown(config_path)}{flag}`: {how}",
                     tc.space)
        write_gains(os.path.join(out, "initial_gains.toml"), tc.base, "the initial gains of the tune config", tc.space)
    _say(stream, f"held-out proof campaign: {tc.heldout_spec.runs} runs x {tc.cfg.horizon:g} s, initial and tuned "
                 f"gains ({how})")
    with clock.phase("flying"):  # the held-out campaigns keep their own phases
        pair, held_cost = prove(p, tuned, out, resume, stream is not None)
    with clock.phase("metrics"):
        report = summarise(p, st, base, pair, held_cost, time.perf_counter() - t_start, by)
    report["skipped_baselines"] = skipped
    with clock.phase("writing"):  # report.json, report.md (loss_curve.png: plots)
        write_report(out, report, st, base)
    clock.report(os.path.join(out, "report.json"))
    return report


def _write_tuned(out: str, tuned, note: str, space: Space) -> None:
    """out/gains.toml, unless out/heldout/tuned holds the proof of other gains (a folder tuned before with
    another pick, e.g. another heldout.gains): then a ConfigError, with gains.toml left as it was."""
    path = os.path.join(out, "gains.toml")
    tmp = path + ".new"
    write_gains(tmp, tuned, note, space)
    manifest = os.path.join(out, "heldout", "tuned", "manifest.json")
    try:
        with open(manifest) as f:
            flown = json.load(f).get("gains")
    except (OSError, ValueError, AttributeError):
        flown = None
    if flown is not None and flown != read_toml(tmp):
        os.remove(tmp)
        raise ConfigError(f"{os.path.join(out, 'heldout')} holds the held-out proof of other tuned gains than "
                          "this run picks (another heldout.gains, or other baselines); remove that folder to fly "
                          "the proof again, or tune into another --out")
    os.replace(tmp, path)


def pick(rule: str, gradient_validation: float, baselines: dict) -> str:
    """Which gain set gains.toml holds and the proof flies (``heldout.gains``): "gradient", or under rule
    "best" the name of the lowest validation cost among the gradient's best iterate and the baselines (the
    gradient on a tie; a baseline without a finite validation cost is never picked)."""
    if rule == "gradient":
        return "gradient"
    cands = {"gradient": gradient_validation, **{m: b["validation"] for m, b in baselines.items()}}
    ok = {m: v for m, v in cands.items() if v is not None and np.isfinite(v)}
    return min(ok, key=lambda m: (ok[m], m != "gradient"))


def prove(p: Problem, tuned, out: str, resume: bool, progress: bool) -> tuple[dict, np.ndarray]:
    """The held-out proof of ``tuned`` (the tuned group's gains) against the initial gains, whose gains files are
    out/gains.toml and out/initial_gains.toml: (``proof.paired`` of the two campaigns flown into out/heldout,
    the (2, runs) held-out run costs with the deployed sign)."""
    tc = p.tc
    cols = proof.fly(tc.heldout_spec, os.path.join(out, "heldout"),
                     {"initial": os.path.join(out, "initial_gains.toml"), "tuned": os.path.join(out, "gains.toml")},
                     int(tc.heldout["chunk"]), resume, progress, tc.space.controller)
    held = cast_batch(batch_of(tc.heldout_spec, tc.params)[0], p.dtype)
    return proof.paired(cols["initial"], cols["tuned"]), p.run([tc.base, tuned], held, p.cfg_full).costs


def _baselines(p: Problem, tc: TuneConfig, budget_runs: float, out: str, stream) -> dict:
    """CMA-ES and TPE on the training cost (deployed sign, final training horizon), each with the gradient
    method's budget in simulated runs; cached in out/baselines.json (reused for the same config)."""
    path = os.path.join(out, "baselines.json")
    key = {"fingerprint": tc.fingerprint(), "gradient_free": tc.gradient_free, "budget_runs": budget_runs}
    if os.path.exists(path):
        try:
            with open(path) as f:
                cached = json.load(f)
            if cached.get("key") == key:
                return cached["methods"]
        except (OSError, ValueError):
            pass
    n_evals = int(budget_runs // p.n_runs)
    with jax.enable_x64(True):
        z0 = z_from_gains(tc.space, tc.base, p.bounds)

    def many(zs):
        gains = [p.gains_z(z) for z in zs]
        return p.agg(p.run(gains, p.train, p.cfg_train_final).costs)

    gf = tc.gradient_free
    methods = {}
    for m in gf["methods"]:
        _say(stream, f"gradient-free baseline {m}: {n_evals} evaluations x {p.n_runs} runs (the gradient method's "
                     f"budget, {budget_runs:.0f} runs)")
        t0 = time.perf_counter()
        if m == "cmaes":
            z, hist = cmaes(many, z0, n_evals, int(gf["seed"]), float(gf["cmaes_sigma"]), int(gf["cmaes_popsize"]))
        else:
            z, hist = tpe(lambda z: float(many([z])[0]), z0, n_evals, int(gf["seed"]))
        g = p.gains_z(z)
        val = p.run([g], p.val, p.cfg_full)
        hist = [(k, c, b if np.isfinite(b) else None) for k, c, b in hist]
        methods[m] = {"gains": {n: np.asarray(getattr(g, n)).tolist() for n in tc.space.fields}, "history": hist,
                      "n_evals": len(hist), "runs": len(hist) * p.n_runs, "wall_s": time.perf_counter() - t0,
                      "final_train_cost": hist[-1][2], "validation": json_ready(p.agg(val.costs)[0]),
                      "validation_success": float(np.mean(val.margin_min > 0))}
    results.write_json(path, {"key": key, "methods": methods})
    return methods


def _say(stream, msg):
    if stream is not None:
        print(msg, file=stream, flush=True)
