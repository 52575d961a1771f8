"""Smooth fractional powers and the algebraic sign: finite gradients at 0, close to the plain forms away from 0."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadftc_jax.control.surrogate import PLAIN, SIGN_FUNCTIONS, smooth_powers


@pytest.mark.parametrize("a", [0.33, 0.67, 1.67, 2.0])
def test_smooth_powers_have_finite_gradients_at_zero(a):
    with jax.enable_x64(True):
        sm = smooth_powers(1e-4)
        for f in sm:
            g = jax.grad(f, argnums=(0, 1))(0.0, a)
            assert all(np.isfinite(np.asarray(v)) for v in g)
        if a < 1:  # the plain forms are singular there
            assert not np.isfinite(np.asarray(jax.grad(PLAIN.spow)(0.0, a)))
            assert not np.isfinite(np.asarray(jax.grad(PLAIN.apow)(0.0, a)))
        x = jnp.array([-0.5, -0.03, 0.02, 0.4])
        np.testing.assert_allclose(sm.spow(x, a), PLAIN.spow(x, a), rtol=2e-4)
        np.testing.assert_allclose(sm.apow(x, a), PLAIN.apow(x, a), rtol=2e-4)


def test_sqrt_sign_is_a_bounded_odd_surrogate():
    s = jnp.linspace(-1.0, 1.0, 41)
    y = SIGN_FUNCTIONS["sqrt"](s, 0.01)
    assert np.all(np.abs(np.asarray(y)) < 1) and np.allclose(y, -y[::-1], atol=1e-5)
    assert np.allclose(np.asarray(y)[np.abs(np.asarray(s)) > 0.5], np.sign(np.asarray(s))[np.abs(np.asarray(s)) > 0.5],
                       atol=2e-4)
