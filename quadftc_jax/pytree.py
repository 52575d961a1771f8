"""Frozen dataclasses registered as JAX pytrees.

Fields marked ``static()`` are metadata (hashable, part of the compile key); every other field is
an array leaf that can be vmapped over or differentiated.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np


def static(default=dataclasses.MISSING):
    """A dataclass field that is static metadata rather than a pytree leaf."""
    return dataclasses.field(default=default, metadata={"static": True})


def pytree_dataclass(cls):
    """Make ``cls`` a frozen dataclass and register it with JAX (data vs static fields)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    meta = [f.name for f in fields if f.metadata.get("static", False)]
    data = [f.name for f in fields if not f.metadata.get("static", False)]
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)


def replace(obj, **changes):
    """``dataclasses.replace`` for pytree dataclasses."""
    return dataclasses.replace(obj, **changes)


def cast_floats(tree, dtype):
    """Cast every floating (or Python float) leaf of ``tree`` to ``dtype``; integers stay int32."""

    def cast(x):
        a = np.asarray(x) if not isinstance(x, jax.Array) else x
        if jnp.issubdtype(a.dtype, jnp.floating):
            return jnp.asarray(a, dtype)
        if jnp.issubdtype(a.dtype, jnp.integer):
            return jnp.asarray(a, jnp.int32)
        return jnp.asarray(a)

    return jax.tree_util.tree_map(cast, tree)
