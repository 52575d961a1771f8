"""Small numerical helpers shared by the control laws and the observer."""

from __future__ import annotations

import jax.numpy as jnp


def usum(x, axis=0):
    """Sum over a short axis written as adds of slices, which XLA:CPU fuses into the surrounding
    elementwise kernel (a reduction starts a new one; measured gain on a single run: about 1%)."""
    at = lambda i: x[(slice(None),) * axis + (i,)]  # no transpose: batch-last arrays stay contiguous
    out = at(0)
    for i in range(1, x.shape[axis]):
        out = out + at(i)
    return out
