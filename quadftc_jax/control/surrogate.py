"""Sign function choices and fractional powers [D7, D8, §10].

The sign used by the sliding-mode laws is a static choice resolved once into a function
``sign_fn(s, eps)``: ``exact`` is sign(s); ``tanh`` is the boundary layer tanh(s/eps); ``sqrt`` is the
algebraic layer s/sqrt(s^2 + eps^2) (a smooth surrogate for tuning, slower to saturate than tanh).

The fractional powers are a pair ``Powers(spow, apow)``: ``PLAIN`` is the deployed form; ``smooth_powers(e)``
replaces |x| by sqrt(x^2 + e^2) so that the derivative in x (and in the exponent a) is finite at x = 0,
where the plain form's is inf or NaN for a < 1 (``SimConfig.pow_eps`` > 0 selects it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp


def sign_exact(s, eps):
    del eps
    return jnp.sign(s)


def sign_tanh(s, eps):
    return jnp.tanh(s / eps)


def sign_sqrt(s, eps):
    return s / jnp.sqrt(s * s + eps * eps)


SIGN_FUNCTIONS = {"exact": sign_exact, "tanh": sign_tanh, "sqrt": sign_sqrt}


def spow(x, a):
    """|x|^a sign(x), finite at 0 for a > 0."""
    return jnp.sign(x) * jnp.abs(x) ** a


def apow(x, a):
    """|x|^a (a > 0), 0 at x = 0."""
    return jnp.abs(x) ** a


class Powers(NamedTuple):
    """The two fractional powers used by the sliding surfaces and laws (eqs 21-37)."""

    spow: Callable  # (x, a) -> |x|^a sign(x)
    apow: Callable  # (x, a) -> |x|^a


PLAIN = Powers(spow, apow)


def smooth_powers(e: float) -> Powers:
    """Smooth forms with |x| -> r = sqrt(x^2 + e^2) (e > 0, in the units of x):
    spow ~ x r^(a-1) (slope e^(a-1) at 0), apow ~ r^a (e^a and flat at 0; within e^a of |x|^a everywhere).
    Both tend to the plain forms for |x| >> e; their gradients in x and a are finite everywhere."""

    def s(x, a):
        return x * (x * x + e * e) ** (0.5 * (a - 1.0))

    def ab(x, a):
        return (x * x + e * e) ** (0.5 * a)

    return Powers(s, ab)
