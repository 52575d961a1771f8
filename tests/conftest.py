import jax
import numpy as np
import pytest

from quadftc_jax import Params, Vehicle


@pytest.fixture
def params():
    return Params.paper()


@pytest.fixture
def vehicle():
    return Vehicle.paper()


def rk4(f, x, t, dt):
    k1 = f(x, t)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = f(x + dt * k3, t + dt)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def x64():
    return jax.enable_x64(True)


def arr(*v):
    return np.asarray(v, dtype=np.float64)
