"""Requirements: named, controller-neutral predicates over one logged run, each with a signed margin.

A requirement holds when its margin is > 0. Margins are STL-style robustness values in the
requirement's own units divided by its threshold (dimensionless): for "value <= threshold over a
set of samples" the margin is min over the set of (threshold - value) / threshold, so 0.5 means
half the allowance is left and -1 means the value reached twice the threshold.

One code path gives both forms. ``margins(..., temp=0)`` is exact (the runs.csv columns, the
campaign's verdict); ``temp > 0`` replaces every min by a soft-min -temp log sum exp(-x / temp)
(and the saturation indicator by a sigmoid), a smooth lower bound that tends to the exact margin as
temp -> 0, for gradients (tuning, worst-case search). temp is in margin units.

Events are the load change, the fault onsets (``metrics.event_times``) and the motor faults' onsets
(``Scenario.motor_fault``); event k's window runs from t_k to the next later event (or the end of the run).

| name | value <= threshold | samples | units |
|---|---|---|---|
| tracking | position error norm <= band | t >= settle, outside [t_k, t_k + exclude) | m |
| recovery | position error norm <= band | [t_k + within, end of window k), every event | m |
| attitude | max_i abs attitude error <= band | t >= settle, outside [t_k, t_k + exclude) | rad |
| altitude_loss | z_d - z <= max_loss | every event window | m |
| tilt | max(abs phi, abs theta) <= max_deg | all | deg |
| finite | the state stays finite (margin 1, or minus the fraction of the run lost) | all | - |
| actuators | fraction of samples whose motor split leaves [f_min, f_max] <= max_fraction | alive | - |
| ppf | PPF ratio abs(e) / (kappa mu) <= 1 (off by default: ANFTSMC's own design bound) | all | - |

A requirement with no samples (no event, a window past the horizon) does not apply: its margin is
NaN and it counts as held.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax.control.ppf import ratio
from quadftc_jax.formats.schema.common import read
from quadftc_jax.formats.schema.requirements import RequirementsTable
from quadftc_jax.loop import single_run
from quadftc_jax.loop.sim import Record
from quadftc_jax.model.faults import NONE
from quadftc_jax.model.params import PPF, Actuators
from quadftc_jax.model.scenarios import Scenario

# name -> {parameter: default}; "enabled" is every requirement's on/off switch (the file's model: RequirementsTable)
DEFAULTS: dict[str, dict[str, float | bool]] = RequirementsTable().model_dump()
UNITS = {"band": "m", "settle": "s", "exclude": "s", "within": "s", "max_loss": "m", "max_deg": "deg",
         "max_fraction": "1"}
ATT_BAND_UNIT = "rad"  # attitude.band is in rad, not m
BIG = 10.0  # stands in for +inf (no sample) inside soft-mins: far above any margin that matters


@dataclasses.dataclass(frozen=True)
class Requirements:
    """The enabled requirements and their parameters, hashable (a static argument of jitted code).
    ``items``: ((name, ((parameter, value), ...)), ...) in DEFAULTS order."""

    items: tuple

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.items)

    def get(self, name: str) -> dict:
        return dict(dict(self.items)[name])

    def as_dict(self) -> dict:
        """{name: {parameter: value}} of every requirement, "enabled" included (for manifests)."""
        on = set(self.names)
        return {n: {"enabled": n in on, **({k: v for k, v in dict(self.items)[n]} if n in on else
                                           {k: v for k, v in DEFAULTS[n].items() if k != "enabled"})}
                for n in DEFAULTS}


def build(table: dict | None = None, where: str = "requirements") -> Requirements:
    """Requirements from a ``[requirements]`` table laid over DEFAULTS: ``{tracking = {band = 0.1},
    ppf = {enabled = true}}``. Unknown names or parameters, and non-positive or non-finite values,
    are ConfigErrors naming the field."""
    t = read(RequirementsTable, {} if table is None else table, where).model_dump()
    return Requirements(tuple((n, tuple((k, float(v)) for k, v in p.items() if k != "enabled"))
                              for n, p in t.items() if p["enabled"]))


DEFAULT = build()


class Margins(NamedTuple):
    """Per-requirement margins of one run: ``value`` (n,) in Requirements.names order (NaN: does not
    apply) and the smallest applicable one ``min`` () (the run holds every requirement iff > 0)."""

    value: jnp.ndarray  # (n,)
    min: jnp.ndarray  # ()


def _soft_min(x, mask, temp):
    """min of x (T,) over mask (T,) (+BIG if empty); temp > 0: -temp logsumexp(-x / temp), a smooth
    lower bound within temp log T of the min."""
    x = jnp.where(mask, x, BIG)
    if temp == 0:
        return jnp.min(x)
    return -temp * jax.nn.logsumexp(-x / temp)


def _safe_norm(v):
    """Euclidean norm over the last axis with a finite gradient at 0."""
    sq = jnp.sum(v * v, -1)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


class _Run(NamedTuple):
    """What the requirements read of one run, derived once."""

    t: jnp.ndarray  # (T,) [s]
    ev: jnp.ndarray  # (E,) event times, +inf where absent [s]
    window_end: jnp.ndarray  # (E,) end of each event's window [s]
    e_norm: jnp.ndarray  # (T,) position error norm [m]


def _run(rec: Record, scen: Scenario, horizon: float) -> _Run:
    from quadftc_jax.verdicts.metrics import event_times

    mf = scen.motor_fault  # a motor's fault onset is an event too (sim.actuators = "motors")
    motors = jnp.where((mf.kind != NONE) & (mf.t0 < horizon), mf.t0, jnp.nan)
    ev = jnp.concatenate([event_times(scen, horizon), jnp.reshape(motors, (-1,))])
    ev = jnp.where(jnp.isnan(ev), jnp.inf, ev)
    nxt = jax.vmap(lambda tk: jnp.min(jnp.where(ev > tk, ev, horizon)))(ev)
    return _Run(rec.t, ev, jnp.minimum(nxt, horizon), _safe_norm(rec.e_pos))


def _outside_events(r: _Run, settle: float, exclude: float):
    near = (r.t[:, None] >= r.ev[None, :]) & (r.t[:, None] < r.ev[None, :] + exclude)
    return (r.t >= settle) & ~jnp.any(near, 1)


def _in_windows(r: _Run, delay: float):
    w = (r.t[:, None] >= r.ev[None, :] + delay) & (r.t[:, None] < r.window_end[None, :])
    return jnp.any(w, 1)


def _band(value, band):
    return (band - value) / band


def _margin(name, p, rec: Record, r: _Run, ppf: PPF, act: Actuators, horizon: float, temp: float):
    """(margin, applicable) of requirement ``name`` with parameters p."""
    if name == "tracking":
        mask = _outside_events(r, p["settle"], p["exclude"])
        return _soft_min(_band(r.e_norm, p["band"]), mask, temp), jnp.any(mask)
    if name == "recovery":
        mask = _in_windows(r, p["within"])
        return _soft_min(_band(r.e_norm, p["band"]), mask, temp), jnp.any(mask)
    if name == "attitude":
        mask = _outside_events(r, p["settle"], p["exclude"])
        return _soft_min(_band(jnp.max(jnp.abs(rec.e_att), 1), p["band"]), mask, temp), jnp.any(mask)
    if name == "altitude_loss":
        mask = _in_windows(r, 0.0)
        return _soft_min(_band(-rec.e_pos[:, 2], p["max_loss"]), mask, temp), jnp.any(mask)
    if name == "tilt":
        tilt = jnp.degrees(jnp.max(jnp.abs(rec.att[:, :2]), 1))
        return _soft_min(_band(tilt, p["max_deg"]), r.t >= 0, temp), jnp.array(True)
    if name == "finite":
        t_dead = jnp.min(jnp.where(rec.alive, jnp.inf, r.t))
        return jnp.where(jnp.isfinite(t_dead), -(horizon - t_dead) / horizon, 1.0), jnp.array(True)
    if name == "actuators":
        over = jnp.max(jnp.maximum(rec.f_cmd - act.f_max, act.f_min - rec.f_cmd), 1)  # (T,) [N], > 0: saturated
        sat = (over > 0) if temp == 0 else jax.nn.sigmoid(over / (temp * (act.f_max - act.f_min)))
        n = jnp.maximum(jnp.sum(rec.alive), 1)
        frac = jnp.sum(jnp.where(rec.alive, sat, 0.0)) / n
        return _band(frac, p["max_fraction"]), jnp.array(True)
    if name == "ppf":
        return _soft_min(1.0 - jnp.max(ratio(ppf, rec.e_pos, rec.mu), 1), r.t >= 0, temp), jnp.array(True)
    raise ValueError(f"unknown requirement {name!r}")


def margins(rec: Record, scen: Scenario, ppf: PPF, act: Actuators, horizon: float,
            reqs: Requirements = DEFAULT, temp: float = 0.0) -> Margins:
    """Margins of one run (``rec`` stacked over time; jittable with horizon, reqs and temp static;
    vmap it over runs). temp = 0: exact; temp > 0: the smooth lower bound (soft-min over samples and
    over the requirements)."""
    r = _run(rec, scen, horizon)
    vals, apps = zip(*(_margin(n, dict(p), rec, r, ppf, act, horizon, temp) for n, p in reqs.items), strict=True)
    vals, apps = jnp.stack(vals), jnp.stack(apps)
    return Margins(jnp.where(apps, vals, jnp.nan), _soft_min(vals, apps, temp))


_margins_jit = single_run.Jit(margins, static_argnums=(4, 5, 6))


def run_margins(rec: Record, scen: Scenario, params, cfg, reqs: Requirements = DEFAULT) -> dict:
    """Exact margins of one host Record (as ``simulate`` returns it with ``cfg``) as a JSON-ready dict:
    {"held": bool, "margin_min": float, "margins": {name: float or None (does not apply)}}."""
    from quadftc_jax.pytree import cast_floats

    dtype = cfg.jnp_dtype
    with jax.enable_x64(cfg.dtype == "float64"):
        m = _margins_jit(Record(*(None if a is None else jnp.asarray(a) for a in rec)), cast_floats(scen, dtype),
                         cast_floats(params.ppf, dtype), cast_floats(params.actuators, dtype), float(cfg.horizon),
                         reqs, 0.0)
    return margin_dict(np.asarray(m.value), reqs)


def margin_dict(value, reqs: Requirements) -> dict:
    """The JSON-ready verdict of one run's margins ``value`` (n,) in ``reqs.names`` order (NaN: does not apply)."""
    vals = {n: (None if math.isnan(v) else float(v)) for n, v in zip(reqs.names, np.asarray(value).tolist(),
                                                                      strict=True)}
    applied = [v for v in vals.values() if v is not None]
    low = min(applied) if applied else float(BIG)
    return {"held": bool(low > 0), "margin_min": float(low), "margins": vals}
