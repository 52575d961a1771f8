"""Constrained reparametrisation of one controller's tuned gains: any real vector maps to valid gains.

Every free gain g (per channel) has a box coordinate z = sigmoid(u) in [0, 1], narrowed to
z' = m + (1 - 2m) z in [m, 1 - m] (m = ``MARGIN``, so a bound is never reached even where sigmoid saturates in
floating point), and z' is placed in the gain's interval [lo, hi]:

    g = exp(log lo + (log hi - log lo) z')     log-uniform where lo > 0 (every channel)
    g = lo + (hi - lo) z'                      uniform otherwise

The ANFTSMC group (``nftsm``) couples its exponents, so that 1 < beta < 2 and beta < alpha hold for every u:

    beta  = lo_b + (hi_b' - lo_b) z'_b      1 <= lo_b < hi_b <= 2 (hi_b' = min(hi_b, alpha) if alpha is fixed)
    alpha = m_a + (hi_a - m_a) z'_a,  m_a = max(beta, lo_a)          so alpha > beta always

and its other gains are log-uniform (lo > 0). The inverse maps gains inside their bounds back to u. The same
z in [0, 1] is the search box of the gradient-free methods. A ``Space`` (hashable: a static argument of the
jitted programs) says which group and fields are tuned and how.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax.pytree import replace

MARGIN = 1e-4
COUPLED = "nftsm"  # the gains group whose exponents are coupled (alpha > beta, 1 < beta < 2)


@dataclasses.dataclass(frozen=True)
class Space:
    """The search space of a controller's tuned gains."""

    controller: str  # the controller's name
    group: str  # its gains group (a field of Params, or a key of Params.plugins)
    free: tuple  # the tuned fields
    log: tuple  # per free field: log-uniform (its low bound > 0 on every channel) or uniform
    fields: tuple  # the group's numeric fields: what a gains file written by the tuner holds

    @property
    def coupled(self) -> bool:
        return self.group == COUPLED


def space_of(decl, base, free, bounds: dict) -> tuple[Space, dict]:
    """(Space, checked bounds) of tuning ``free`` fields of controller declaration ``decl`` (interface.Controller)
    from gains ``base`` (its group, host numpy). ``bounds`` {name: (lo, hi)} override the declaration's default
    bounds (``decl.tunable``, resolved by the caller when a callable). Raises ValueError naming the gain."""
    b = check_bounds(free, bounds, base, decl.gains)
    log = tuple(bool(np.all(b[n][0] > 0)) for n in free)
    fields = tuple(f.name for f in dataclasses.fields(base) if np.asarray(getattr(base, f.name)).dtype.kind in "fiub")
    return Space(decl.name, decl.gains, tuple(free), log, fields), b


def check_bounds(free, bounds: dict, base, group: str) -> dict:
    """Complete and check the bounds {name: (lo, hi)} of the free gains (every one must be given); the base
    (initial) gains must lie strictly inside them. Returns float64 (lo, hi) arrays of each gain's shape.
    Raises ValueError naming the gain."""
    out = {}
    for n in free:
        if n not in bounds:
            raise ValueError(f"bounds.{n}: no bounds for the free gain {n!r} (give [gains.bounds] {n} = [low, high])")
        x = np.asarray(getattr(base, n), dtype=np.float64)
        lo, hi = (np.broadcast_to(np.asarray(v, dtype=np.float64), x.shape).copy() for v in bounds[n])
        if not np.all(np.isfinite(lo) & np.isfinite(hi) & (lo < hi)):
            raise ValueError(f"bounds.{n} = ({lo}, {hi}) must be finite with low < high")
        if group == COUPLED and n == "beta" and not np.all((lo >= 1.0) & (hi <= 2.0)):
            raise ValueError(f"bounds.beta = ({lo}, {hi}) must lie within [1, 2] (1 < beta < 2)")
        if group == COUPLED and n not in ("alpha", "beta") and not np.all(lo > 0):
            raise ValueError(f"bounds.{n} low = {lo} must be > 0 (the gain must stay positive)")
        if not np.all((x > lo) & (x < hi)):
            raise ValueError(f"initial gains {group}.{n} = {x} are not strictly inside bounds.{n} = ({lo}, {hi})")
        out[n] = (lo, hi)
    if group == COUPLED:
        if "alpha" in out and "beta" not in free and not np.all(out["alpha"][1] > np.asarray(base.beta)):
            raise ValueError("bounds.alpha high must exceed the fixed beta")
        if "alpha" in out and "beta" in out and not np.all(out["alpha"][1] > out["beta"][1]):
            raise ValueError(f"bounds.alpha high {out['alpha'][1]} must exceed bounds.beta high {out['beta'][1]} "
                             "(alpha > beta for every beta)")
    return out


def _u(z):
    w = np.clip(z, 1e-15, 1.0 - 1e-15)
    return np.log(w) - np.log1p(-w)


def _place(z, lo, hi, log: bool):
    return jnp.exp(jnp.log(lo) + (jnp.log(hi) - jnp.log(lo)) * z) if log else lo + (hi - lo) * z


def gains_from_z(space: Space, z: dict, base, bounds: dict):
    """Gains from box coordinates z (dict of free name -> array in [0, 1]); fixed gains from ``base``."""
    z = {n: MARGIN + (1.0 - 2.0 * MARGIN) * v for n, v in z.items()}
    new = {n: _place(z[n], *bounds[n], lg) for n, lg in zip(space.free, space.log)
           if not (space.coupled and n in ("alpha", "beta"))}
    if space.coupled:
        beta = base.beta
        if "beta" in z:
            lo, hi = bounds["beta"]
            hi = hi if "alpha" in z else jnp.minimum(hi, base.alpha)
            beta = new["beta"] = lo + (hi - lo) * z["beta"]
        if "alpha" in z:
            lo, hi = bounds["alpha"]
            m = jnp.maximum(beta, lo)
            new["alpha"] = m + (hi - m) * z["alpha"]
    return replace(base, **{k: v.astype(jnp.asarray(getattr(base, k)).dtype) for k, v in new.items()})


def to_gains(space: Space, u: dict, base, bounds: dict):
    """Valid gains from the unconstrained vector u (dict of free name -> real array)."""
    return gains_from_z(space, {n: jax.nn.sigmoid(v) for n, v in u.items()}, base, bounds)


def z_from_gains(space: Space, gains, bounds: dict) -> dict:
    """Inverse of ``gains_from_z`` (numpy, float64) for gains inside their bounds (clipped to the box)."""
    g = lambda n: np.asarray(getattr(gains, n), dtype=np.float64)
    z = {}
    for n, lg in zip(space.free, space.log):
        lo, hi = bounds[n]
        if space.coupled and n == "beta":
            hi = hi if "alpha" in space.free else np.minimum(hi, g("alpha"))
            z[n] = (g(n) - lo) / (hi - lo)
        elif space.coupled and n == "alpha":
            m = np.maximum(g("beta"), lo)
            z[n] = (g(n) - m) / (hi - m)
        elif lg:
            z[n] = (np.log(g(n)) - np.log(lo)) / (np.log(hi) - np.log(lo))
        else:
            z[n] = (g(n) - lo) / (hi - lo)
    return {n: np.clip((v - MARGIN) / (1.0 - 2.0 * MARGIN), 0.0, 1.0) for n, v in z.items()}


def from_gains(space: Space, gains, bounds: dict) -> dict:
    """Unconstrained u with ``to_gains(u) == gains`` (to rounding) for gains inside their bounds."""
    return {n: _u(v) for n, v in z_from_gains(space, gains, bounds).items()}
