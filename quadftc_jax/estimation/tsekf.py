"""Two-stage extended Kalman filter (TSEKF) of the actuator effectiveness sigma: the paper's comparison
estimator (its ref [35]), in the optimal two-stage form of Hsieh & Chen (1999) with EKF Jacobians.

Discrete filter model at the simulation step rate (explicit Euler over one step dt, inputs held):

    X2_{k+1} = X2_k + dt (F(X2_k) + a_k ⊙ sigma_k) + w_k,   Q_x = q_x dt^2
    sigma_{k+1} = sigma_k + w^sigma_k,                         Q_sigma = q_sigma dt   (random walk)
    y_k = X2_k + v_k,                                          R = r

with X2 = (V, Omega), F(X2) = (0, 0, -g, T(J_n) ⊙ (qr, pr, pq) - k Omega⊙Omega / J_n) and the regressor
a = (r3(Theta_y) U_z, U_R) / (m_n, m_n, m_n, J_n) (docs/derivation.md §8.1's a = B U6, with the measured Theta_y).
m_n, J_n are the model mass and inertia: the take-off values by default (the paper's TSEKF "relies on a
detailed mathematical model", hence its bias once the load changes), or the true m(t), J(t) together with
the load terms -(m-dot/m) V, -(J-dot/J) Omega of the plant [D3c].

The two stages: a bias-free filter (x-bar, P-bar), a bias filter (sigma-hat, P_sigma) and the coupling
V, with X2-hat = x-bar + V sigma-hat and P_xx = P-bar + V P_sigma V^T. Both measurement updates use the
Joseph form and every covariance is re-symmetrised, so P-bar and P_sigma stay symmetric positive definite
in float32. The result equals the augmented-state EKF on (X2, sigma) (a test checks it).

State: one (20, 6) array. Row 0 x-bar, row 1 sigma-hat, rows 2-7 P-bar, rows 8-13 P_sigma, rows 14-19 V.
In ``sim.rollout`` it holds the prior (predicted) estimate between steps; each step runs ``update`` with
the measurement at the step's start, the controller uses that posterior over the four RK4 stages, and
``predict`` then propagates it with the input the plant integrated over the step: the RK4 average of the
sent (U_z, U_R). (The stage-1 input alone read sigma6 as about 0.65: the controller acts within a step.)
Where an input is mostly the loop's reaction to the per-step disturbance (U_psi here), that reaction is
correlated with the disturbance of the same step and sigma-hat is biased towards 0: a closed-loop
identification limit, not a numerical one. ``TSEKF`` declares it to the closed loop (``interface.Estimator``,
discrete: ``step_update`` before a step's RK4 stages, ``step_predict`` after them; its slot is ``State.kf``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from quadftc_jax.interface import Estimator, EstOut
from quadftc_jax.model.dynamics import gyro, inertia_ratios, thrust_axis
from quadftc_jax.model.params import TSEKFParams
from quadftc_jax.model.sensors import measure
from quadftc_jax.numerics import usum

_XB, _SG, _PB, _PS, _V = 0, 1, slice(2, 8), slice(8, 14), slice(14, 20)


def _sym(P):
    return 0.5 * (P + P.T)


def _mm(A, B):
    """A @ B for small matrices as fusible multiply-adds (XLA:CPU runs a 6x6 dot as its own kernel)."""
    return usum(A[:, :, None] * B[None, :, :], axis=1)


def _mv(A, x):
    return usum(A * x[None, :], axis=1)


def spd_solve(S, B):
    """S^-1 B for a symmetric positive definite S (n, n), B (n, k): Cholesky unrolled over the static n
    (elementwise ops that fuse and vmap, in place of a LAPACK call per step)."""
    n = S.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = S[j, j] - sum(L[j][k] * L[j][k] for k in range(j))
        L[j][j] = jnp.sqrt(d)
        for i in range(j + 1, n):
            L[i][j] = (S[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    y = []
    for i in range(n):  # L y = B
        y.append((B[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i])
    x = [None] * n
    for i in reversed(range(n)):  # L^T x = y
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x)


def pack(xbar, sigma, Pbar, Psig, V):
    return jnp.concatenate([xbar[None], sigma[None], Pbar, Psig, V])


def unpack(kf):
    """(x-bar (6,), sigma-hat (6,), P-bar (6,6), P_sigma (6,6), V (6,6))."""
    return kf[_XB], kf[_SG], kf[_PB], kf[_PS], kf[_V]


def tsekf_init(X2, kp: TSEKFParams, dtype):
    """X2-hat(0) = X2(0) (measured), sigma-hat(0) = 1, diagonal P(0), no coupling."""
    z = jnp.zeros((6, 6), dtype)
    return pack(X2.astype(dtype), jnp.ones(6, dtype), jnp.diag(kp.p0_x).astype(dtype),
                jnp.diag(kp.p0_sigma).astype(dtype), z)


def estimates(kf):
    """(X2-hat (6,), sigma-hat (6,)) of the filter state."""
    xbar, sig, _, _, V = unpack(kf)
    return xbar + _mv(V, sig), sig


def full_covariance(kf):
    """Covariance (12, 12) of (X2, sigma) that the two stages represent."""
    _, _, Pb, Ps, V = unpack(kf)
    VPs = _mm(V, Ps)
    return jnp.block([[Pb + _mm(VPs, V.T), VPs], [VPs.T, Ps]])


def drift(X2, J, k_drag, g, damp=0.0):
    """F(X2) (6,): gravity on w, Coriolis and drag on Omega (eq 7 with the model inertia J), and the load
    terms -damp ⊙ X2 with damp = (m-dot/m (3,), J-dot/J (3,)) (zero for a constant model)."""
    Om = X2[3:]
    return jnp.concatenate([jnp.zeros(2, X2.dtype), -jnp.broadcast_to(g, (1,)).astype(X2.dtype),
                            inertia_ratios(J) * gyro(Om) - k_drag * Om * Om / J]) - damp * X2


def regressor(theta, Uz, U_R, m, J):
    """a (6,) = (r3(theta) U_z, U_R) / (m, m, m, J): X2-dot = F + a ⊙ sigma."""
    return jnp.concatenate([thrust_axis(theta) * Uz, U_R]) / jnp.concatenate([jnp.broadcast_to(m, (3,)), J])


def update(kf, y, kp: TSEKFParams):
    """Measurement update with y = measured X2 (6,) (H = I). Returns the posterior state."""
    xb, sg, Pb, Ps, V = unpack(kf)
    I6 = jnp.eye(6, dtype=kf.dtype)
    R = jnp.diag(kp.r).astype(kf.dtype)
    Sb = _sym(Pb + R)  # innovation covariance of the bias-free filter
    Kb = spd_solve(Sb, Pb).T  # P-bar Sb^-1 (both symmetric)
    r_bar = y - xb
    N = V  # sensitivity of the bias-free innovation to sigma (H V)
    NPs = _mm(N, Ps)
    Sg = _sym(_mm(NPs, N.T) + Sb)
    Kg = spd_solve(Sg, NPs).T  # P_sigma N^T Sg^-1
    sg_new = sg + _mv(Kg, r_bar - _mv(N, sg))
    xb_new = xb + _mv(Kb, r_bar)
    IKb, IKg = I6 - Kb, I6 - _mm(Kg, N)
    Pb_new = _sym(_mm(_mm(IKb, Pb), IKb.T) + _mm(Kb * kp.r.astype(kf.dtype)[None, :], Kb.T))  # Joseph form
    Ps_new = _sym(_mm(_mm(IKg, Ps), IKg.T) + _mm(_mm(Kg, Sb), Kg.T))
    return pack(xb_new, sg_new, Pb_new, Ps_new, V - _mm(Kb, N))


def predict(kf, theta, Uz, U_R, m, J, k_drag, g, dt, kp: TSEKFParams, damp=0.0):
    """Time update over one step with the inputs U_z (), U_R (3,) held, measured Euler angles theta (3,),
    model mass m, inertia J (3,) and load terms ``damp`` (see ``drift``). Returns the prior of the next step."""
    xb, sg, Pb, Ps, V = unpack(kf)
    dtype = kf.dtype
    x_hat = xb + _mv(V, sg)
    a = regressor(theta, Uz, U_R, m, J)
    f = lambda x: x + dt * (drift(x, J, k_drag, g, damp) + a * sg)
    x_pred = f(x_hat)
    A = jax.jacfwd(f)(x_hat)  # I + dt dF/dX2 at X2-hat
    U = _mm(A, V) + dt * jnp.diag(a)  # A V + E, E = dt diag(a) = d x_pred / d sigma
    q_s = (kp.q_sigma * dt).astype(dtype)
    Ps_pred = Ps + jnp.diag(q_s)
    U_bar = spd_solve(Ps_pred, _mm(Ps, U.T)).T  # U P_sigma P_sigma_pred^-1
    Qx = jnp.diag(kp.q_x * dt * dt).astype(dtype)
    # P-bar_pred = A P-bar A^T + Q_x + U (P_s - P_s P_s_pred^-1 P_s) U^T, and the bracket = P_s P_s_pred^-1 Q_s
    Pb_pred = _sym(_mm(_mm(A, Pb), A.T) + Qx + _mm(U_bar * q_s, U.T))
    return pack(x_pred - _mv(U_bar, sg), sg, Pb_pred, _sym(Ps_pred), U_bar)


def step_update(kf, x, seed, i, params, scen):
    """Update with y_k, the measured plant state at the start of step i (model.sensors). Returns
    (kf, y_k (12,))."""
    y = measure(x, seed, i, scen.sensor_noise)
    return update(kf, jnp.concatenate([y[3:6], y[9:12]]), params.tsekf), y


def step_predict(kf, y, u_int, exo, nom, params, cfg, dt):
    """Prediction over the step with its input, the RK4 average of the sent (U_z, U_R) = u_int / dt, the
    measured Euler angles and the model mass and inertia (take-off or true, SimConfig.tsekf_model)."""
    if cfg.tsekf_model == "nominal":
        m, J, damp = nom.m, nom.J, 0.0
    else:
        m, J, damp = exo.m, exo.J, jnp.concatenate([jnp.broadcast_to(exo.m_dot / exo.m, (3,)), exo.J_dot / exo.J])
    u = u_int / dt
    return predict(kf, y[6:9], u[0], u[1:], m, J, params.vehicle.k_drag, params.vehicle.g, dt, params.tsekf, damp)


TSEKF = Estimator(name="tsekf", slot="kf", per_run=True,
                  init=lambda X2, params, dtype: tsekf_init(X2, params.tsekf, dtype),
                  read=lambda kf, X2, params: EstOut(estimates(kf)[1]), update=step_update, predict=step_predict)
