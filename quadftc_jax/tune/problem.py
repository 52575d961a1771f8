"""A tuning problem: the training and validation sets (sampled by the campaign code), the static configs of
each stage, the K starting points and the normalisers."""

from __future__ import annotations

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax.campaign import results, sampling
from quadftc_jax.model.params import SimConfig
from quadftc_jax.pytree import cast_floats, replace
from quadftc_jax.tune.engine import Batch, Data, evaluate, stack_gains
from quadftc_jax.tune.objective import TERMS, aggregate
from quadftc_jax.tune.reparam import _u, check_bounds, gains_from_z, to_gains, z_from_gains
from quadftc_jax.tune.tconfig import TuneConfig
from quadftc_jax.verdicts.metrics import json_ready

FINALISTS = 4  # per start: the screen's best 4 K gain sets by training cost are flown on the validation set


def batch_of(spec, params) -> tuple[Batch, dict]:
    """The runs of a campaign spec as a Batch (numpy leaves, leading (runs,)) and its sampled table,
    checked by ``campaign.sampling.check`` (the first impossible run is named)."""
    idx = np.arange(spec.runs)
    table = sampling.sample(spec, idx)
    scen, p = sampling.build(spec, table, params, spec.runs)
    sampling.check(spec, scen, p, idx)
    return Batch(p, scen, sampling.run_keys(spec, idx)), table


def cast_batch(b: Batch, dtype) -> Batch:
    """A Batch with its float leaves in the simulation dtype (the keys untouched)."""
    return Batch(cast_floats(b.params, dtype), cast_floats(b.scen, dtype), b.keys)


@dataclasses.dataclass
class Problem:
    tc: TuneConfig
    stages: tuple  # ((first step, SimConfig), ...): the training configs of the curriculum, in order
    cfg_train_final: SimConfig  # the deployed sign at the last training horizon (training cost, baselines)
    cfg_full: SimConfig  # the deployed sign at the mission horizon (validation, held-out cost)
    train: Batch  # cast to the simulation dtype
    val: Batch
    train_table: dict  # the sampled quantities of each set (report)
    val_table: dict
    data: Data
    u0: dict  # unconstrained coordinates of the K starts, leading (K,)
    bounds: dict  # free gain -> (lo, hi) float64 arrays
    screen: dict | None = None  # the random screen that chose the starts (train.screen > 0), for the report

    @property
    def screen_runs(self) -> float:
        """Simulated runs (of the final training horizon) the screen spent: the gradient method's budget at step 0."""
        return float(self.screen["runs"]) if self.screen else 0.0

    @property
    def n_runs(self) -> int:
        return self.train.n

    @property
    def K(self) -> int:
        return int(jax.tree_util.tree_leaves(self.u0)[0].shape[0])

    @property
    def dtype(self):
        return self.cfg_full.jnp_dtype

    @property
    def spec(self):
        return self.tc.spec

    @property
    def reqs(self):
        return self.tc.train_spec.requirements

    def cfg_at(self, step: int) -> SimConfig:
        """The training SimConfig of a step (the curriculum's stage)."""
        return [c for first, c in self.stages if first <= step][-1]

    def gains(self, u):
        """Deployed gains (the tuned group's pytree, numpy float64) of one iterate (u without the K axis)."""
        with jax.enable_x64(True):
            g = to_gains(self.tc.space, {k: jnp.asarray(v, jnp.float64) for k, v in u.items()},
                         cast_floats(self.tc.base, jnp.float64),
                         jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), self.bounds))
            return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), g)

    def gains_z(self, z: dict):
        """Deployed gains (numpy float64) of box coordinates z (the gradient-free methods' search space)."""
        with jax.enable_x64(True):
            f64 = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), t)
            g = gains_from_z(self.tc.space, f64(z), f64(self.tc.base), f64(self.bounds))
            return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), g)

    def agg(self, costs: np.ndarray) -> np.ndarray:
        """(G,) aggregate (mean or CVaR) of (G, B) run costs, in float64 whatever the simulation dtype."""
        with jax.enable_x64(True):
            return np.asarray(jax.vmap(lambda c: aggregate(c, self.spec))(jnp.asarray(costs, jnp.float64)), np.float64)

    def run(self, gains: list, batch: Batch, cfg: SimConfig):
        """Forward evaluation (EvalOut, (G, B) arrays) of G gain sets on every run of ``batch``."""
        with jax.enable_x64(self.cfg_full.dtype == "float64"):
            return evaluate(cast_floats(stack_gains(gains), self.dtype), self.data, batch, cfg, self.spec, self.reqs,
                            int(self.tc.train["chunk"]), self.tc.space)


def _starts(tc: TuneConfig, bounds: dict, K: int) -> dict:
    """u of the K starts: start 0 is the initial gains; start k >= 1 moves each box coordinate by
    N(0, start_spread) (seeded by k), clipped to [0.02, 0.98]."""
    z0 = z_from_gains(tc.space, tc.base, bounds)
    zs = [z0]
    for k in range(1, K):
        rng = np.random.default_rng(np.random.SeedSequence([int(tc.train_spec.seed), k]))
        zs.append({n: np.clip(v + tc.train["start_spread"] * rng.standard_normal(v.shape), 0.02, 0.98)
                   for n, v in z0.items()})
    return {n: np.stack([_u(z[n]) for z in zs]) for n in tc.free}


def _grouped(rng, z0: dict) -> dict:
    """Box coordinates of one screened gain set: for each free gain one uniform z in [0.02, 0.98] for the
    position channels (x, y, z) and one for the attitude channels (c: one for its three axes)."""
    out = {}
    for n, v in z0.items():
        group = (np.arange(v.shape[-1]) >= 3).astype(int)
        out[n] = rng.uniform(0.02, 0.98, 2)[group]
    return out


def _screen(p: Problem) -> tuple[dict, dict]:
    """(u of the K starts, the screen's record): ``train.screen`` random gain sets (``_grouped``) and the
    initial gains fly the training runs (deployed sign, final training horizon); the best FINALISTS K by
    training cost fly the validation set, and the best K of those by validation cost are the starts. Every
    run counts in the gradient method's budget (in runs of the final training horizon)."""
    tc, K = p.tc, p.K
    n = int(tc.train["screen"])
    rng = np.random.default_rng(np.random.SeedSequence([int(tc.train_spec.seed), n]))
    z0 = z_from_gains(tc.space, tc.base, p.bounds)
    zs = [z0] + [_grouped(rng, z0) for _ in range(n)]
    gains = [p.gains_z(z) for z in zs]
    finite = lambda c: np.where(np.isfinite(c), c, np.inf)
    tr = finite(p.agg(p.run(gains, p.train, p.cfg_train_final).costs))
    top = np.argsort(tr, kind="stable")[: FINALISTS * K]
    val = finite(p.agg(p.run([gains[i] for i in top], p.val, p.cfg_full).costs))
    order = np.argsort(val, kind="stable")[:K]  # positions in top of the K starts
    pick = top[order]
    H = p.cfg_train_final.horizon
    runs = len(zs) * p.n_runs + len(top) * p.val.n * p.cfg_full.horizon / H
    fin = lambda x: json_ready(float(x))  # None where not finite
    record = {"sets": n, "finalists": len(top), "runs": runs, "initial_train": fin(tr[0]),
              "best_train": fin(tr[top[0]]), "initial_is_finalist": bool(0 in top),
              "starts": [{"set": int(top[j]), "train": fin(tr[top[j]]), "validation": fin(val[j])} for j in order]}
    return {k: np.stack([_u(zs[i][k]) for i in pick]) for k in tc.free}, record


def _cached_screen(p: Problem, path: str | None) -> tuple[dict, dict]:
    """``_screen(p)``, kept in ``path`` (a tune folder's screen.json) under the config's fingerprint: a
    resumed run reads the starts instead of flying the screen again (a file of another config, or one that
    cannot be read, is flown again and replaced)."""
    key = p.tc.fingerprint()
    if path and os.path.exists(path):
        try:
            with open(path) as f:
                d = json.load(f)
            u0 = {k: np.asarray(v, np.float64) for k, v in d["u0"].items()}
            shapes = {k: np.shape(v) for k, v in p.u0.items()}
            if (
                d["fingerprint"] == key
                and {k: v.shape for k, v in u0.items()} == shapes
                and isinstance(d["record"], dict)
            ):
                return u0, d["record"]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            pass
    u0, record = _screen(p)
    if path:
        results.write_json(path, {"fingerprint": key, "u0": {k: np.asarray(v).tolist() for k, v in u0.items()},
                                  "record": record})
    return u0, record


def build(tc: TuneConfig, screen_cache: str | None = None) -> Problem:
    """Sample the sets, cast to the simulation dtype, set up the curriculum and compute the normalisers;
    with ``train.screen``, fly the screen (or read it from ``screen_cache``, ``_cached_screen``)."""
    mission = tc.cfg
    h = float(tc.train["horizon"])
    smooth = {"sign": tc.train["sign"], "pow_eps": float(tc.train["pow_eps"]), "remat": tc.train["remat"]}
    mission = replace(mission, rk4=tc.train["rk4"])  # the tuner's own programs (the held-out campaign: [sim])
    horizons = [float(x) for x in tc.train["curriculum"] if x < h] + [h]
    steps = int(tc.optimizer["steps"])
    stages = tuple((round(i * steps / len(horizons)), replace(mission, horizon=x, **smooth))
                   for i, x in enumerate(horizons))
    cfg_final = replace(mission, horizon=h, pow_eps=0.0, remat="none")
    cfg_full = replace(mission, pow_eps=0.0, remat="none")
    try:
        bounds = check_bounds(tc.free, tc.bounds, tc.base, tc.space.group)
    except ValueError as e:
        raise ValueError(f"gains: {e}") from e
    train, ttab = batch_of(tc.train_spec, tc.params)
    val, vtab = batch_of(tc.val_spec, tc.params)
    dtype = mission.jnp_dtype
    with jax.enable_x64(mission.dtype == "float64"):
        data = Data(
            cast_floats(tc.base, dtype),
            jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), bounds),
            jnp.asarray(tc.weights, dtype),
            jnp.ones(len(TERMS), dtype),
        )
        u0 = {k: jnp.asarray(v, dtype) for k, v in _starts(tc, bounds, int(tc.train["starts"])).items()}
        p = Problem(
            tc,
            stages,
            cfg_final,
            cfg_full,
            cast_batch(train, dtype),
            cast_batch(val, dtype),
            ttab,
            vtab,
            data,
            u0,
            bounds,
        )
        # normalisers: the initial gains' mean terms on the training set, deployed sign (ppf, crash, margin: 1)
        base_terms = p.run([tc.base], p.train, cfg_final).terms[0].mean(0)
        norm = np.ones(len(TERMS))
        norm[:4] = np.maximum(base_terms[:4], 1e-12)
        p.data = data._replace(norm=jnp.asarray(norm, dtype))
        if int(tc.train["screen"]):
            u0, p.screen = _cached_screen(p, screen_cache)
            p.u0 = {k: jnp.asarray(v, dtype) for k, v in u0.items()}
    return p
