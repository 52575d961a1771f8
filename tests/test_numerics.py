"""The cheap float32 trigonometry of numerics.py against numpy's float64 functions."""

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax import numerics
from quadftc_jax.loop.sim import DIVERGED, State, run_ok
from quadftc_jax.numerics import once

# jitted, as the simulator runs them (one program each instead of one per primitive)
asin, atan2, sincos = (jax.jit(f) for f in (numerics.asin, numerics.atan2, numerics.sincos))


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


def test_once_is_the_identity_with_gradient_one():
    x = jnp.asarray(np.random.default_rng(0).normal(size=(3, 64)) * 10.0 ** np.arange(-30, 34)[:64], jnp.float32)
    np.testing.assert_array_equal(np.asarray(jax.jit(once)(x)), np.asarray(x))  # bit-exact on finite values
    np.testing.assert_array_equal(np.asarray(jax.grad(lambda v: jnp.sum(once(v)))(x)), 1.0)
    assert np.isnan(float(once(jnp.float32(np.inf))))  # inf -> NaN: still caught as non-finite


def test_run_ok_flags_nonfinite_and_diverged_runs_only():
    B = 5
    s = State(jnp.zeros((12, B)), jnp.zeros((4, B)), jnp.ones((9, B)), jnp.ones((12, 6, B)))
    s = s._replace(obs=s.obs.at[3, 2, 1].set(jnp.nan), plant=s.plant.at[0, 2].set(2 * DIVERGED),
                   adapt=s.adapt.at[4, 3].set(-jnp.inf))
    s = s._replace(plant=s.plant.at[5, 4].set(0.9 * DIVERGED))  # large but below the bound: fine
    np.testing.assert_array_equal(np.asarray(jax.jit(run_ok, static_argnums=1)(s, 1)),
                                  [True, False, False, False, True])
    one = jax.tree_util.tree_map(lambda a: a[..., 0], s)
    assert bool(run_ok(one, 0)) and not bool(run_ok(one._replace(filt=one.filt.at[1].set(jnp.nan)), 0))
