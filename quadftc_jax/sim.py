"""The closed loop in time: RK4 steps of ``closed_loop.derivative`` (plant + command filter + the
registered controller + estimators) inside ``lax.scan``.

``rollout`` is pure and jittable (vmap it over scenarios, keys or params); ``rollout_batch`` runs B at
once batch-last; ``simulate`` validates inputs, handles the dtype and returns numpy.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from . import lanes as lanes_mod
from . import single_run
from .closed_loop import (  # noqa: F401 (re-exported)
    Record,
    State,
    derivative,
    estimators,
    exogenous,
    has_estimate,
    initial_state,
    nominal_of,
    record_sizes,
    runs_estimator,
)
from .interface import Nominal  # noqa: F401 (re-exported)
from .model.disturbance import disturbance, noise_seed
from .numerics import once, usum
from .params import Params, SimConfig, validate_config, validate_params
from .pytree import cast_floats
from .scenarios import Scenario, paper, validate_scenario
from .start import validate_start

DIVERGED = 1e6  # |plant state| above this counts as diverged


def run_ok(state: State, batch_ndim: int):
    """Per run (shape = the trailing ``batch_ndim`` axes): every entry of every leaf finite and every
    |plant entry| < DIVERGED. Computed as one sum per run (a NaN or inf anywhere makes it non-finite;
    a finite sum can overflow only if some entry is already near 1e38 / 100), computed ``once``:
    else ``where(keep, .)`` over the (12, 6, B) observer recomputes it for every entry."""
    rows = lambda a: jnp.abs(a.reshape((-1,) + a.shape[a.ndim - batch_ndim:]))
    total = sum(usum(rows(a)) for a in jax.tree_util.tree_leaves(state))
    total = total + usum(jnp.where(rows(state.plant) < DIVERGED, 0.0, jnp.inf))
    return jnp.isfinite(once(total))


def rk4_step(f, state, dt, at_start, at_mid, at_end, scan: bool = False):
    """Classical RK4 on a pytree state; f(state, arg) -> (state_dot, aux), where arg describes the
    stage's instant (the time, or precomputed time signals). Returns (new, aux at stage 1).

    ``scan``: the four stages are one ``lax.scan`` over (stage offset, weight, instant), so f is
    compiled once instead of four times (``SimConfig.rk4``: smaller programs and faster gradients,
    slower batch-last forward runs)."""
    axpy = lambda s, k, h: jax.tree_util.tree_map(lambda a, b: a + h * b, s, k)
    if not scan:
        k1, aux = f(state, at_start)
        k2, _ = f(axpy(state, k1, 0.5 * dt), at_mid)
        k3, _ = f(axpy(state, k2, 0.5 * dt), at_mid)
        k4, _ = f(axpy(state, k3, dt), at_end)
        new = jax.tree_util.tree_map(lambda s, a, b, c, e: s + (dt / 6.0) * (a + 2.0 * b + 2.0 * c + e),
                                     state, k1, k2, k3, k4)
        return new, aux
    dtype = jnp.result_type(dt)
    ats = jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), at_start, at_mid, at_mid, at_end)
    h = jnp.asarray([0.0, 0.5, 0.5, 1.0], dtype) * dt
    w = jnp.asarray([1.0, 2.0, 2.0, 1.0], dtype)

    def stage(carry, x):  # carry: (sum of w_j k_j so far, k of the previous stage)
        acc, k = carry
        hj, wj, at = x
        kj, aux = f(axpy(state, k, hj), at)
        return (axpy(acc, kj, wj), kj), aux

    zero = jax.tree_util.tree_map(jnp.zeros_like, state)
    (acc, _), aux = jax.lax.scan(stage, (zero, zero), (h, w, ats))  # a dropped aux is removed as dead code
    return jax.tree_util.tree_map(lambda s, a: s + (dt / 6.0) * a, state, acc), jax.tree_util.tree_map(
        lambda a: a[0], aux)


def step_inputs(params: Params, scen: Scenario, seed, i, cfg: SimConfig):
    """The time-only signals of step i: (Exo at the step's 3 RK4 stage instants t_i, t_i + dt/2,
    t_i + dt, stacked on a leading axis of 3; the disturbance d (6, *batch), held over the step).

    Computed ``once``: else XLA:CPU re-evaluates them inside every kernel of the four stages that
    reads them (28 % of the batched loop's time)."""
    dtype = cfg.jnp_dtype
    t = (jnp.asarray(i).astype(dtype) + jnp.array([0.0, 0.5, 1.0], dtype)) * jnp.asarray(cfg.dt, dtype)
    exo = jax.vmap(lambda tt: exogenous(params, scen, tt, 0.25 * cfg.dt))(t)
    return jax.tree_util.tree_map(once, (exo, disturbance(seed, i, scen.noise, dtype)))


def step_fn(params: Params, scen: Scenario, seed, cfg: SimConfig):
    """The closed loop's RK4 step as scan bodies: (``step``: ((State, alive), i) -> ((State, alive),
    Record at the step's start), ``record``: ((State, alive), i) -> that Record alone, without the step).
    Leaves of params / scen / seed per-run, batch axes last (see ``_rollout_seeded``); a step that makes
    the state non-finite or larger than DIVERGED is undone and alive turns False."""
    dtype = cfg.jnp_dtype
    nom = nominal_of(params, scen)
    dt = jnp.asarray(cfg.dt, dtype)

    discrete = {n: E for n, E in estimators(cfg).items() if E.rhs is None}
    scan = cfg.rk4 == "scan" or (cfg.rk4 == "auto" and jnp.ndim(seed) == 1)  # auto: one run (seed (2,)) scans

    def stage_one(state, i):
        """(f, the continuous state, stage instants, discrete updates) of step i; a discrete estimator
        runs at the step rate: update, hold its output over the step, predict after it."""
        exo, d = step_inputs(params, scen, seed, i, cfg)
        pick = lambda j: jax.tree_util.tree_map(lambda a: a[j], exo)
        upd = {n: E.update(getattr(state, E.slot), state.plant, seed, i, params, scen) for n, E in discrete.items()}
        held = {n: E.read(upd[n][0], None, params) for n, E in discrete.items()}
        f = lambda s, e: derivative(s, e, d, params, scen, nom, cfg, held)
        cont = state._replace(**{E.slot: None for E in discrete.values()})
        cont = cont._replace(u_int=jnp.zeros_like(state.u_int) if discrete else None)
        return f, cont, pick, upd

    def step(carry, i):
        state, alive = carry
        f, cont, pick, upd = stage_one(state, i)
        new, rec = rk4_step(f, cont, dt, pick(0), pick(1), pick(2), scan)
        new = new._replace(**{E.slot: E.predict(*upd[n], new.u_int, pick(0), nom, params, cfg, dt)
                              for n, E in discrete.items()})
        keep = alive & run_ok(new, alive.ndim)
        new = jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), new, state)
        return (new, keep), rec._replace(alive=alive)

    def record(carry, i):
        state, alive = carry
        f, cont, pick, _ = stage_one(state, i)
        return f(cont, pick(0))[1]._replace(alive=alive)

    return step, record


def _to_batch(seed):
    """Broadcast of a batch-last array to the seed's run axes ((..., 1) -> (..., *batch))."""
    batch = jnp.shape(seed)[1:]
    return lambda a: jnp.broadcast_to(a, jnp.shape(a)[:jnp.ndim(a) - len(batch)] + batch)


def initial_carry(params: Params, scen: Scenario, seed, cfg: SimConfig):
    """The carry of ``step_fn`` at t = 0: (initial State, alive = True), every leaf with the seed's
    run axes. Shared leaves (run axes of size 1) are broadcast first: ``initial_state`` concatenates
    p0, v0 and the t = 0 terms, which must agree in shape (t = 0 only; the loop keeps them shared)."""
    full = _to_batch(seed)
    params, scen = jax.tree_util.tree_map(full, (params, scen))
    return jax.tree_util.tree_map(full, initial_state(params, scen, cfg)), jnp.ones(jnp.shape(seed)[1:], bool)


def _rollout_seeded(params: Params, scen: Scenario, seed, cfg: SimConfig):
    """The time loop on any trailing batch shape: leaves of params / scen / seed are per-run arrays
    with the run axes LAST ((6,) -> (6, B), () -> (B,); seed (2, *batch)), so each kernel works on
    contiguous (n, B) blocks; a leaf shared by all runs may have run axes of size 1 ((6,) -> (6, 1)):
    the batch shape is the seed's. Returns (Record stacked over T first, final State), batch axes last.
    ``cfg.control_rate`` > 0: the sampled-data loop of ``digital`` instead."""
    if cfg.control_rate:
        from .digital import rollout_seeded  # (digital builds on this module)
        return rollout_seeded(params, scen, seed, cfg)
    k = cfg.log_every
    step, record = step_fn(params, scen, seed, cfg)
    if cfg.remat == "step":
        step = jax.checkpoint(step)
    full = _to_batch(seed)

    def block(carry, b):
        """log_every steps from step b * k, and the Record at their start. With k > 1 the Record comes
        from its own stage-one evaluation, so the step is compiled once, not twice (with and without
        the Record), for one derivative evaluation in 4 k more: a reverse-mode gradient compiles in about
        half the time (forward programs 5-15 % faster, at the same run speed)."""
        i0 = b * k
        if k == 1:
            carry, rec = step(carry, i0)
        else:
            rec = record(carry, i0)
            carry, _ = jax.lax.scan(lambda c, j: (step(c, i0 + j)[0], None), carry, jnp.arange(k))
        return carry, jax.tree_util.tree_map(full, rec)  # fields from shared params alone (e.g. mu) have lane axis 1

    if cfg.remat == "block":
        block = jax.checkpoint(block)
    (final, _), recs = jax.lax.scan(block, initial_carry(params, scen, seed, cfg), jnp.arange(cfg.n_records))
    return recs, final


def rollout(params: Params, scen: Scenario, key, cfg: SimConfig):
    """One closed-loop run. Returns (Record stacked over cfg.n_records samples, final State).

    Pure and jittable; vmap over any of params / scen / key (or use ``rollout_batch``, faster).
    Every cfg.log_every-th step is logged. A step that makes the state non-finite or larger than
    DIVERGED freezes the run (alive = False).
    """
    return _rollout_seeded(params, scen, noise_seed(key), cfg)


def default_lanes() -> int:
    """Runs integrated side by side in ``rollout_batch``: on CPU this machine's calibrated best (the working
    set of one derivative evaluation then stays in cache; ``quadftc bench --calibrate-lanes``), 128 when
    not calibrated; all at once elsewhere; ``QUADFTC_LANES`` overrides (see ``lanes``)."""
    return lanes_mod.default_lanes(jax.default_backend())


def rollout_batch(params: Params, scen: Scenario, keys, cfg: SimConfig, lanes: int | None = None,
                  in_axes=(0, 0)):
    """B runs at once: the same numbers as ``jax.vmap(rollout, in_axes=(*in_axes, 0, None))``.

    ``in_axes`` = (params axes, scen axes), each 0 or None, or a pytree prefix of params / scen with
    0 or None at its leaves, as in ``jax.vmap``: a leaf under 0 has a leading batch axis B (one value
    per run); a leaf under None is shared by all runs (no batch axis; it is then read once per kernel
    instead of once per run: shared params ran 742k against 677k steps/s on one core, batch 1024).
    keys (B,). Returns (recs, final) batch-first like the vmap: Record leaves (B, T, ...), State
    leaves (B, ...).

    Internally the batch axis is moved last (state (12, lanes), observer (12, 6, lanes); shared
    leaves (..., 1)) so that each kernel is a contiguous loop over runs, and the batch is cut into
    groups of ``lanes`` runs (static; default ``default_lanes()``; 0 = all B together) integrated
    one group after another (``lax.map``; B is padded up to a multiple of lanes with copies of run 0,
    dropped at the end).
    """
    ax_p, ax_s = in_axes
    for ax in jax.tree_util.tree_leaves(in_axes, is_leaf=lambda x: x is None):
        if ax is not None and (type(ax) is not int or ax != 0):
            raise ValueError(f"rollout_batch: in_axes entries must be 0 or None, got {ax!r}")
    if any(E.per_run for E in estimators(cfg).values()):  # e.g. the TSEKF's matrix algebra: plain vmap
        return jax.vmap(rollout, in_axes=(ax_p, ax_s, 0, None))(params, scen, keys, cfg)
    B = keys.shape[0]
    lanes = default_lanes() if lanes is None else lanes
    lanes = B if lanes <= 0 or lanes >= B else lanes
    groups = -(-B // lanes)
    pad = groups * lanes - B
    seeds = jax.vmap(noise_seed)(keys)

    def grouped(a):  # (B, ...) -> (groups, ..., lanes)
        a = jnp.asarray(a)
        if pad:
            a = jnp.concatenate([a, jnp.broadcast_to(a[:1], (pad,) + a.shape[1:])])
        return jnp.moveaxis(a.reshape((groups, lanes) + a.shape[1:]), 1, -1)

    def shared(a):  # (...) -> (groups, ..., 1)
        a = jnp.asarray(a)
        return jnp.broadcast_to(a[..., None], (groups,) + a.shape + (1,))

    def ungrouped(a):  # (groups, ..., lanes) -> (B, ...)
        a = jnp.moveaxis(a, -1, 1)
        return a.reshape((groups * lanes,) + a.shape[2:])[:B]

    def place(axes, tree):
        one = lambda ax, sub: jax.tree_util.tree_map(grouped if ax == 0 else shared, sub)
        return jax.tree_util.tree_map(one, axes, tree, is_leaf=lambda x: x is None)

    run = lambda args: _rollout_seeded(*args, cfg)
    tree = (place(ax_p, params), place(ax_s, scen), grouped(seeds))
    out = jax.lax.map(run, tree) if groups > 1 else jax.tree_util.tree_map(
        lambda a: a[None], run(jax.tree_util.tree_map(lambda a: a[0], tree)))
    return jax.tree_util.tree_map(ungrouped, out)


_rollout_jit = single_run.Jit(rollout)
_EXECUTABLES: dict = {}  # compiled rollouts by (config, input structure, shapes and dtypes)


def compiled_rollout(params: Params, scen: Scenario, key, cfg: SimConfig):
    """(the compiled ``rollout`` for these inputs, compile time [s], 0.0 when compiled before in this process)."""
    args = (params, scen, key, cfg)
    sig = (jax.tree_util.tree_structure(args), tuple((a.shape, str(a.dtype)) for a in jax.tree_util.tree_leaves(args)))
    if sig in _EXECUTABLES:
        return _EXECUTABLES[sig], 0.0
    t0 = time.perf_counter()
    _EXECUTABLES[sig] = _rollout_jit.lower(*args).compile()
    return _EXECUTABLES[sig], time.perf_counter() - t0


def simulate(scenario: Scenario | None = None, params: Params | None = None,
             config: SimConfig | None = None, key=0, on_compiled=None):
    """Validate, run one closed loop (jitted) and return its Record as numpy arrays.

    scenario: default ``scenarios.paper()``; params: default ``Params.paper()``; config: default
    ``SimConfig()``; key: int seed in [0, 2**32) or a jax PRNG key (the disturbance draws);
    on_compiled: called with the compile time [s] before the run flies (not called when already compiled).
    """
    if isinstance(key, (int, np.integer)) and not 0 <= key < 2**32:
        raise ValueError(f"seed = {key}: must be an integer in [0, 2**32)")
    scenario = paper() if scenario is None else scenario
    params = Params.paper() if params is None else params
    config = SimConfig() if config is None else config
    validate_config(config)
    validate_params(params)
    validate_scenario(scenario)
    validate_start(params, scenario, config)
    with jax.enable_x64(config.dtype == "float64"):
        key = jax.random.key(key) if isinstance(key, (int, np.integer)) else key
        p = cast_floats(params, config.jnp_dtype)
        s = cast_floats(scenario, config.jnp_dtype)
        run, compile_s = compiled_rollout(p, s, key, config)
        if compile_s and on_compiled is not None:
            on_compiled(compile_s)
        recs, _ = run(p, s, key, config)
        return Record(*(np.asarray(a) for a in recs))
