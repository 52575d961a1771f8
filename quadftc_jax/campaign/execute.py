"""Run chunks of a campaign: one jitted rollout_batch -> vmap(metrics) per (controller, chunk size).

A chunk is a fixed-size block of run indices, flown as ``flown_batch(chunk)`` runs (padded by repeating
its final run, then trimmed), so every chunk of a campaign hits the same compiled function. A campaign that varies
``control_rate`` flies each chunk's runs of one rate together under that rate's program, padded the same
way to one group size per campaign (``rate_group``). Two executors:

- ``local``: one worker thread per local XLA device (``--devices N`` host devices on a CPU), each
  pulling whole chunks from a queue and running them on its device. Results do not depend on
  which device ran a chunk or how many there are (tests/campaign/test_run.py).
- ``ray``: each chunk is a Ray task running the same function in a worker process, on a
  token-authenticated cluster (``ray_cluster.connect``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Iterator

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax.campaign.ray_cluster import connect
from quadftc_jax.campaign.sampling import VEHICLE_GROUP, build, run_keys, sample
from quadftc_jax.campaign.spec import CampaignSpec, from_dict
from quadftc_jax.formats.limits import VECTOR
from quadftc_jax.loop.parallel import on_devices
from quadftc_jax.loop.sim import has_estimate, rollout_batch
from quadftc_jax.model.params import Params
from quadftc_jax.pytree import cast_floats, replace
from quadftc_jax.tools import clock
from quadftc_jax.verdicts import metrics
from quadftc_jax.verdicts.requirements import Requirements, margins

MARGINS = "margins"  # chunk-file key of the (B, n) requirement margins
COMPILE = "compile_s"  # a local chunk's result key: its thread's compile seconds (not saved)
RATE = "control_rate"  # the vary quantity flown as SimConfig.control_rate (one compiled program per value)


def flown_batch(n: int) -> int:
    """The batch a block of n runs is flown as: n rounded up to a multiple of VECTOR. XLA:CPU integrates
    the runs of a lane group in SIMD vectors (16 float32 with AVX-512) plus a scalar remainder loop whose
    last bits can differ (an ASMC run differed in U_R's 7th digit between chunks of 6 and 8); with whole
    vectors, a run's numbers do not depend on the chunk size or its place in the chunk."""
    return -(-max(n, 2) // VECTOR) * VECTOR


def fastest_first(rates) -> list:
    """The distinct control rates [Hz] of ``rates``, fastest first (0, the continuous loop, counts as infinite)."""
    return sorted(np.unique(rates), key=lambda v: -np.inf if v == 0 else -v)


def param_axes(varied: frozenset) -> Params:
    """``rollout_batch`` in_axes prefix for Params: 0 for the groups in ``varied``, None (shared)."""
    return Params(**{f.name: 0 if f.name in varied else None for f in dataclasses.fields(Params)})


def inputs(spec: CampaignSpec, params: Params, idx: np.ndarray) -> tuple:
    """(scenario batch-first, params, varied) of runs ``idx``: params has a batch axis only in the
    groups the campaign varies (``varied``, e.g. {"nftsm"}; "ppf" under ``[ppf] mu0 = "auto"``); the
    others are one copy shared by the runs (read once per kernel instead of once per run). Every
    re-simulation of a run must use this layout to reproduce its numbers bit for bit."""
    return layout(spec, params, sample(spec, idx), len(idx))


def layout(spec: CampaignSpec, params: Params, table: dict, n: int) -> tuple:
    """``inputs`` of the n runs whose quantities are the columns of ``table`` ({quantity name: (n,)},
    as ``sample`` returns them, or points a search chose)."""
    scen, p = build(spec, table, params, n)
    varied = frozenset(name.split(".")[1] for name in table if name.startswith("gains."))
    varied |= {"ppf"} if spec.mu0 == "auto" else set()  # mu0 follows each run's start
    varied |= {VEHICLE_GROUP[name.split(".")[-1]] for name in table if name.startswith("vehicle.")}
    p = replace(p, **{f.name: jax.tree_util.tree_map(lambda a: a[0], getattr(p, f.name))
                      for f in dataclasses.fields(p) if f.name not in varied})
    return scen, p, varied


@functools.cache
def _chunk_fn(cfg, varied: frozenset, reqs: Requirements):
    """The jitted chunk of ``inputs``' layout: (Metrics, requirement margins (B, n)) per run."""
    has_est = has_estimate(cfg)
    axes = param_axes(varied)

    def chunk(p, s, k):
        recs, _ = rollout_batch(p, s, k, cfg, in_axes=(axes, 0))

        def one(r, s1, ppf, act):
            return (metrics.compute(r, s1, ppf, cfg.horizon, has_est, cfg.monitor != "none"),
                    margins(r, s1, ppf, act, cfg.horizon, reqs).value)

        return jax.vmap(one, in_axes=(0, 0, axes.ppf, axes.actuators))(recs, s, p.ppf, p.actuators)

    return jax.jit(chunk)


@functools.cache
def logged_fn(cfg, varied: frozenset):
    """The jitted full-log ``rollout_batch`` of ``inputs``' layout (one per config and varied groups, so a rate,
    controller or campaign flown again in this process reuses its compiled program)."""
    axes = param_axes(varied)
    return jax.jit(lambda p, s, key: rollout_batch(p, s, key, cfg, in_axes=(axes, 0))[0])


def fly_lane(scen, params: Params, cfg, key, varied: frozenset, reqs: Requirements, lanes: int = VECTOR,
             record: bool = True) -> tuple:
    """One run (host numpy scenario and params of one run, a PRNG key) flown as lane 0 of ``lanes`` copies in a
    campaign's layout (the groups in ``varied`` per run, the others shared) by the campaign's own programs:
    (Record of the run or None, its Metrics, its requirement margins (n,) in ``reqs.names`` order), bit for bit
    those of the same run in a campaign or a falsify search (``lanes``: a multiple of VECTOR)."""
    rep = lambda t: jax.tree_util.tree_map(lambda a: np.broadcast_to(np.asarray(a), (lanes, *np.shape(a))), t)
    p = replace(params, **{g: rep(getattr(params, g)) for g in varied})
    s = rep(scen)
    with jax.enable_x64(cfg.dtype == "float64"):
        args = (cast_floats(p, cfg.jnp_dtype), cast_floats(s, cfg.jnp_dtype), jnp.broadcast_to(key, (lanes,)))
        m, marg = _chunk_fn(cfg, varied, reqs)(*args)
        first = lambda t: jax.tree_util.tree_map(lambda a: None if a is None else np.asarray(a)[0], t)
        rec = first(logged_fn(cfg, varied)(*args)) if record else None
        return rec, first(m), np.asarray(marg)[0]


def chunk_indices(runs: int, chunk: int, k: int) -> np.ndarray:
    """Run indices of chunk k (unpadded)."""
    return np.arange(k * chunk, min((k + 1) * chunk, runs))


def run_chunk(spec: CampaignSpec, params: Params, controller: str, idx: np.ndarray, chunk: int,
              device=None) -> dict[str, np.ndarray]:
    """Metrics of runs ``idx`` (at most ``chunk``) under ``controller`` as {field: (len(idx), ...) numpy},
    with the requirement margins under MARGINS, (len(idx), n) in ``spec.requirements.names`` order."""
    return run_table(spec, params, controller, sample(spec, idx), run_keys(spec, idx), device, chunk)


def rate_groups(spec: CampaignSpec, table: dict, n: int) -> list[tuple[float, np.ndarray]]:
    """[(control rate [Hz], positions of its runs)] of the n runs of ``table``: one group per value of
    ``vary.control_rate`` the runs take, or the sim's own rate for all of them."""
    if RATE not in table:
        return [(spec.sim.control_rate, np.arange(n))]
    rates = np.asarray(table[RATE], np.float64)
    return [(float(v), np.nonzero(rates == v)[0]) for v in np.unique(rates)]


def rate_group(spec: CampaignSpec, chunk: int) -> int:
    """Compiled batch size of the runs of one control rate in a chunk: ``flown_batch`` of the largest count
    of one rate in any chunk of ``chunk`` runs of the campaign (grid arithmetic), so that each (controller,
    rate) compiles once; ``flown_batch(chunk)`` where the rate is not a grid quantity."""
    names = [d.name for d in spec.grid]
    if RATE not in names:
        return flown_batch(chunk)
    return flown_batch(_largest_group(spec.runs, tuple(len(d.values) for d in spec.grid), names.index(RATE), chunk))


@functools.cache
def _largest_group(runs: int, lens: tuple[int, ...], pos: int, chunk: int) -> int:
    i = np.arange(runs)
    r = (i % math.prod(lens) // math.prod(lens[pos + 1:])) % lens[pos]  # sampling.grid_index
    return int(np.bincount(i // chunk * lens[pos] + r).max())


def run_table(spec: CampaignSpec, params: Params, controller: str, table: dict, keys, device=None,
              chunk: int | None = None) -> dict[str, np.ndarray]:
    """Metrics of the n runs given by ``table`` ({quantity name: (n,)}) and their disturbance keys (n,), as
    ``run_chunk`` returns them. The runs of each control rate (``rate_groups``) fly together under that
    rate's program, padded by repeating their final run to ``rate_group(spec, chunk)`` runs (``chunk``: the
    campaign's chunk size; None: this table's largest group), and come back in table order."""
    cfg = dataclasses.replace(spec.sim, controller=controller)
    groups = rate_groups(spec, table, len(keys))
    size = rate_group(spec, chunk) if chunk else flown_batch(max(len(sel) for _, sel in groups))
    out: dict[str, np.ndarray] = {}
    for rate, sel in groups:
        pad = np.concatenate([sel, np.full(size - len(sel), sel[-1])])
        res = _fly(spec, params, dataclasses.replace(cfg, control_rate=rate),
                   {k: np.asarray(v)[pad] for k, v in table.items()}, keys[pad], device)
        for k, v in res.items():
            out.setdefault(k, np.empty((len(keys), *v.shape[1:]), v.dtype))[sel] = v[: len(sel)]
    return out


def _fly(spec: CampaignSpec, params: Params, cfg, table: dict, keys, device) -> dict[str, np.ndarray]:
    """One compiled chunk (``_chunk_fn``) of the runs of ``table`` under ``cfg``."""
    scen, p, varied = layout(spec, params, table, len(keys))
    with jax.enable_x64(cfg.dtype == "float64"):
        args = (cast_floats(p, cfg.jnp_dtype), cast_floats(scen, cfg.jnp_dtype), keys)
        if device is not None:
            args = jax.device_put(args, device)
        m, marg = _chunk_fn(cfg, varied, spec.requirements)(*args)
        return {**{k: np.asarray(v) for k, v in m._asdict().items()}, MARGINS: np.asarray(marg)}


Task = tuple[str, int]  # (controller, chunk number)


def local(spec: CampaignSpec, params: Params, chunk: int, tasks: list[Task], devices: list,
          ) -> Iterator[tuple[Task, dict]]:
    """Yield (task, metrics) as chunks finish, one worker thread per device pulling chunks from a queue; each
    result holds under COMPILE the seconds its thread spent compiling for it (under the CLI's clock)."""
    def fly(t, dev):
        t0 = time.time()
        res = run_chunk(spec, params, t[0], chunk_indices(spec.runs, chunk, t[1]), chunk, dev)
        return {**res, COMPILE: clock.thread_compile_s(t0)}

    return pool(tasks, devices, fly)


def pool(jobs: list, devices: list, fly) -> Iterator[tuple]:
    """Yield (job, fly(job, device)) as jobs finish, one worker thread per device pulling jobs from a
    queue (``parallel.on_devices``; in no fixed order); the first exception is re-raised here."""
    for i, res in on_devices(lambda j, d: fly(j, devices[d]), jobs, len(devices)):
        yield jobs[i], res


def _ray_task(raw: dict, gains: dict, controller: str, idx: np.ndarray, chunk: int) -> dict:
    from quadftc_jax.formats.config import gains_from_table

    spec = from_dict(raw)
    return run_chunk(spec, gains_from_table(spec.params(), gains), controller, idx, chunk)


def ray(spec: CampaignSpec, gains: dict, chunk: int, tasks: list[Task], address: str | None,
        ) -> Iterator[tuple[Task, dict]]:
    """Yield (task, metrics) as Ray tasks finish. ``address``: a running cluster (None: start one locally)."""
    import ray as ray_mod

    started = not ray_mod.is_initialized()
    if started:
        connect(ray_mod, address)
    try:
        remote = ray_mod.remote(_ray_task)
        pending = {remote.remote(spec.raw, gains, c, chunk_indices(spec.runs, chunk, k), chunk): (c, k)
                   for c, k in tasks}
        while pending:
            ready, _ = ray_mod.wait(list(pending), num_returns=1)
            for ref in ready:
                yield pending.pop(ref), ray_mod.get(ref)
    finally:
        if started:
            ray_mod.shutdown()
