"""RBFNN fault observer (eqs 10-14, corrected and completed in docs/derivation.md §8 [D6]).

Observer state, one (12, 6) array: row 0 is X2-hat (estimate of X2 = (V, Omega)), rows 1-5 W-hat
(5 neurons x 6 channels), rows 6-10 W_a, row 11 eps-hat. sigma-hat = W-hat^T Phi(X2) + eps-hat.
``RBF`` declares it to the closed loop (``interface.Estimator``, continuous: its state is the ``State.obs``
slot, integrated with the plant).
"""

from __future__ import annotations

import jax.numpy as jnp

from quadftc_jax.interface import Estimator, EstOut
from quadftc_jax.model.dynamics import gyro, inertia_ratios
from quadftc_jax.model.params import ObserverParams
from quadftc_jax.numerics import once, usum

N_NEURONS = 5


def observer_init(X2, dtype):
    """X2-hat(0) = X2(0), W-hat = W_a = 0, eps-hat = 1 (so sigma-hat(0) = 1)."""
    batch = jnp.shape(X2)[1:]
    z = jnp.zeros((N_NEURONS, 6) + batch, dtype)
    return jnp.concatenate([X2[None].astype(dtype), z, z, jnp.ones((1, 6) + batch, dtype)])


def basis(X2, op: ObserverParams):
    """Phi_j = exp(-|X2 - c_j 1|^2 / (2 b^2)), shape (5,)."""
    diff = X2[None, :] - op.centers[:, None]
    return jnp.exp(-usum(diff * diff, axis=1) / (2.0 * op.width**2))


def estimates(obs, X2, op: ObserverParams):
    """(sigma-hat (6,) unclipped, D-hat (6,), Phi (5,), X2-tilde (6,)) from the observer state."""
    X2h, W, eps = obs[0], obs[1:1 + N_NEURONS], obs[-1]
    phi = basis(X2, op)
    sigma_hat = usum(phi[:, None] * W) + eps
    err = X2h - X2
    Pe = op.P * err
    n2 = usum(Pe * Pe)
    norm = jnp.where(n2 > 0, jnp.sqrt(jnp.where(n2 > 0, n2, 1.0)), 0.0)  # |P e|, with a finite gradient at e = 0
    D_hat = -op.D_bar * Pe / (norm + op.eps_D)
    return sigma_hat, D_hat, phi, err


def observer_rhs(obs, X2, U6, m, J, k_drag, g, op: ObserverParams, est=None):
    """d/dt of the observer state (12, 6).

    U6 = (applied U1..U3, U_R) (6,); m, J: the model mass and inertia the observer trusts (true or
    adaptive, §8). a = B U6, B = diag(1/m, 1/m, 1/m, 1/J). ``est``: ``estimates(obs, X2, op)`` if
    the caller has it already.
    """
    sigma_hat, D_hat, phi, err = estimates(obs, X2, op) if est is None else est
    X2h, W, Wa = obs[0], obs[1:1 + N_NEURONS], obs[1 + N_NEURONS:1 + 2 * N_NEURONS]
    a = U6 / jnp.concatenate([jnp.broadcast_to(m, J.shape), J])
    Om = X2h[3:]
    F = jnp.concatenate([jnp.zeros_like(Om).at[2].set(-g),
                         inertia_ratios(J) * gyro(Om) - k_drag * Om * Om / J])
    X2h_dot = F + a * sigma_hat + D_hat - op.L * err
    Pa_err = op.P * a * err
    W_dot = -op.k1 * phi[:, None] * Pa_err[None, :] - op.k4 * (W - Wa)
    freeze = (usum(usum(W * W)) >= op.W_bar**2) & (usum(usum(W * W_dot)) > 0)  # |W| at W-bar and growing
    W_dot = W_dot * once(jnp.where(freeze, 0.0, 1.0))  # where(freeze, 0, W_dot), the gate computed once per run
    Wa_dot = op.k2 * (W - Wa)
    eps_dot = -op.k3 * Pa_err
    return jnp.concatenate([X2h_dot[None], W_dot, Wa_dot, eps_dot[None]])


def _read(obs, X2, params) -> EstOut:
    est = estimates(obs, X2, params.observer)
    return EstOut(est[0], est[1], est)


def _rhs(obs, X2, U6, m, J, params, out: EstOut):
    return observer_rhs(obs, X2, U6, m, J, params.vehicle.k_drag, params.vehicle.g, params.observer, out.aux)


RBF = Estimator(name="rbf", slot="obs", per_run=False, init=lambda X2, params, dtype: observer_init(X2, dtype),
                read=_read, rhs=_rhs)
