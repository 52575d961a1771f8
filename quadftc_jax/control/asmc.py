"""Conventional adaptive sliding-mode baseline [D9, §9]: linear surface, adaptive switching gain,
fixed nominal (take-off) mass and inertia, no PPF, no observer."""

from __future__ import annotations

from ..model.dynamics import gyro, inertia_ratios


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
