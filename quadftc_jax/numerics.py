"""Small numerical helpers shared by the control laws and the observer."""

from __future__ import annotations

import jax.numpy as jnp


def usum(x, axis=0):
    """Sum over a short axis written as adds of slices, which XLA:CPU fuses into the surrounding
    elementwise kernel (a reduction starts a new one; measured gain on a single run: about 1%)."""
    x = jnp.moveaxis(x, axis, 0)
    out = x[0]
    for i in range(1, x.shape[0]):
        out = out + x[i]
    return out
