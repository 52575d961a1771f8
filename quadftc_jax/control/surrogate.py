"""Sign function choices and fractional powers [D7, D8, §10].

The sign used by the sliding-mode laws is a static choice resolved once into a function
``sign_fn(s, eps)``: ``exact`` is sign(s); ``tanh`` is the boundary layer tanh(s/eps).
"""

from __future__ import annotations

import jax.numpy as jnp


def sign_exact(s, eps):
    del eps
    return jnp.sign(s)


def sign_tanh(s, eps):
    return jnp.tanh(s / eps)


SIGN_FUNCTIONS = {"exact": sign_exact, "tanh": sign_tanh}


def spow(x, a):
    """|x|^a sign(x), finite at 0 for a > 0."""
    return jnp.sign(x) * jnp.abs(x) ** a


def apow(x, a):
    """|x|^a (a > 0), 0 at x = 0."""
    return jnp.abs(x) ** a

