"""The constrained reparametrisation: any real vector gives valid gains; gains map back exactly (the coupled
ANFTSMC space and the box space of any other controller)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadftc_jax import registry
from quadftc_jax.model.params import NFTSMGains, Params, SE3Gains, validate_params
from quadftc_jax.pytree import cast_floats, replace
from quadftc_jax.tune.reparam import check_bounds, from_gains, space_of, to_gains

TUNABLE = ("alpha", "beta", "k1", "k2", "q", "p", "delta", "c")
BOUNDS = {"alpha": [1.1, 3.0], "beta": [1.05, 1.95], "k1": [0.01, 1.0], "c": [0.1, 12.0]}
ANFTSMC = registry.controller("anftsmc")


def nftsm_space(free, bounds=BOUNDS):
    return space_of(ANFTSMC, NFTSMGains.paper(), free, {**ANFTSMC.tunable(Params.paper()), **bounds})


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
@pytest.mark.parametrize("free", [TUNABLE, ("beta", "k2"), ("alpha", "q")])
def test_any_real_vector_gives_valid_gains(dtype, free):
    base = NFTSMGains.paper()
    space, bounds = nftsm_space(free)
    rng = np.random.default_rng(0)
    with jax.enable_x64(dtype == jnp.float64):
        for scale in (1.0, 30.0, 1e4):
            u = {n: jnp.asarray(scale * rng.standard_normal(np.shape(getattr(base, n))), dtype) for n in free}
            b = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), bounds)
            g = to_gains(space, u, cast_floats(base, dtype), b)
            validate_params(replace(Params.paper(), nftsm=g))  # 1 < beta < 2, alpha > beta, all > 0
            for n in free:
                x, (lo, hi) = np.asarray(getattr(g, n), np.float64), bounds[n]
                assert np.all(x > lo) and np.all(x < hi), n
                assert np.asarray(getattr(g, n)).dtype == dtype


def test_round_trip_gains_to_u_and_back():
    base = NFTSMGains.paper()
    space, bounds = nftsm_space(TUNABLE)
    with jax.enable_x64(True):
        u = from_gains(space, base, bounds)
        g = to_gains(space, {k: jnp.asarray(v) for k, v in u.items()}, cast_floats(base, jnp.float64), bounds)
        for n in TUNABLE:
            np.testing.assert_allclose(np.asarray(getattr(g, n)), np.asarray(getattr(base, n)), rtol=1e-9)
        assert np.asarray(g.eps) is not None and np.array_equal(np.asarray(g.eps), base.eps)  # fixed: untouched


def test_bounds_are_checked():
    base = NFTSMGains.paper()
    with pytest.raises(ValueError, match="bounds.k1"):
        check_bounds(("k1",), {"k1": [0.2, 1.0]}, base, "nftsm")  # paper k1 = 0.1 outside
    with pytest.raises(ValueError, match="bounds.beta"):
        check_bounds(("beta",), {"beta": [0.5, 1.9]}, base, "nftsm")
    with pytest.raises(ValueError, match="bounds.q"):
        check_bounds(("q",), {"q": [-1.0, 5.0]}, base, "nftsm")
    with pytest.raises(ValueError, match="no bounds for the free gain 'eps'"):
        check_bounds(("eps",), {}, base, "nftsm")


@pytest.mark.parametrize("bounds", [None, {"k_x": [0.0, 100.0]}])  # declared (log-uniform), linear from 0
def test_box_space_any_vector_valid_and_round_trip(bounds):
    """SE(3)'s box: every u gives gains strictly inside the box (so > 0 and validate passes), float32 and 64;
    log-uniform where low > 0, uniform where low = 0; gains inside map back to u and return."""
    se3, base = registry.controller("se3"), SE3Gains.paper()
    free = ("k_x", "k_v", "k_R", "k_W")
    space, b = space_of(se3, base, free, {**se3.tunable(Params.paper()), **(bounds or {})})
    assert space.log == ((bounds is None), True, True, True) and space.fields == free
    rng = np.random.default_rng(1)
    for dtype in (jnp.float32, jnp.float64):
        with jax.enable_x64(dtype == jnp.float64):
            for scale in (1.0, 1e4):
                u = {n: jnp.asarray(scale * rng.standard_normal(3), dtype) for n in free}
                g = to_gains(space, u, cast_floats(base, dtype), jax.tree_util.tree_map(jnp.asarray, b))
                validate_params(replace(Params.paper(), se3=g))
                for n in free:
                    assert np.all(np.asarray(getattr(g, n)) > b[n][0]) and np.all(np.asarray(getattr(g, n)) < b[n][1])
    with jax.enable_x64(True):
        g = to_gains(space, {k: jnp.asarray(v) for k, v in from_gains(space, base, b).items()}, base, b)
        for n in free:
            np.testing.assert_allclose(np.asarray(getattr(g, n)), getattr(base, n), rtol=1e-9)
