"""ANFTSMC as a closed-loop controller (``interface.Controller``): the PPF-transformed position law of
eqs 21-28 and the attitude law of eqs 31-37 (``nftsm``), with the adaptive m-hat, J-hat, T-hat and the
fault estimate sigma-hat, d-hat it is fed. Adaptive state (9,): m-hat (3,) [kg], J-hat (3,) [kg m^2],
T-hat (3,) (inertia ratios)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from quadftc_jax.control.nftsm import attitude_law, position_law, sliding_terms, split_gains
from quadftc_jax.control.ppf import transform
from quadftc_jax.control.surrogate import PLAIN, SIGN_FUNCTIONS, smooth_powers
from quadftc_jax.interface import Command, Controller, Errors, Estimate, Inner, Nominal, Outer, around
from quadftc_jax.model.dynamics import inertia_ratios
from quadftc_jax.model.faults import CHANNELS

AXES = ("x", "y", "z")


def project(x, x_dot, lo, hi):
    """Zero the rate where it would push x out of [lo, hi] (§11.3)."""
    out = ((x <= lo) & (x_dot < 0)) | ((x >= hi) & (x_dot > 0))
    return jnp.where(out, 0.0, x_dot)


def init(params, nom: Nominal):
    """m-hat = m(0) on all three channels, J-hat = J(0), T-hat = T(J(0)) [D14]."""
    return jnp.concatenate([jnp.broadcast_to(nom.m, nom.J.shape), nom.J, inertia_ratios(nom.J)])


def outer(err: Errors, adapt, est: Estimate, params, nom: Nominal, cfg) -> Outer:
    """Eqs 21-28 on the PPF-transformed error. The attitude error depends on the state only (filter +
    Theta), so the sliding terms of all six channels are evaluated here together (fewer, wider
    kernels) and handed to ``inner``."""
    n = params.nftsm
    m_hat = adapt[0:3]
    g_pos, g_att = split_gains(n)
    tr = transform(params.ppf, err.e, err.e_dot, *err.mu)
    terms = sliding_terms(jnp.concatenate([tr[0], err.ea]), jnp.concatenate([tr[1] * tr[2], err.ea_dot]), n,
                          SIGN_FUNCTIONS[cfg.sign], smooth_powers(cfg.pow_eps) if cfg.pow_eps else PLAIN)
    U, m_hat_dot = position_law(tr, tuple(v[:3] for v in terms), err.a_d, m_hat, est.sigma_hat[:3], est.d_hat[:3],
                                err.grav, g_pos)
    m_hat_dot = project(m_hat, m_hat_dot, n.m_bounds[0], n.m_bounds[1])
    return Outer(U, m_hat, (terms, g_att, m_hat_dot))


def inner(err: Errors, out: Outer, cmd: Command, adapt, est: Estimate, params, nom: Nominal, cfg) -> Inner:
    """Eqs 31-37; J-hat projected onto [J_min, inf)."""
    terms, g_att, m_hat_dot = out.carry
    J_hat, T_hat = adapt[3:6], adapt[6:9]
    U_R, J_hat_dot, T_hat_dot = attitude_law(tuple(v[3:] for v in terms), cmd.acc_ref, err.Om, J_hat, T_hat,
                                             est.sigma_hat[3:], est.d_hat[3:], params.vehicle.k_drag, g_att,
                                             params.nftsm.c)
    J_hat_dot = project(J_hat, J_hat_dot, params.nftsm.J_min, jnp.inf)
    return Inner(cmd.Uz, U_R, J_hat, terms[0], jnp.concatenate([m_hat_dot, J_hat_dot, T_hat_dot]))


def _check(cond, msg):
    if not bool(np.all(cond)):
        raise ValueError(msg)


def validate(p) -> None:
    """ValueError naming the gain if ``p.nftsm`` violates 1 < beta < 2 < ... (eqs 21, 32) or a bound."""
    n = p.nftsm
    arr = lambda x: np.asarray(x, dtype=np.float64)
    beta = arr(n.beta)
    _check((beta > 1) & (beta < 2), f"nftsm.beta = {beta} must satisfy 1 < beta < 2")
    _check(arr(n.alpha) > beta, f"nftsm.alpha = {arr(n.alpha)} must be > beta = {beta}")
    for name in ("k1", "k2", "q", "p", "delta", "c", "eps"):
        x = arr(getattr(n, name))
        _check(x > 0, f"nftsm.{name} = {x} must be > 0")
    mb = arr(n.m_bounds)
    _check((mb[..., 0] > 0) & (mb[..., 1] > mb[..., 0]), f"nftsm.m_bounds = {mb} must satisfy 0 < low < high")
    _check(arr(n.J_min) > 0, "nftsm.J_min must be > 0")


def start_checks(p, scen, e0, nom: Nominal) -> list:
    """Per run (leading axis B of every array): the gains the sliding surfaces need, e(0) inside the PPF
    funnel (the transform of eq 20 is undefined outside, docs/derivation.md §4), the take-off mass and
    inertia inside the projection bounds of m-hat and J-hat (§11.3)."""
    n, f = p.nftsm, p.ppf
    r = lambda a: np.round(a, 4)
    lo, hi = -np.asarray(f.kappa_l) * np.asarray(f.mu0), np.asarray(f.kappa_u) * np.asarray(f.mu0)
    mb, m0, J0, J_min = np.asarray(n.m_bounds), np.asarray(nom.m), np.asarray(nom.J), np.asarray(n.J_min)
    return [
        (np.all((n.beta > 1) & (n.beta < 2), -1), lambda i: f"nftsm.beta = {n.beta[i]} must satisfy 1 < beta < 2"),
        (np.all(n.alpha > n.beta, -1),
         lambda i: f"nftsm.alpha must be > beta (alpha = {n.alpha[i]}, beta = {n.beta[i]})"),
        (np.all(f.mu0 >= f.mu_inf, -1),
         lambda i: f"ppf.mu0 must be >= ppf.mu_inf (mu0 = {f.mu0[i]}, mu_inf = {f.mu_inf[i]})"),
        (np.all((e0 > lo) & (e0 < hi), -1),
         lambda i: f"scenario.p0: initial error {r(e0[i])} m is outside the PPF funnel ({r(lo[i])}, {r(hi[i])}); "
                   "the transform of eq 20 is undefined there"),
        ((m0 >= mb[:, 0]) & (m0 <= mb[:, 1]),
         lambda i: f"take-off mass {m0[i]:.3f} kg (vehicle.m0 + load.rho0) is outside nftsm.m_bounds {mb[i]}"),
        (np.all(J0 >= J_min[:, None], -1), lambda i: f"take-off inertia {J0[i]} is below nftsm.J_min = {J_min[i]}"),
    ]


ANFTSMC = Controller(
    name="anftsmc", label="ANFTSMC (proposed)", color="tab:blue", gains="nftsm",
    sweep={f: AXES if f == "c" else CHANNELS for f in ("alpha", "beta", "k1", "k2", "q", "p", "delta", "c", "eps")},
    uses_estimate=True, init=init, outer=outer, inner=inner, validate=validate, start_checks=start_checks,
    tunable=lambda p: {"alpha": (1.0, 4.0), "beta": (1.0, 2.0),
                       **around(p.nftsm, ("k1", "k2", "q", "p", "delta", "c"), 1e-2, 1e2)})
