"""Bounded uniform disturbance d in [-amp, amp]^6, drawn per step from a PRNG key and held over it."""

from __future__ import annotations

import jax


def disturbance(key, step, amp, dtype):
    """d for step index ``step`` (int), shape (6,). Depends only on (key, step): chunking-invariant."""
    u = jax.random.uniform(jax.random.fold_in(key, step), (6,), dtype=dtype, minval=-1.0, maxval=1.0)
    return amp * u
