"""A cascaded PID for quadftc, written outside the package against ``quadftc_jax.interface`` only.

Fly it with ``quadftc simulate --controller examples/pid_controller.py:PID`` (docs/controllers.md).

Outer loop (position, z up): a PID on the position error with conditional-integration anti-windup gives
the desired force U = m_n (g e3 + a_d) - k_p e - k_i clip(I, -i_max, i_max) - k_d e_dot [N]; the package's
extraction turns U into the thrust |U| and the attitude command, and its command filter smooths that into
the attitude reference (Errors.att_ref, its rates and acceleration). Inner loop (attitude): a PD on the
error against that filtered reference, U_R = J_n acc_ref - k_R e_att - k_W e_att_dot [N m]. m_n, J_n: the
take-off mass and inertia (``interface.Nominal``); no adaptation and no fault estimate.

Every array below has the shape of one run ((3,), ()) followed by the run axes of the batched loop
((3, B), (B,)): the law uses only elementwise jax.numpy and broadcasting, so it works on both.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from quadftc_jax.interface import Controller, Inner, Nominal, Outer, around
from quadftc_jax.pytree import pytree_dataclass

GROUP = "pid"  # its gains group: Params.plugins["pid"], [pid] in a gains file, [gains.pid] in a run file
AXES = ("x", "y", "z")


@pytree_dataclass
class PIDGains:
    """Diagonal gains, (3,) each (x, y, z position; phi, theta, psi attitude)."""

    k_p: Any  # (3,) position gain [N/m]
    k_i: Any  # (3,) integral gain [N/(m s)]
    k_d: Any  # (3,) velocity gain [N s/m]
    i_max: Any  # (3,) anti-windup bound of the integrated position error [m s]
    k_R: Any  # (3,) attitude gain [N m/rad]
    k_W: Any  # (3,) attitude-rate gain [N m s/rad]


def defaults(params) -> PIDGains:
    """Gains for the vehicle of ``params``: position loops at 4 rad/s, attitude loops at 25 rad/s, critically
    damped (integral at a fifth of the position bandwidth) on the empty vehicle's mass m0 and inertia J0
    (params hold no payload: a payload m lowers the loop frequencies by sqrt(m0 / m))."""
    v = params.vehicle
    nom = Nominal(m=float(v.m0), J=np.asarray(v.J0, np.float64))
    wp, wa = 4.0, 25.0
    ones = np.ones(3)
    return PIDGains(k_p=nom.m * wp**2 * ones, k_i=nom.m * wp**3 / 5.0 * ones, k_d=2.0 * nom.m * wp * ones,
                    i_max=0.5 * ones, k_R=nom.J * wa**2, k_W=2.0 * nom.J * wa)


def init(params, nom: Nominal):
    """The integrated position error I (3, *run axes) [m s], zero at take-off."""
    return jnp.zeros((3, *jnp.shape(nom.m)))


def outer(err, adapt, est, params, nom: Nominal, cfg) -> Outer:
    """U = m_n (g e3 + a_d) - k_p e - k_i clip(I) - k_d e_dot [N]."""
    g = params.plugins[GROUP]
    integral = jnp.clip(adapt, -g.i_max, g.i_max)
    U = nom.m * (err.grav + err.a_d) - g.k_p * err.e - g.k_i * integral - g.k_d * err.e_dot
    return Outer(U, jnp.broadcast_to(nom.m, nom.J.shape))


def inner(err, out: Outer, cmd, adapt, est, params, nom: Nominal, cfg) -> Inner:
    """Thrust |U| (the extraction's), U_R = J_n acc_ref - k_R e_att - k_W e_att_dot [N m]; I integrates e
    except where it sits at its bound and e would push it further (anti-windup). S logs (e, e_att)."""
    g = params.plugins[GROUP]
    U_R = nom.J * cmd.acc_ref - g.k_R * err.ea - g.k_W * err.ea_dot
    wound = (jnp.abs(adapt) >= g.i_max) & (adapt * err.e > 0)
    return Inner(cmd.Uz, U_R, nom.J, jnp.concatenate([err.e, err.ea]), jnp.where(wound, 0.0, err.e))


def validate(params) -> None:
    """ValueError naming the gain if a gain is not finite and > 0 (k_i >= 0)."""
    g = params.plugins[GROUP]
    for name in ("k_p", "k_i", "k_d", "i_max", "k_R", "k_W"):
        x = np.asarray(getattr(g, name), np.float64)
        if not np.all(np.isfinite(x) & ((x >= 0) if name == "k_i" else (x > 0))):
            raise ValueError(f"{GROUP}.{name} = {x} must be finite and {'>= 0' if name == 'k_i' else '> 0'}")


PID = Controller(name="pid", label="cascaded PID (example)", color="tab:purple", gains=GROUP,
                 sweep={f: AXES for f in ("k_p", "k_i", "k_d", "k_R", "k_W")}, uses_estimate=False,
                 init=init, outer=outer, inner=inner, validate=validate, start_checks=lambda p, s, e0, nom: [],
                 defaults=defaults, tunable=lambda p: around(p.plugins[GROUP], ("k_p", "k_i", "k_d", "k_R", "k_W")))
