"""Conventional adaptive sliding-mode baseline [D9, §9]: linear surface, adaptive switching gain,
fixed nominal (take-off) mass and inertia, no PPF, no observer. ``ASMC`` declares it to the closed loop
(``interface.Controller``); adaptive state (6,): the switching gains k-hat."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from quadftc_jax.control.surrogate import SIGN_FUNCTIONS
from quadftc_jax.interface import Command, Controller, Errors, Estimate, Inner, Nominal, Outer, around
from quadftc_jax.model.dynamics import gyro, inertia_ratios
from quadftc_jax.model.faults import CHANNELS


def asmc_surface(e, e_dot, c):
    """s = e-dot + c e."""
    return e_dot + c * e


def asmc_position(e, e_dot, a_d, k_hat, m_n, grav, c, lam, eps, sign_fn):
    """U = m_n (x-ddot_d - c e-dot - lam s - k-hat sg(s) + (0,0,g)); all (3,). Returns (U, s)."""
    s = asmc_surface(e, e_dot, c)
    return m_n * (a_d - c * e_dot - lam * s - k_hat * sign_fn(s, eps) + grav), s


def asmc_attitude(e, e_dot, acc_ref, omega, k_hat, J_n, k_drag, c, lam, eps, sign_fn):
    """U_R = J_n (Theta-ddot_ref - T(J_n)(qr,pr,pq) - c e-dot - lam s - k-hat sg(s)) + k Omega^2."""
    s = asmc_surface(e, e_dot, c)
    tau = acc_ref - inertia_ratios(J_n) * gyro(omega) - c * e_dot - lam * s - k_hat * sign_fn(s, eps)
    return J_n * tau + k_drag * omega * omega, s


def init(params, nom: Nominal):
    """k-hat(0) = asmc.k0 (6,)."""
    return params.asmc.k0


def outer(err: Errors, adapt, est: Estimate, params, nom: Nominal, cfg) -> Outer:
    """Position law on the take-off mass; the estimate is not used."""
    a = params.asmc
    U, S_pos = asmc_position(err.e, err.e_dot, err.a_d, adapt[:3], nom.m, err.grav, a.c[:3], a.lam[:3], a.eps[:3],
                             SIGN_FUNCTIONS[cfg.sign])
    return Outer(U, jnp.broadcast_to(nom.m, nom.J.shape), S_pos)


def inner(err: Errors, out: Outer, cmd: Command, adapt, est: Estimate, params, nom: Nominal, cfg) -> Inner:
    """Attitude law on the take-off inertia; k-hat-dot = gamma |s| on all six surfaces."""
    a = params.asmc
    U_R, S_att = asmc_attitude(err.ea, err.ea_dot, cmd.acc_ref, err.Om, adapt[3:], nom.J, params.vehicle.k_drag,
                               a.c[3:], a.lam[3:], a.eps[3:], SIGN_FUNCTIONS[cfg.sign])
    S = jnp.concatenate([out.carry, S_att])
    return Inner(cmd.Uz, U_R, nom.J, S, a.gamma * jnp.abs(S))


def validate(p) -> None:
    """ValueError naming the gain if ``p.asmc`` has a non-positive slope, rate or layer, or k0 < 0."""
    a = p.asmc
    for name in ("c", "lam", "gamma", "eps"):
        x = np.asarray(getattr(a, name), dtype=np.float64)
        if not np.all(x > 0):
            raise ValueError(f"asmc.{name} = {x} must be > 0")
    if not np.all(np.asarray(a.k0, dtype=np.float64) >= 0):
        raise ValueError("asmc.k0 must be >= 0")


ASMC = Controller(name="asmc", label="ASMC (baseline)", color="tab:red", gains="asmc",
                  sweep={f: CHANNELS for f in ("c", "lam", "gamma", "k0", "eps")}, uses_estimate=False,
                  init=init, outer=outer, inner=inner, validate=validate, start_checks=lambda p, s, e0, nom: [],
                  tunable=lambda p: around(p.asmc, ("c", "lam", "gamma", "k0")))
