"""Prescribed performance function and error transform (eqs 18-20, corrected [D2, D2b, D2c])."""

from __future__ import annotations

import jax.numpy as jnp

from ..params import PPF

R_MARGIN = 1e-4  # r = e/mu is clipped to (-kappa_l + R_MARGIN, kappa_u - R_MARGIN) for a finite log


def funnel(ppf: PPF, t):
    """mu, mu-dot, mu-ddot at time t, each (3,) [m, m/s, m/s^2]."""
    a = (ppf.mu0 - ppf.mu_inf) * jnp.exp(-ppf.lam * t)
    return a + ppf.mu_inf, -ppf.lam * a, ppf.lam * ppf.lam * a


def transform(ppf: PPF, e, e_dot, mu, mu_d, mu_dd):
    """Transformed error and the terms the control law needs, all (3,).

    Returns eta = 0.5 ln((kl + r)/(ku - r)) with r = e/mu, h = d eta/d e, g = e-dot - e mu-dot/mu
    (so eta-dot = h g), h-dot, and gdot_rest, the part of g-dot free of e-ddot:
    g-dot = e-ddot + gdot_rest.
    """
    kl, ku = ppf.kappa_l, ppf.kappa_u
    r = jnp.clip(e / mu, -kl + R_MARGIN, ku - R_MARGIN)
    ec = r * mu
    eta = 0.5 * jnp.log((kl + r) / (ku - r))
    lo, hi = kl * mu + ec, ku * mu - ec
    h = 0.5 * (1.0 / lo + 1.0 / hi)
    g = e_dot - ec * mu_d / mu
    h_dot = -0.5 * ((kl * mu_d + e_dot) / lo**2 + (ku * mu_d - e_dot) / hi**2)
    gdot_rest = -e_dot * mu_d / mu - ec * mu_dd / mu + ec * mu_d**2 / mu**2
    return eta, h, g, h_dot, gdot_rest


def ratio(ppf: PPF, e, mu):
    """|e| / (kappa mu) with the side's kappa (>= 1 means the funnel is violated), on unclipped e."""
    return jnp.where(e >= 0, e / (ppf.kappa_u * mu), -e / (ppf.kappa_l * mu))


def inverse(ppf: PPF, eta, mu):
    """e from eta (inverse of the transform): r = (ku e^{2 eta} - kl)/(1 + e^{2 eta})."""
    x = jnp.exp(2.0 * eta)
    return mu * (ppf.kappa_u * x - ppf.kappa_l) / (1.0 + x)
