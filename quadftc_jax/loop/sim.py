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

from quadftc_jax.interface import Nominal  # noqa: F401 (re-exported)
from quadftc_jax.loop import lanes as lanes_mod
from quadftc_jax.loop import single_run
from quadftc_jax.loop.closed_loop import (  # noqa: F401 (re-exported)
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
from quadftc_jax.loop.start import validate_start
from quadftc_jax.loop.step import (  # noqa: F401 (re-exported)
    DIVERGED,
    initial_carry,
    rk4_step,
    run_ok,
    step_fn,
    step_inputs,
    to_batch,
)
from quadftc_jax.model.disturbance import noise_seed
from quadftc_jax.model.params import Params, SimConfig, validate_config, validate_params, with_defaults
from quadftc_jax.model.scenarios import Scenario, paper, validate_scenario
from quadftc_jax.pytree import cast_floats


def _rollout_seeded(params: Params, scen: Scenario, seed, cfg: SimConfig):
    """The time loop on any trailing batch shape: leaves of params / scen / seed are per-run arrays
    with the run axes LAST ((6,) -> (6, B), () -> (B,); seed (2, *batch)), so each kernel works on
    contiguous (n, B) blocks; a leaf shared by all runs may have run axes of size 1 ((6,) -> (6, 1)):
    the batch shape is the seed's. Returns (Record stacked over T first, final State), batch axes last.
    ``cfg.control_rate`` > 0: the sampled-data loop of ``digital`` instead."""
    if cfg.control_rate:
        from quadftc_jax.loop.digital import rollout_seeded  # (digital builds on this module)
        return rollout_seeded(params, scen, seed, cfg)
    k = cfg.log_every
    step, record = step_fn(params, scen, seed, cfg)
    if cfg.remat == "step":
        step = jax.checkpoint(step)
    full = to_batch(seed)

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


def prepare(scenario: Scenario, params: Params, config: SimConfig, key) -> tuple[Scenario, Params]:
    """Check one run's inputs as ``simulate`` does (ValueError naming the field) and give a plug-in controller
    its default gains unless given: (scenario, params)."""
    if isinstance(key, (int, np.integer)) and not 0 <= key < 2**32:
        raise ValueError(f"seed = {key}: must be an integer in [0, 2**32)")
    validate_config(config)
    params = with_defaults(params, [config.controller])  # a plug-in's gains: its defaults unless given
    validate_params(params)
    validate_scenario(scenario)
    validate_start(params, scenario, config)
    return scenario, params


def simulate(scenario: Scenario | None = None, params: Params | None = None,
             config: SimConfig | None = None, key=0, on_compiled=None):
    """Validate, run one closed loop (jitted) and return its Record as numpy arrays.

    scenario: default ``scenarios.paper()``; params: default ``Params.paper()``; config: default
    ``SimConfig()``; key: int seed in [0, 2**32) or a jax PRNG key (the disturbance draws);
    on_compiled: called with the compile time [s] before the run flies (not called when already compiled).
    """
    scenario = paper() if scenario is None else scenario
    params = Params.paper() if params is None else params
    config = SimConfig() if config is None else config
    scenario, params = prepare(scenario, params, config, key)
    with jax.enable_x64(config.dtype == "float64"):
        key = jax.random.key(key) if isinstance(key, (int, np.integer)) else key
        p = cast_floats(params, config.jnp_dtype)
        s = cast_floats(scenario, config.jnp_dtype)
        run, compile_s = compiled_rollout(p, s, key, config)
        if compile_s and on_compiled is not None:
            on_compiled(compile_s)
        recs, _ = run(p, s, key, config)
        return Record(*(None if a is None else np.asarray(a) for a in recs))
