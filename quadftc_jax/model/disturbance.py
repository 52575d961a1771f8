"""Bounded uniform disturbance d in [-amp, amp)^6, one draw per step, held over the step.

The per-run seed comes from the PRNG key (``noise_seed``, threefry, once per run). The per-step draw
is a counter hash (two rounds of MurmurHash3's fmix32 over (step, channel)), so d depends only on
(key, step): runs are identical whatever the chunking or logging. A threefry ``fold_in`` per step
cost about 10% of a single run's time; the hash is one fused kernel.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def noise_seed(key):
    """Two uint32 words drawn from ``key``, shape (2,)."""
    return jax.random.bits(key, (2,), jnp.uint32)


def _fmix32(h):
    h = h ^ (h >> 16)
    h = h * jnp.uint32(0x85EBCA6B)
    h = h ^ (h >> 13)
    h = h * jnp.uint32(0xC2B2AE35)
    return h ^ (h >> 16)


def disturbance(seed, step, amp, dtype):
    """d for step index ``step`` (int, < 7e8), shape (6, *batch): amp * U[-1, 1) per channel.

    seed: (2, *batch) (batch-last, see ``sim.rollout_batch``); amp: () or (*batch)."""
    chan = jnp.arange(6, dtype=jnp.uint32).reshape((6,) + (1,) * jnp.ndim(seed[0]))
    ctr = jnp.asarray(step).astype(jnp.uint32) * jnp.uint32(6) + chan
    h = _fmix32(_fmix32(ctr ^ seed[0]) + seed[1])
    u = (h >> 8).astype(dtype) * (2.0**-24)
    return amp * (2.0 * u - 1.0)
