"""What a controller or an estimator declares to the closed loop, and what the loop's stages pass.

``sim.derivative`` is a composition of stages, each a pure function of NamedTuples::

    errors -> estimator outputs -> controller.outer -> command (extraction + filter) -> controller.inner
           -> actuation -> plant and estimator right-hand sides

A controller is an ``Controller`` (registered by name in ``registry``): its gains group of ``Params``,
its initial adaptive state, its outer (position) law producing the virtual force U, its inner
(attitude) law producing thrust and torques, and whether it consumes the estimator's sigma-hat, d-hat.
An estimator is an ``Estimator``: the ``State`` slot it owns and its pure functions. Shapes below are
those of one run; in the batched loop every array also carries trailing batch axes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np


class Nominal(NamedTuple):
    """Take-off mass and inertia (t = 0): the model of ASMC and SE(3), ANFTSMC's initial estimates [D9, D14]."""

    m: Any  # () [kg]
    J: Any  # (3,) [kg m^2]


class Errors(NamedTuple):
    """Stage 1: the measured state split up and its errors against the reference and the filtered
    attitude command."""

    P: Any  # (3,) position [m]
    V: Any  # (3,) velocity [m/s]
    Th: Any  # (3,) Euler angles (phi, theta, psi) [rad]
    Om: Any  # (3,) body rates [rad/s]
    X2: Any  # (6,) (V, Omega), what the estimators observe
    e: Any  # (3,) P - p_d [m]
    e_dot: Any  # (3,) V - v_d [m/s]
    a_d: Any  # (3,) reference acceleration [m/s^2]
    grav: Any  # (3,) (0, 0, g) [m/s^2]
    mu: tuple  # (mu, mu-dot, mu-ddot) of the PPF funnel, each (3,) [m, m/s, m/s^2]
    psi_ext: Any  # () yaw the extraction uses (measured or desired, SimConfig.yaw_source) [rad]
    att_ref: Any  # (3,) filtered (phi_c, theta_c) and psi_d [rad]
    rate_ref: Any  # (3,) their rates [rad/s]
    ea: Any  # (3,) Theta - att_ref [rad]
    ea_dot: Any  # (3,) Omega - rate_ref [rad/s]
    zero: Any  # () zero of the run's batch shape


class EstOut(NamedTuple):
    """An estimator's output at one instant."""

    sigma: Any  # (6,) raw sigma-hat (unclipped)
    d_hat: Any = None  # (6,) disturbance estimate, None if the estimator has none
    aux: Any = None  # estimator-private values its right-hand side reuses


class Estimate(NamedTuple):
    """What a controller that consumes estimates is fed (ones / zeros when it consumes none)."""

    sigma_hat: Any  # (6,) sigma-hat clipped to observer.sigma_clip
    d_hat: Any  # (6,) disturbance estimate


class Outer(NamedTuple):
    """Outer (position) law output."""

    U: Any  # (3,) virtual force U1..U3 [N]
    m_hat: Any  # (3,) mass the law used (logged) [kg]
    carry: Any = None  # whatever the controller's inner law needs from its outer law


class Command(NamedTuple):
    """Extraction (U -> thrust, phi_d, theta_d) and the command filter."""

    Uz: Any  # () |U| [N]
    phi_d: Any  # () [rad]
    theta_d: Any  # () [rad]
    filt_dot: Any  # (4,) derivative of the filter state
    acc_ref: Any  # (3,) filtered attitude acceleration (psi: 0) [rad/s^2]


class Inner(NamedTuple):
    """Inner (attitude) law output."""

    Uz: Any  # () thrust sent [N]
    U_R: Any  # (3,) torques [N m]
    J_hat: Any  # (3,) inertia the law used (logged) [kg m^2]
    S: Any  # (6,) sliding variables or the law's composite errors (logged)
    adapt_dot: Any  # derivative of the adaptive state (None if the controller has none)


class Controller(NamedTuple):
    """A controller the closed loop can fly (see the module docstring)."""

    name: str
    label: str  # legend name
    color: str  # matplotlib colour of its curves
    gains: str  # its gains group: a field of ``params.Params`` (built-ins) or a key of ``Params.plugins``
    sweep: dict  # gain field -> channel labels a campaign may vary it on (vary.gains.<gains>.<field>.<ch>)
    uses_estimate: bool  # fed sigma-hat and d-hat by SimConfig.estimator
    init: Callable  # (params, nominal) -> adaptive state at t = 0 (None: none)
    outer: Callable  # (Errors, adapt, Estimate, params, nominal, cfg) -> Outer
    inner: Callable  # (Errors, Outer, Command, adapt, Estimate, params, nominal, cfg) -> Inner
    validate: Callable  # (params) -> None; ValueError naming the gain (host, numpy, leading batch axes)
    start_checks: Callable  # (params, scen, e0 (..., 3), nominal) -> [(ok (...,) bool, message)] (host, numpy)
    defaults: Callable | None = None  # (params) -> its gains pytree for that vehicle (host, numpy, one run), put
    #                                   in Params.plugins[gains] when absent; None: a gains group of Params
    tunable: dict | Callable = {}  # noqa: RUF012 (read only)  the fields `quadftc tune` may tune, with its default
    #   search box: {gain field: (low, high)} (numbers or per-channel lists), or (params) -> that dict for the
    #   gains and vehicle of params (e.g. ``around``); low > 0 searches log-uniformly


def around(gains, fields, low: float = 0.1, high: float = 10.0) -> dict:
    """A default search box {field: (low x g, high x g)} around the gains ``gains`` (a gains pytree, one run):
    for ``Controller.tunable`` of a law whose gains scale with the vehicle (each gain must be > 0)."""
    return {f: (low * np.asarray(getattr(gains, f), np.float64), high * np.asarray(getattr(gains, f), np.float64))
            for f in fields}


class Estimator(NamedTuple):
    """A fault estimator: continuous (its state is integrated with the plant) or discrete (step rate)."""

    name: str
    slot: str | None  # the ``State`` field holding its state (None: stateless)
    per_run: bool  # its algebra is per run: the batched loop vmaps instead of running batch-last
    init: Callable  # (X2 (6,), params, dtype) -> its state
    read: Callable  # (its state, X2, params) -> EstOut
    rhs: Callable | None = None  # continuous: (its state, X2, U6 (6,), m, J, params, EstOut) -> d/dt state
    update: Callable | None = None  # discrete, at a step's start: (state, plant x, seed, i, params, scen) -> (state, y)
    predict: Callable | None = None  # discrete, at its end: (state, y, u_int, Exo, nominal, params, cfg, dt) -> state


NO_ESTIMATOR = Estimator(name="none", slot=None, per_run=False, init=lambda X2, params, dtype: None,
                         read=lambda s, X2, params: None)
