"""The jitted pieces of tuning: per-run costs and gradients through the closed loop, and batched evaluation.

Both are module-level jits with the SimConfig and ObjectiveSpec static, so every problem of the same
static shape shares one compile. Per-run gradients are taken with vmap(grad) (the same cost as the
gradient of the batch sum); a run whose cost or gradient is non-finite is dropped from the batch
gradient (weight 0) and counted, never averaged in as NaN.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..metrics import compute as compute_metrics
from ..params import Params, SimConfig
from ..pytree import replace
from ..sim import rollout
from .objective import ObjectiveSpec, aggregate, cost, terms
from .reparam import to_gains


class Data(NamedTuple):
    """Array inputs shared by the training and evaluation calls."""

    params: Params  # base parameters (fixed gains, eps at its deployed value), in the simulation dtype
    bounds: dict  # free gain name -> (lo, hi) arrays
    weights: jnp.ndarray  # (6,) term weights
    norm: jnp.ndarray  # (6,) term normalisers


class GradOut(NamedTuple):
    loss: jnp.ndarray  # () aggregate (mean or CVaR) of the run costs; non-finite if any run's is
    grad: dict  # d loss / d u over the runs with a finite cost and gradient
    costs: jnp.ndarray  # (B,) run costs
    terms: jnp.ndarray  # (B, 6) run cost terms
    ok: jnp.ndarray  # (B,) bool: finite cost and gradient


def _run_cost(u, eps_scale, data: Data, scen, key, cfg: SimConfig, spec: ObjectiveSpec):
    n = to_gains(u, data.params.nftsm, data.bounds)
    n = replace(n, eps=n.eps * eps_scale)
    rec, _ = rollout(replace(data.params, nftsm=n), scen, key, cfg)
    tv = terms(rec, data.params.ppf, cfg.horizon, spec)
    return cost(tv, data.weights, data.norm), tv


@partial(jax.jit, static_argnums=(5, 6))
def loss_and_grad(u, eps_scale, data: Data, scen, keys, cfg: SimConfig, spec: ObjectiveSpec) -> GradOut:
    """Batch loss and its gradient in the unconstrained u; scen and keys carry a leading (B,) axis."""
    vg = jax.vmap(jax.value_and_grad(_run_cost, has_aux=True), in_axes=(None, None, None, 0, 0, None, None))
    (c, tv), g = vg(u, eps_scale, data, scen, keys, cfg, spec)
    finite = lambda x: jnp.all(jnp.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    ok = jnp.isfinite(c) & jnp.all(jnp.stack([finite(x) for x in jax.tree_util.tree_leaves(g)]), axis=0)
    w = jax.grad(lambda cc: aggregate(cc, spec))(jnp.where(ok, c, 0.0)) * ok
    G = jax.tree_util.tree_map(lambda x: jnp.tensordot(w, jnp.where(ok.reshape((-1,) + (1,) * (x.ndim - 1)), x, 0.0),
                                                       axes=1), g)
    return GradOut(aggregate(c, spec), G, c, tv, ok)


class EvalOut(NamedTuple):
    costs: jnp.ndarray  # (N,)
    terms: jnp.ndarray  # (N, 6)
    metrics: object  # metrics.Metrics, leaves (N, ...)
    t: jnp.ndarray  # (N, T) [s]
    e_pos: jnp.ndarray  # (N, T, 3) [m]
    mu: jnp.ndarray  # (N, T, 3) [m]


@partial(jax.jit, static_argnums=(4, 5))
def _evaluate(nftsm, data: Data, scen, keys, cfg: SimConfig, spec: ObjectiveSpec) -> EvalOut:
    def one(n, s, k):
        rec, _ = rollout(replace(data.params, nftsm=n), s, k, cfg)
        tv = terms(rec, data.params.ppf, cfg.horizon, spec)
        m = compute_metrics(rec, s, data.params.ppf, cfg.horizon, cfg.estimator != "none")
        return cost(tv, data.weights, data.norm), tv, m, rec.t, rec.e_pos, rec.mu

    return EvalOut(*jax.vmap(one)(nftsm, scen, keys))


def evaluate(nftsm_per_run, data: Data, scen, keys, cfg: SimConfig, spec: ObjectiveSpec, chunk: int) -> EvalOut:
    """Forward runs only: run i flies gains nftsm_per_run[i] (leading (N,) axis) on scenario i with keys[i].
    Runs go through in fixed chunks of ``chunk`` (the last one padded), so one compile serves any N."""
    n = jax.tree_util.tree_leaves(scen)[0].shape[0]
    outs = []
    for i0 in range(0, n, chunk):
        idx = np.minimum(np.arange(i0, i0 + chunk), n - 1)
        take = lambda x, idx=idx: x[idx]
        outs.append(_evaluate(jax.tree_util.tree_map(take, nftsm_per_run), data, jax.tree_util.tree_map(take, scen),
                              keys[idx], cfg, spec))
    cat = jax.tree_util.tree_map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:n], *outs)
    return cat


def repeat_gains(nftsm, n: int):
    """The same gains for n runs (a leading (n,) axis on every leaf)."""
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x), (n,) + jnp.shape(x)), nftsm)
