"""The jitted pieces of tuning: per-run costs and gradients through the closed loop for K optimisations at
once, and batched forward evaluation of many gain sets.

Both are module-level jits with the SimConfig, ObjectiveSpec and Requirements static, so every problem of
the same static shape shares one compile. Per-run gradients are taken with vmap(grad) (the same cost as the
gradient of the batch sum), and vmapped again over the K starts (one program); a run whose cost or gradient
is non-finite is dropped from its start's batch gradient (weight 0) and counted, never averaged in as NaN.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax.loop.sim import rollout
from quadftc_jax.model.params import Params, SimConfig, with_gains
from quadftc_jax.model.scenarios import Scenario
from quadftc_jax.pytree import replace
from quadftc_jax.tune.objective import ObjectiveSpec, aggregate, cost, terms
from quadftc_jax.tune.reparam import Space, to_gains
from quadftc_jax.verdicts.requirements import Requirements, margins


class Data(NamedTuple):
    """Array inputs shared by the training and evaluation calls."""

    base: Any  # initial gains of the tuned group (fixed ones, eps at its deployed value), in the simulation dtype
    bounds: dict  # free gain name -> (lo, hi) arrays
    weights: jnp.ndarray  # (7,) term weights
    norm: jnp.ndarray  # (7,) term normalisers


class Batch(NamedTuple):
    """A scenario set as the campaign samples it: every leaf with a leading (B,) axis."""

    params: Params  # per-run parameters (e.g. the funnel under [ppf] mu0 = "auto")
    scen: Scenario
    keys: jnp.ndarray  # (B,) disturbance keys (campaign.sampling.run_keys)

    @property
    def n(self) -> int:
        return int(self.keys.shape[0])


class GradOut(NamedTuple):
    loss: jnp.ndarray  # (K,) aggregate (mean or CVaR) of each start's run costs; non-finite if any run's is
    grad: dict  # d loss / d u over the runs with a finite cost and gradient, leading (K,)
    costs: jnp.ndarray  # (K, B) run costs
    terms: jnp.ndarray  # (K, B, 7) run cost terms
    ok: jnp.ndarray  # (K, B) bool: finite cost and gradient


def _fly(gains, p: Params, s, k, cfg: SimConfig, spec: ObjectiveSpec, reqs: Requirements, space: Space):
    """(Record, terms (7,)) of one run with ``gains`` (the tuned group's)."""
    p = with_gains(p, space.group, gains)
    rec, _ = rollout(p, s, k, cfg)
    m = margins(rec, s, p.ppf, p.actuators, cfg.horizon, reqs, spec.margin_temp)
    return rec, terms(rec, p.ppf, cfg.horizon, spec, m.min)


def _batch(u, eps_scale, data: Data, batch: Batch, cfg, spec, reqs, space: Space):
    def run_cost(uu, p, s, k):
        n = to_gains(space, uu, data.base, data.bounds)
        n = replace(n, eps=n.eps * eps_scale) if hasattr(n, "eps") else n  # the sign's boundary layer, annealed
        _, tv = _fly(n, p, s, k, cfg, spec, reqs, space)
        return cost(tv, data.weights, data.norm), tv

    vg = jax.vmap(jax.value_and_grad(run_cost, has_aux=True), in_axes=(None, 0, 0, 0))
    (c, tv), g = vg(u, batch.params, batch.scen, batch.keys)
    finite = lambda x: jnp.all(jnp.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    ok = jnp.isfinite(c) & jnp.all(jnp.stack([finite(x) for x in jax.tree_util.tree_leaves(g)]), axis=0)
    w = jax.grad(lambda cc: aggregate(cc, spec))(jnp.where(ok, c, 0.0)) * ok
    G = jax.tree_util.tree_map(lambda x: jnp.tensordot(w, jnp.where(ok.reshape((-1,) + (1,) * (x.ndim - 1)), x, 0.0),
                                                       axes=1), g)
    return GradOut(aggregate(c, spec), G, c, tv, ok)


@partial(jax.jit, static_argnums=(4, 5, 6, 7))
def loss_and_grad(u, eps_scale, data: Data, batch: Batch, cfg: SimConfig, spec: ObjectiveSpec,
                  reqs: Requirements, space: Space) -> GradOut:
    """Batch losses and their gradients in the unconstrained u of K starts (every leaf of u with a leading
    (K,) axis); the batch is shared by the starts."""
    return jax.vmap(_batch, in_axes=(0, None, None, None, None, None, None, None))(u, eps_scale, data, batch, cfg,
                                                                                   spec, reqs, space)


class EvalOut(NamedTuple):
    costs: np.ndarray  # (G, B) run costs (smooth margin term)
    terms: np.ndarray  # (G, B, 7)
    margin_min: np.ndarray  # (G, B) exact smallest requirement margin (> 0: every requirement held)


@partial(jax.jit, static_argnums=(5, 6, 7, 8))
def _evaluate(gains, data: Data, params, scen, keys, cfg: SimConfig, spec: ObjectiveSpec, reqs: Requirements,
              space: Space):
    def one(n, p, s, k):
        rec, tv = _fly(n, p, s, k, cfg, spec, reqs, space)
        exact = margins(rec, s, p.ppf, p.actuators, cfg.horizon, reqs, 0.0).min
        return cost(tv, data.weights, data.norm), tv, exact

    return jax.vmap(one)(gains, params, scen, keys)


def evaluate(gain_sets, data: Data, batch: Batch, cfg: SimConfig, spec: ObjectiveSpec, reqs: Requirements,
             chunk: int, space: Space) -> EvalOut:
    """Forward runs only: each of G gain sets (a leading (G,) axis on every leaf of ``gain_sets``) flies
    every run of ``batch``. The G x B runs go through in fixed chunks of ``chunk`` (the last one padded),
    so one compile serves any G and B."""
    G, B = jax.tree_util.tree_leaves(gain_sets)[0].shape[0], batch.n
    outs = []
    for i0 in range(0, G * B, chunk):
        flat = np.minimum(np.arange(i0, i0 + chunk), G * B - 1)
        g, r = flat // B, flat % B
        outs.append(_evaluate(jax.tree_util.tree_map(lambda x, g=g: x[g], gain_sets), data,
                              *(jax.tree_util.tree_map(lambda x, r=r: x[r], t) for t in batch), cfg, spec, reqs,
                              space))
    cat = [np.concatenate([np.asarray(o[j]) for o in outs])[: G * B] for j in range(3)]
    return EvalOut(*(x.reshape((G, B) + x.shape[1:]) for x in cat))


def stack_gains(gains: list):
    """G gain sets (pytrees of one gains group) stacked on a leading (G,) axis."""
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *gains)
