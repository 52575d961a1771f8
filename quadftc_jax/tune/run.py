"""`quadftc tune`: gradient tuning, the gradient-free baseline at the same budget, held-out validation,
and the results folder (gains.toml, report.json, report.md, checkpoint.npz, plots)."""

from __future__ import annotations

import math
import os
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

from .engine import loss_and_grad
from .gradient_free import tpe
from .loop import TrainState, load_checkpoint, make_optimizer, save_checkpoint, train
from .objective import aggregate
from .problem import Problem, build
from .reparam import TUNABLE, gains_from_z, z_from_gains
from .report import summarise, write_report
from .tconfig import TuneConfig, load


def write_gains(path: str, nftsm, note: str) -> None:
    """A gains file in the form ``config.load_gains`` reads: one [nftsm] table of the tunable gains."""
    lines = [f"# {note}", "# (6,) arrays: x, y, z, phi, theta, psi; c: (3,) phi, theta, psi", "[nftsm]"]
    for n in TUNABLE:
        vals = ", ".join(repr(float(v)) for v in np.asarray(getattr(nftsm, n), dtype=np.float64).ravel())
        lines.append(f"{n} = [{vals}]")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def _time(fn, repeats=2):
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def measure(p: Problem) -> dict:
    """Compile both calls once, then time one gradient and one forward pass on the training batch (best
    of 2), and read the gradient call's XLA memory analysis."""
    one = jnp.asarray(1.0, p.dtype)
    args = (p.u0, one, p.data, p.scen, p.keys, p.cfg, p.spec)
    t0 = time.perf_counter()
    compiled = loss_and_grad.lower(*args).compile()
    t_compile = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    t_grad = _time(lambda: loss_and_grad(*args).loss)
    t_fwd = _time(lambda: p.run(p.tc.params.nftsm, p.train_set, p.cfg_deployed).costs)
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {"grad_compile_s": t_compile, "grad_s": t_grad, "forward_s": t_fwd, "grad_over_forward": t_grad / t_fwd,
            "grad_temp_bytes": int(getattr(mem, "temp_size_in_bytes", 0)),
            "grad_argument_bytes": int(getattr(mem, "argument_size_in_bytes", 0)),
            "grad_output_bytes": int(getattr(mem, "output_size_in_bytes", 0)), "peak_rss_bytes": int(peak_rss)}


def _deployed_loss(p: Problem, nftsm) -> float:
    out = p.run(nftsm, p.train_set, p.cfg_deployed)
    return float(aggregate(jnp.asarray(out.costs), p.spec))


def tune(config_path: str, out: str, resume: bool = False, stream=None) -> dict:
    """Run the whole pipeline; returns the report dict (also written to out/report.json)."""
    tc = load(config_path)
    with jax.enable_x64(tc.cfg.dtype == "float64"):
        return _tune(tc, config_path, out, resume, stream)


def _tune(tc: TuneConfig, config_path: str, out: str, resume: bool, stream) -> dict:
    os.makedirs(out, exist_ok=True)
    t_start = time.perf_counter()
    p = build(tc)
    o = tc.optimizer
    opt = make_optimizer(o["name"], o["learning_rate"], o["schedule"], o["steps"], o["clip_norm"])
    steps = int(o["steps"])
    ckpt = os.path.join(out, "checkpoint.npz")
    st = TrainState(p.u0, opt.init(p.u0))
    if resume and os.path.exists(ckpt):
        st = load_checkpoint(ckpt, st, tc.fingerprint())
        _say(stream, f"resuming from {ckpt} at step {st.step}")
    elif resume:
        _say(stream, f"no checkpoint in {out}; starting afresh")
    if "timing" not in st.info:
        st.info["timing"] = measure(p)
        st.info["initial_deployed_loss"] = _deployed_loss(p, tc.params.nftsm)
        st.info["norm"] = np.asarray(p.data.norm, np.float64).tolist()
        st.info["deployed_curve"] = [[0, 0.0, st.info["initial_deployed_loss"]]]
    rpg = tc.gradient_free["runs_per_gradient"]
    R = float(math.ceil(st.info["timing"]["grad_over_forward"])) if rpg == "measured" else float(rpg)
    st.info["runs_per_gradient"] = R
    every = int(tc.train["eval_every"])

    def on_step(s, rec):
        if s.step % every == 0 or s.step == steps:
            s.info["deployed_curve"].append([s.step, s.step * p.n_runs * R, _deployed_loss(p, p.gains(s.u))])

    anneal = round(tc.train["anneal_frac"] * steps)
    st = train(st, opt, p, steps, float(tc.train["eps_start"]), anneal, R,
               checkpoint=lambda s: save_checkpoint(ckpt, s, tc.fingerprint()),
               checkpoint_every=int(o["checkpoint_every"]), on_step=on_step, stream=stream)
    tuned = p.gains(st.u)
    write_gains(os.path.join(out, "gains.toml"), tuned, f"ANFTSMC gains tuned by `quadftc tune {config_path}` "
                f"({steps} steps, {tc.optimizer['name']})")
    budget_runs = steps * p.n_runs * R
    gf = _gradient_free(p, tc, budget_runs, stream)
    gain_sets = {"paper": tc.params.nftsm, "tuned": tuned}
    if gf is not None:
        gain_sets["tpe"] = gf["gains"]
    _say(stream, f"validating on {p.heldout_set.n} held-out scenarios ({', '.join(gain_sets)}; deployed and exact sign)")
    evals = {sign: {g: p.run(n, p.heldout_set, cfg) for g, n in gain_sets.items()} for sign, cfg in p.cfg_eval.items()}
    report = summarise(p, st, gf, evals, budget_runs, time.perf_counter() - t_start)
    write_report(out, report, p, st, gf, evals)
    return report


def _gradient_free(p: Problem, tc: TuneConfig, budget_runs: float, stream):
    if tc.gradient_free["method"] == "none":
        return None
    n_trials = int(budget_runs // p.n_runs)
    _say(stream, f"gradient-free baseline: Optuna TPE, {n_trials} trials x {p.n_runs} runs = {n_trials * p.n_runs} "
                 f"simulated runs (the gradient method's budget)")
    t0 = time.perf_counter()

    def evaluate(z):
        return _deployed_loss(p, gains_from_z(z, p.tc.params.nftsm, p.bounds))

    def progress(k, c, best):
        if stream is not None and ((k + 1) % 10 == 0 or k + 1 == n_trials):
            print(f"\rtpe trial {k + 1:4d}/{n_trials}  best {best:10.5g}", file=stream, flush=True)

    with jax.enable_x64(True):
        z0 = z_from_gains(tc.params.nftsm, tc.free, p.bounds)
    best_z, hist = tpe(evaluate, z0, n_trials, int(tc.gradient_free["seed"]), progress)
    with jax.enable_x64(True):
        g = jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64),
                                   gains_from_z({k: jnp.asarray(v, jnp.float64) for k, v in best_z.items()},
                                                jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64),
                                                                       tc.params.nftsm),
                                                jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64),
                                                                       p.bounds)))
    return {"gains": g, "history": hist, "n_trials": n_trials, "runs": n_trials * p.n_runs,
            "wall_s": time.perf_counter() - t0}


def _say(stream, msg):
    if stream is not None:
        print(msg, file=stream, flush=True)

