"""Per-run figures of merit from a logged trajectory (pure jnp, so campaigns can vmap them).

Sums over time use ``numerics.time_sum`` (one fixed order), so a run's metrics do not depend on how
many runs a campaign chunk holds.

Events are the load change (if the payload changes) and every fault onset; event windows run from
an event to the next later event (or the end). Quantities that do not apply (an unfaulted channel,
an absent event) are NaN in arrays and ``null`` in JSON (see ``to_jsonable``), never a number.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax.control.ppf import ratio
from quadftc_jax.loop import single_run
from quadftc_jax.loop.sim import Record, has_estimate
from quadftc_jax.model.faults import CHANNELS, NONE
from quadftc_jax.model.params import PPF, SimConfig
from quadftc_jax.model.payload import EXP
from quadftc_jax.model.scenarios import Scenario
from quadftc_jax.numerics import time_sum
from quadftc_jax.pytree import cast_floats

POS_TOL = 0.05  # settling band of position errors [m]
ATT_TOL = 0.02  # settling band of attitude errors [rad]
SIGMA_TOL = 0.05  # band of |sigma-hat - sigma| for the estimator's convergence time
RMS_FROM = 2.0  # RMS errors are taken over t >= this [s]
FAULT_EST_DELAY = 2.0  # fault-estimation error is taken from onset + this [s]
TILT_LIMIT = math.radians(75.0)  # |phi| or |theta| above this is a crash
CRASH_REASONS = ("none", "nonfinite", "tilt", "ppf")


class Metrics(NamedTuple):
    settle_pos: jnp.ndarray  # (3,) time after which |e_pos_i| < POS_TOL until the first event [s] (NaN: never)
    settle_att: jnp.ndarray  # (3,) same for |e_att_i| < ATT_TOL [s]
    rms_pos: jnp.ndarray  # (3,) RMS position error for t >= RMS_FROM [m]
    rms_att: jnp.ndarray  # (3,) RMS attitude error for t >= RMS_FROM [rad]
    event_t: jnp.ndarray  # (7,) event times: load, then faults on channels 1..6 (NaN if absent) [s]
    event_peak_pos: jnp.ndarray  # (7, 3) peak |e_pos| in each event window [m]
    event_peak_att: jnp.ndarray  # (7, 3) peak |e_att| in each event window [rad]
    event_recovery_pos: jnp.ndarray  # (7,) time from the event until max_i |e_pos_i| < POS_TOL for the rest
    #                                  of its window [s] (NaN: not within the window)
    event_recovery_att: jnp.ndarray  # (7,) same for attitude with ATT_TOL [s]
    ppf_ratio: jnp.ndarray  # (3,) max |e|/(kappa mu) per axis (>= 1: violated)
    fault_est_err: jnp.ndarray  # (6,) mean |sigma-hat - sigma| over t >= onset + 2 s (NaN: no fault)
    fault_est_err_max: jnp.ndarray  # (6,) max of the same
    fault_est_time: jnp.ndarray  # (6,) time from onset until |sigma-hat - sigma| < SIGMA_TOL for good [s]
    #                              (NaN: still outside at the end)
    effort_thrust: jnp.ndarray  # () integral of Uz^2 [N^2 s]
    effort_torque: jnp.ndarray  # () integral of |U_R|^2 [N^2 m^2 s]
    max_U_R: jnp.ndarray  # (3,) max |U_R| [N m]
    max_Uz: jnp.ndarray  # () max thrust [N]
    chatter_thrust: jnp.ndarray  # () total variation of Uz over the log [N]
    chatter_torque: jnp.ndarray  # () total variation of U_R (sum over axes) over the log [N m]
    crash: jnp.ndarray  # () bool
    crash_reason: jnp.ndarray  # () int index into CRASH_REASONS
    crash_time: jnp.ndarray  # () time of the earliest failure (NaN if none) [s]
    monitor_est_err: jnp.ndarray  # (6,) fault_est_err of the passive monitor's sigma_mon (NaN: no monitor)
    monitor_est_err_max: jnp.ndarray  # (6,) fault_est_err_max of the same
    sat_frac: jnp.ndarray  # () fraction of the alive logged samples whose motor demand leaves [f_min, f_max]


def event_times(scen: Scenario, horizon: float):
    """(7,) load-change time (if the payload changes) then the fault onset of each channel; NaN if absent."""
    L = scen.load
    changes = (L.rho0 != L.rho_end) & ((L.family != EXP) | (L.rate > 0)) & (L.t0 < horizon)
    t_load = jnp.where(changes, L.t0, jnp.nan)
    f = scen.fault
    t_f = jnp.where((f.kind != NONE) & (f.t0 < horizon), f.t0, jnp.nan)
    return jnp.concatenate([jnp.reshape(t_load, (1,)), t_f])


def _last_exceed(t, bad, mask, t0, dt_log):
    """Time after t0 from which `bad` stays False within the window `mask`: 0 if never bad, NaN if
    still bad at the window's last sample (not settled) or if the window is empty."""
    last = jnp.max(jnp.where(mask & bad, t, -jnp.inf))
    end = jnp.max(jnp.where(mask, t, -jnp.inf))
    settled = jnp.where(jnp.isfinite(last), last + dt_log - t0, 0.0)
    return jnp.where(jnp.isfinite(end) & (last < end), settled, jnp.nan)


def _est_err(err, t, t_f):
    """Mean and max of err (T, 6) over t >= t_f + FAULT_EST_DELAY per channel (NaN: no sample)."""
    after = t[:, None] >= (t_f + FAULT_EST_DELAY)[None, :]
    n_after = jnp.sum(after, 0)
    fe_mean = jnp.where(n_after > 0, time_sum(jnp.where(after, err, 0.0)) / jnp.maximum(n_after, 1), jnp.nan)
    fe_max = jnp.where(n_after > 0, jnp.max(jnp.where(after, err, 0.0), 0), jnp.nan)
    return fe_mean, fe_max


def compute(rec: Record, scen: Scenario, ppf: PPF, horizon: float, has_estimator: bool = True,
            has_monitor: bool = False) -> Metrics:
    """Metrics of one run (jittable; horizon, has_estimator and has_monitor static). ``rec`` stacked over
    time, as returned by ``rollout``. Without an estimator (monitor) its fault-estimation fields are NaN."""
    t = rec.t
    dt_log = t[1] - t[0]
    ev = event_times(scen, horizon)
    first_ev = jnp.nanmin(jnp.concatenate([ev, jnp.array([horizon], t.dtype)]))
    pre = t < first_ev
    abs_pos, abs_att = jnp.abs(rec.e_pos), jnp.abs(rec.e_att)
    settle_pos = jax.vmap(lambda b: _last_exceed(t, b, pre, 0.0, dt_log), 1)(abs_pos > POS_TOL)
    settle_att = jax.vmap(lambda b: _last_exceed(t, b, pre, 0.0, dt_log), 1)(abs_att > ATT_TOL)
    late = (t >= RMS_FROM)[:, None]
    n_late = jnp.sum(late)
    rms = lambda x: jnp.where(n_late > 0, jnp.sqrt(time_sum(jnp.where(late, x**2, 0.0)) / jnp.maximum(n_late, 1)),
                              jnp.nan)
    rms_pos, rms_att = rms(rec.e_pos), rms(rec.e_att)

    ev_fill = jnp.where(jnp.isnan(ev), jnp.inf, ev)

    def window(tk):
        nxt = jnp.min(jnp.where(ev_fill > tk, ev_fill, horizon))
        return (t >= tk) & (t < nxt)

    def per_event(tk):
        w = window(tk)
        peak_p = jnp.max(jnp.where(w[:, None], abs_pos, 0.0), 0)
        peak_a = jnp.max(jnp.where(w[:, None], abs_att, 0.0), 0)
        rp = _last_exceed(t, jnp.max(abs_pos, 1) > POS_TOL, w, tk, dt_log)
        ra = _last_exceed(t, jnp.max(abs_att, 1) > ATT_TOL, w, tk, dt_log)
        return peak_p, peak_a, rp, ra

    pk_p, pk_a, rec_p, rec_a = jax.vmap(per_event)(ev_fill)
    absent = jnp.isnan(ev)
    nan = jnp.nan
    pk_p = jnp.where(absent[:, None], nan, pk_p)
    pk_a = jnp.where(absent[:, None], nan, pk_a)
    rec_p, rec_a = jnp.where(absent, nan, rec_p), jnp.where(absent, nan, rec_a)

    r = ratio(ppf, rec.e_pos, rec.mu)
    ppf_ratio = jnp.max(r, 0)

    err = jnp.abs(rec.sigma_hat - rec.sigma)
    t_f = ev[1:]
    fe_mean, fe_max = _est_err(err, t, t_f)
    since = t[:, None] >= t_f[None, :]
    fe_time = jax.vmap(lambda b, m, t0: _last_exceed(t, b, m, t0, dt_log), (1, 1, 0))(err > SIGMA_TOL, since, t_f)
    no_est = jnp.isnan(t_f) | (not has_estimator)
    fe_mean, fe_max, fe_time = (jnp.where(no_est, nan, v) for v in (fe_mean, fe_max, fe_time))
    if has_monitor and rec.sigma_mon is not None:
        mon_mean, mon_max = _est_err(jnp.abs(rec.sigma_mon - rec.sigma), t, t_f)
        mon_mean, mon_max = (jnp.where(jnp.isnan(t_f), nan, v) for v in (mon_mean, mon_max))
    else:
        mon_mean = mon_max = jnp.full(6, nan, t.dtype)

    alive = rec.alive
    live = alive[:, None]
    Uz = jnp.where(alive, rec.Uz, 0.0)
    U_R = jnp.where(live, rec.U_R, 0.0)
    effort_thrust = time_sum(Uz**2) * dt_log
    effort_torque = jnp.sum(time_sum(U_R**2)) * dt_log
    both = alive[1:] & alive[:-1]  # no spurious jump at the sample where a run died
    chatter_thrust = time_sum(jnp.where(both, jnp.abs(jnp.diff(Uz)), 0.0))
    chatter_torque = jnp.sum(time_sum(jnp.where(both[:, None], jnp.abs(jnp.diff(U_R, axis=0)), 0.0)))

    sat_frac = nan if rec.sat is None else jnp.sum(alive & rec.sat) / jnp.maximum(jnp.sum(alive), 1)

    tilt_bad = jnp.max(jnp.abs(rec.att[:, :2]), 1) > TILT_LIMIT
    ppf_bad = jnp.max(r, 1) >= 1.0
    dead = ~alive

    def first(b):
        return jnp.min(jnp.where(b, t, jnp.inf))

    times = jnp.stack([first(dead), first(tilt_bad), first(ppf_bad)])
    # the earliest failure is the reason (ties: nonfinite, then tilt, then ppf)
    reason = jnp.where(jnp.isfinite(jnp.min(times)), 1 + jnp.argmin(times), 0)
    t_crash = jnp.min(times)
    return Metrics(settle_pos=settle_pos, settle_att=settle_att, rms_pos=rms_pos, rms_att=rms_att,
                   event_t=ev, event_peak_pos=pk_p, event_peak_att=pk_a, event_recovery_pos=rec_p,
                   event_recovery_att=rec_a, ppf_ratio=ppf_ratio, fault_est_err=fe_mean,
                   fault_est_err_max=fe_max, fault_est_time=fe_time, effort_thrust=effort_thrust,
                   effort_torque=effort_torque, max_U_R=jnp.max(jnp.abs(U_R), 0), max_Uz=jnp.max(Uz),
                   chatter_thrust=chatter_thrust, chatter_torque=chatter_torque, crash=reason > 0,
                   crash_reason=reason, crash_time=jnp.where(reason > 0, t_crash, nan),
                   monitor_est_err=mon_mean, monitor_est_err_max=mon_max, sat_frac=sat_frac)


EVENT_LABELS = ("load",) + tuple(f"fault_{c}" for c in CHANNELS)


_compute_jit = single_run.Jit(compute, static_argnums=(3, 4, 5))


def run_metrics(rec: Record, scen: Scenario, ppf: PPF, cfg: SimConfig) -> Metrics:
    """``compute`` on host arrays (as returned by ``simulate`` with ``cfg``); returns numpy fields."""
    dtype = cfg.jnp_dtype
    has_est = has_estimate(cfg)
    with jax.enable_x64(cfg.dtype == "float64"):
        out = _compute_jit(Record(*(None if a is None else jnp.asarray(a) for a in rec)), cast_floats(scen, dtype),
                           cast_floats(ppf, dtype), float(cfg.horizon), has_est, cfg.monitor != "none")
        return Metrics(*(np.asarray(a) for a in out))


def json_ready(x):
    """JSON-ready copy: non-finite floats become None, numpy arrays lists, numpy scalars Python ones."""
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def to_jsonable(m: Metrics) -> dict:
    """Metrics as a JSON-ready dict: non-finite values become None, events are labelled."""
    d = {k: json_ready(np.asarray(v)) for k, v in m._asdict().items()}
    d["crash_reason"] = CRASH_REASONS[int(np.asarray(m.crash_reason))]
    d["event_labels"] = list(EVENT_LABELS)
    return d
