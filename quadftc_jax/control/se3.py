"""Geometric tracking controller on SE(3) (Lee, Leok and McClamroch, 2010) as a closed-loop controller
(``interface.Controller``): the baseline RotorPy and crazyflow ship. docs/derivation.md §14.

z up (the paper's frame): the desired force F = -k_x e_x - k_v e_v + m_n (g e3 + a_d) sets the body z axis
b3d = F/|F|; with b1d = (cos psi_d, sin psi_d, 0) it gives R_d = [b2d x b3d, b2d, b3d], b2d =
b3d x b1d / |b3d x b1d|. Thrust f = F . R e3, torque M = -k_R e_R - k_W e_W + Omega x J_n Omega with
e_R = vee(R_d^T R - R^T R_d) / 2 and R = Rz(psi) Ry(theta) Rx(phi) built from the plant's Euler angles.
Omega_d and its rate are neglected (as RotorPy does): e_W = Omega, and the feed-forward term
J (hat(Omega) R^T R_d Omega_d - R^T R_d Omega_d-dot) drops. m_n, J_n are the take-off mass and inertia;
no adaptation and no fault estimate. The extraction and command filter still run (the logged attitude
reference), but the law uses R_d directly.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from quadftc_jax.interface import Command, Controller, Errors, Estimate, Inner, Nominal, Outer, around
from quadftc_jax.model.dynamics import rotation
from quadftc_jax.numerics import sincos, usum

AXES = ("x", "y", "z")


def cross(a, b):
    """a x b of (3,) vectors (trailing batch axes allowed)."""
    return jnp.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(a):
    return a / jnp.sqrt(usum(a * a))


def desired_rotation(F, psi_d):
    """R_d (3, 3) from the desired force F (3,) [N] and yaw psi_d () [rad]: columns b1d', b2d, b3d."""
    b3 = _unit(F)
    s, c = sincos(psi_d)
    b2 = _unit(cross(b3, jnp.stack([c, s, jnp.zeros_like(s)])))
    return jnp.stack([cross(b2, b3), b2, b3], axis=1)


def attitude_error(R_d, R):
    """e_R = vee(R_d^T R - R^T R_d) / 2 (3,): for a rotation by a about a unit axis n, sin(a) n."""
    A = usum(R_d[:, :, None] * R[:, None, :])  # A[i, j] = sum_k R_d[k, i] R[k, j]
    return 0.5 * jnp.stack([A[2, 1] - A[1, 2], A[0, 2] - A[2, 0], A[1, 0] - A[0, 1]])


def outer(err: Errors, adapt, est: Estimate, params, nom: Nominal, cfg) -> Outer:
    """F = -k_x e_x - k_v e_v + m_n (g e3 + a_d) [N] (the virtual force U)."""
    g = params.se3
    F = -g.k_x * err.e - g.k_v * err.e_dot + nom.m * (err.grav + err.a_d)
    return Outer(F, jnp.broadcast_to(nom.m, nom.J.shape))


def inner(err: Errors, out: Outer, cmd: Command, adapt, est: Estimate, params, nom: Nominal, cfg) -> Inner:
    """Thrust f = F . R e3 [N], torque M = -k_R e_R - k_W Omega + Omega x J_n Omega [N m]; S logs the composite
    errors (e_v + (k_x/k_v) e_x, Omega + (k_R/k_W) e_R)."""
    g = params.se3
    R = rotation(err.Th)
    e_R = attitude_error(desired_rotation(out.U, err.att_ref[2]), R)
    M = -g.k_R * e_R - g.k_W * err.Om + cross(err.Om, nom.J * err.Om)
    S = jnp.concatenate([err.e_dot + (g.k_x / g.k_v) * err.e, err.Om + (g.k_R / g.k_W) * e_R])
    return Inner(usum(out.U * R[:, 2]), M, nom.J, S, None)


def validate(p) -> None:
    """ValueError naming the gain if a ``p.se3`` gain is not > 0 (finite)."""
    for name in ("k_x", "k_v", "k_R", "k_W"):
        x = np.asarray(getattr(p.se3, name), dtype=np.float64)
        if not np.all(np.isfinite(x) & (x > 0)):
            raise ValueError(f"se3.{name} = {x} must be finite and > 0")


SE3 = Controller(name="se3", label="SE(3) geometric (Lee 2010)", color="tab:green", gains="se3",
                 sweep={f: AXES for f in ("k_x", "k_v", "k_R", "k_W")}, uses_estimate=False,
                 init=lambda params, nom: None, outer=outer, inner=inner, validate=validate,
                 start_checks=lambda p, s, e0, nom: [], tunable=lambda p: around(p.se3, ("k_x", "k_v", "k_R", "k_W")))
