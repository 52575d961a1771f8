"""The cheap float32 trigonometry of numerics.py against numpy's float64 functions."""

import jax.numpy as jnp
import numpy as np

from quadftc_jax.numerics import asin, atan2, sincos


def test_sincos_matches_numpy_over_a_wide_range():
    x = np.concatenate([np.linspace(-20.0, 20.0, 200001), np.linspace(-1e3, 1e3, 20001),
                        [0.0, np.pi / 4, np.pi / 2, np.pi, -np.pi / 2, 1e-30]]).astype(np.float32)
    s, c = (np.asarray(v, np.float64) for v in sincos(jnp.asarray(x)))
    x64 = x.astype(np.float64)
    assert np.max(np.abs(s - np.sin(x64))) < 3e-7
    assert np.max(np.abs(c - np.cos(x64))) < 3e-7


def test_atan2_and_asin_match_numpy_in_all_quadrants():
    rng = np.random.default_rng(0)
    y = np.concatenate([rng.normal(size=100000) * 10.0 ** rng.uniform(-6, 3, 100000), [0.0, 1.0, -1.0, 0.0]])
    x = np.concatenate([rng.normal(size=100000) * 10.0 ** rng.uniform(-6, 3, 100000), [1.0, 0.0, 0.0, 0.0]])
    y, x = y.astype(np.float32), x.astype(np.float32)
    a = np.asarray(atan2(jnp.asarray(y), jnp.asarray(x)), np.float64)
    assert np.max(np.abs(a - np.arctan2(y.astype(np.float64), x.astype(np.float64)))) < 3e-7
    v = np.linspace(-1.0, 1.0, 100001).astype(np.float32)
    err = np.abs(np.asarray(asin(jnp.asarray(v)), np.float64) - np.arcsin(v.astype(np.float64)))
    assert np.max(err[np.abs(v) <= 0.95]) < 3e-7  # the extraction clips to sin(tilt_clip) < 0.95
    assert np.max(err) < 1e-6  # 1 - v^2 loses bits next to +-1


def test_float64_keeps_the_exact_functions():
    x = jnp.asarray(np.linspace(-3, 3, 101))
    if x.dtype == jnp.float64:
        assert np.array_equal(np.asarray(sincos(x)[0]), np.asarray(jnp.sin(x)))
