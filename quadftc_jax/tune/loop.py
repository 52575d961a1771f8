"""The optax loop: optimiser by name, global-norm clipping, learning-rate schedule, eps annealing,
skipped non-finite steps, checkpoints and a bit-for-bit resume."""

from __future__ import annotations

import json
import os
import sys
import time
import zipfile
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from quadftc_jax.tune.engine import loss_and_grad
from quadftc_jax.tune.objective import TERMS

SCHEDULES = ("constant", "cosine", "exponential", "warmup_cosine")
MAX_CONSECUTIVE_SKIPS = 5


def make_optimizer(name: str, learning_rate: float, schedule: str, steps: int, clip_norm: float):
    """optax.<name>(learning_rate=schedule), after clip_by_global_norm(clip_norm) if clip_norm > 0."""
    fn = getattr(optax, name, None) if isinstance(name, str) and not name.startswith("_") else None
    _require(callable(fn), f"optimizer.name = {name!r} is not an optax optimiser (e.g. adam, adamw, sgd, lion)")
    _require(isinstance(learning_rate, (int, float)) and np.isfinite(learning_rate) and learning_rate > 0,
             f"optimizer.learning_rate = {learning_rate!r} must be a finite number > 0")
    _require(schedule in SCHEDULES, f"optimizer.schedule = {schedule!r}; expected one of {SCHEDULES}")
    lr = {"constant": lambda: learning_rate,
          "cosine": lambda: optax.cosine_decay_schedule(learning_rate, max(steps, 1), alpha=0.1),
          "exponential": lambda: optax.exponential_decay(learning_rate, max(steps, 1), decay_rate=0.1),
          "warmup_cosine": lambda: optax.warmup_cosine_decay_schedule(0.0, learning_rate, max(steps // 10, 1),
                                                                      max(steps, 2), end_value=0.1 * learning_rate),
          }[schedule]()
    try:
        opt = fn(learning_rate=lr)
    except TypeError as e:
        raise ValueError(f"optimizer.name = {name!r}: optax.{name}(learning_rate=...) failed ({e})") from e
    _require(isinstance(opt, optax.GradientTransformation), f"optimizer.name = {name!r} is not an optax optimiser")
    return optax.chain(optax.clip_by_global_norm(clip_norm), opt) if clip_norm > 0 else opt


def _require(ok, msg):
    if not ok:
        raise ValueError(msg)


def eps_scale(step: int, start: float, anneal_steps: int) -> float:
    """Boundary-layer factor at a step: linear from ``start`` to 1 over ``anneal_steps`` steps, then 1."""
    if anneal_steps <= 0:
        return 1.0
    return 1.0 + (start - 1.0) * max(0.0, 1.0 - step / anneal_steps)


@dataclass
class TrainState:
    """Everything a resume needs: the iterate, the optimiser state, the step and the history."""

    u: dict
    opt_state: object
    step: int = 0
    history: list = field(default_factory=list)  # one dict per step
    skipped: list = field(default_factory=list)  # steps whose loss or gradient was non-finite
    info: dict = field(default_factory=dict)  # run-level facts to keep across a resume (JSON-able)


def save_checkpoint(path: str, st: TrainState, fingerprint: str) -> None:
    """Atomic npz: leaves of u and of the optimiser state (exact dtypes), step, history, config fingerprint."""
    leaves = jax.tree_util.tree_leaves((st.u, st.opt_state))
    arrays = {f"leaf_{i:04d}": np.asarray(x) for i, x in enumerate(leaves)}
    meta = json.dumps({"step": st.step, "history": st.history, "skipped": st.skipped, "info": st.info,
                       "fingerprint": fingerprint})
    tmp = path + ".tmp.npz"
    np.savez(tmp, meta=np.array(meta), **arrays)
    os.replace(tmp, path)


def load_checkpoint(path: str, template: TrainState, fingerprint: str) -> TrainState:
    """The state saved by ``save_checkpoint``; refuses a checkpoint written under another config, and one
    that cannot be read (truncated, corrupted, not a checkpoint), naming it."""
    try:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            leaves = [z[f"leaf_{i:04d}"] for i in range(len([k for k in z.files if k.startswith("leaf_")]))]
        fp = meta["fingerprint"]
        step, history, skipped, info = meta["step"], meta["history"], meta["skipped"], meta["info"]
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path}: not a readable checkpoint ({type(e).__name__}: {e}); start afresh without "
                         "--resume, or in another --out folder") from e
    if fp != fingerprint:
        raise ValueError(f"{path} was written by a different tune config; refusing to resume "
                         "(start afresh without --resume, or in another --out folder)")
    treedef = jax.tree_util.tree_structure((template.u, template.opt_state))
    if treedef.num_leaves != len(leaves):
        raise ValueError(f"{path}: checkpoint does not match this problem's parameters")
    u, opt_state = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(x) for x in leaves])
    return TrainState(u, opt_state, step, history, skipped, info)


def init_state(opt, u0) -> TrainState:
    """The state of K optimisations at u0 (leading (K,) axis): one optimiser state per start."""
    return TrainState(u0, jax.vmap(opt.init)(u0))


def _finite_rows(tree, K: int) -> np.ndarray:
    """(K,) bool: every leaf finite in each start's row."""
    rows = [np.all(np.isfinite(np.asarray(x).reshape(K, -1)), axis=1) for x in jax.tree_util.tree_leaves(tree)]
    return np.all(np.stack(rows), axis=0)


def _where(keep, new, old):
    def pick(a, b):
        k = jnp.asarray(keep).reshape((-1,) + (1,) * (jnp.ndim(a) - 1))
        return jnp.where(k, a, b)

    return jax.tree_util.tree_map(pick, new, old)


def train(st: TrainState, opt, problem, steps: int, eps_start: float, anneal_steps: int, runs_per_grad: float,
          checkpoint=None, checkpoint_every: int = 0, on_step=None, stream=sys.stdout) -> TrainState:
    """Run the optax loop of K starts at once from ``st.step`` to ``steps``. ``problem`` has data, train,
    cfg_at(step), spec, reqs, n_runs, K and cfg_train_final (the horizon the budget is counted in).

    A start whose loss or gradient is non-finite at a step keeps its iterate and optimiser state; the step
    is recorded in ``st.skipped``; after MAX_CONSECUTIVE_SKIPS in a row for one start training stops early:
    ``st.info["stopped"]`` says why (the learning rate, the crashed training runs) and the caller goes on
    with the iterates validated so far (a resumed state that stopped does not train again).
    ``checkpoint(st)`` is called every ``checkpoint_every`` steps, at the end and at an early stop.
    A step of B runs at horizon h counts K B runs_per_grad h / H simulated runs of the final training
    horizon H, on top of the runs of the screen that chose the starts (``problem.screen_runs``).
    """
    update = jax.jit(jax.vmap(lambda u, s, g: opt.update(g, s, u)))
    K = problem.K
    consecutive = np.zeros(K, int)
    H = problem.cfg_train_final.horizon
    runs = st.history[-1]["runs"] if st.history else problem.screen_runs
    while st.step < steps and "stopped" not in st.info:
        k = st.step
        t0 = time.perf_counter()
        scale = eps_scale(k, eps_start, anneal_steps)
        cfg = problem.cfg_at(k)
        out = loss_and_grad(st.u, jnp.asarray(scale, problem.dtype), problem.data, problem.train, cfg,
                            problem.spec, problem.reqs, problem.tc.space)
        loss = np.asarray(out.loss, np.float64)
        gnorm = np.asarray(jax.vmap(optax.tree.norm)(out.grad), np.float64)
        n_bad = (problem.n_runs - np.sum(np.asarray(out.ok), axis=1)).astype(int)
        good = np.isfinite(loss) & np.isfinite(gnorm)
        updates, new_state = update(st.u, st.opt_state, out.grad)
        new_u = optax.apply_updates(st.u, updates)
        good &= _finite_rows(new_u, K)
        st.u, st.opt_state = _where(good, new_u, st.u), _where(good, new_state, st.opt_state)
        consecutive = np.where(good, 0, consecutive + 1)
        if not good.all():
            st.skipped.append(k)
        st.step = k + 1
        dt = time.perf_counter() - t0
        runs += K * problem.n_runs * runs_per_grad * cfg.horizon / H
        fin = lambda a: [float(x) if np.isfinite(x) else None for x in a]
        rec = {"step": k, "horizon_s": cfg.horizon, "loss": fin(loss), "grad_norm": fin(gnorm), "eps_scale": scale,
               "bad_runs": n_bad.tolist(), "skipped": (~good).tolist(), "s_per_step": dt, "runs": runs,
               "terms": np.asarray(out.terms, dtype=np.float64).mean(1).tolist()}
        st.history.append(rec)
        if on_step is not None:
            on_step(st, rec)
        if stream is not None:
            best = np.nanmin(np.where(np.isfinite(loss), loss, np.nan)) if np.isfinite(loss).any() else np.nan
            print(
                f"\rstep {k + 1:4d}/{steps}  h {cfg.horizon:g} s  loss {best:10.5g}{f' (best of {K})' if K > 1 else ''}"
                f"  |grad| {np.nanmax(gnorm):9.3g}  {dt:6.2f} s/step"
                f"{f'  {int((~good).sum())} start(s) skipped' if not good.all() else ''}"
                f"{f'  {int(n_bad.sum())} run(s) dropped' if n_bad.any() else ''}",
                file=stream,
                flush=True,
            )
        if consecutive.max() >= MAX_CONSECUTIVE_SKIPS:
            crashed = np.nanmean(np.asarray(out.terms, np.float64)[..., TERMS.index("crash")])
            st.info["stopped"] = (f"training stopped at step {st.step} of {steps}: steps "
                                  f"{st.skipped[-int(consecutive.max()):]} gave a non-finite loss or gradient in a "
                                  f"row, with {crashed:.0%} of the training runs crashed at the last; lower "
                                  "optimizer.learning_rate (or clip_norm), or start from gains that fly the training "
                                  "runs ([gains.initial])")
            if stream is not None:
                print(f"warning: {st.info['stopped']}", file=stream, flush=True)
        if checkpoint is not None and checkpoint_every and (st.step % checkpoint_every == 0 or st.step == steps
                                                            or "stopped" in st.info):
            checkpoint(st)
    return st
