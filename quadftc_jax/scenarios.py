"""Scenario pytree (everything that varies between runs) and the named scenarios of the paper."""

from __future__ import annotations

from typing import Any

import numpy as np

from .model import faults as F
from .model.faults import Fault
from .model.payload import Load, paper_load
from .model.reference import Reference
from .pytree import pytree_dataclass, replace


@pytree_dataclass
class Scenario:
    """One run's exogenous data."""

    load: Load
    fault: Fault
    reference: Reference
    noise: Any  # (6,) disturbance bound |d_i| <= noise_i [m/s^2, rad/s^2]; 0 = deterministic
    p0: Any  # (3,) initial position [m]
    v0: Any  # (3,) initial velocity [m/s]


PAPER_NOISE = 0.1


def _base(fault: Fault, load: Load | None = None, noise: float = PAPER_NOISE) -> Scenario:
    ref = Reference.paper()
    v0 = np.array([ref.radius * ref.omega, 0.0, ref.climb])  # V(0) = V_d(0) [D10]
    return Scenario(load=paper_load() if load is None else load, fault=fault, reference=ref,
                    noise=np.full(6, noise), p0=np.array([-0.6, 1.2, 0.0]), v0=v0)


def paper() -> Scenario:
    """Default: eq 40 load + eq 41 faults + sigma4 = 0.6 from 12 s [D4, D4b]."""
    return _base(F.with_step(F.eq41(), 3, severity=0.4, t0=12.0))


def fdi() -> Scenario:
    """Sec. 5.1: eq 40 load and eq 41 faults only."""
    return _base(F.eq41())


def track() -> Scenario:
    """Sec. 5.2 read literally: eq 40 load and sigma4 = 0.6 from 12 s only."""
    return _base(F.with_step(F.no_fault(), 3, severity=0.4, t0=12.0))


def nofault() -> Scenario:
    """Eq 40 load, no actuator fault."""
    return _base(F.no_fault())


SCENARIOS = {"paper": paper, "fdi": fdi, "track": track, "nofault": nofault}


def get(name: str) -> Scenario:
    """Named scenario; raises ValueError listing the known names."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}")
    return SCENARIOS[name]()


def with_noise(s: Scenario, amp: float) -> Scenario:
    return replace(s, noise=np.full(6, float(amp)))


def with_zero_initial_velocity(s: Scenario) -> Scenario:
    """V(0) = 0, the alternative of [D10] (diverges with the coupled plant, §11.1)."""
    return replace(s, v0=np.zeros(3))


def _require(ok, msg):
    if not bool(np.all(ok)):  # written as "must hold", so NaN fails too
        raise ValueError(msg)


def validate_scenario(s: Scenario) -> None:
    """Raise ValueError naming the field if the scenario is not physical (NaN is refused)."""
    L, f = s.load, s.fault
    fam = np.asarray(L.family, dtype=float)
    _require(np.isin(fam, (0, 1, 2)), f"load.family = {L.family}; expected 0 (exp), 1 (step) or 2 (linear)")
    for name in ("rho0", "rho_end", "rate", "t0"):
        x = np.asarray(getattr(L, name), dtype=float)
        _require(np.isfinite(x) & (x >= 0), f"load.{name} = {x} must be finite and >= 0")
    kinds = np.asarray(f.kind, dtype=float)
    _require(np.isin(kinds, (0, 1, 2, 3)), f"fault.kind = {kinds}; expected 0..3 (none, step, sine, ramp)")
    for name in ("t0", "severity", "amp", "omega", "phase", "duration"):
        x = np.asarray(getattr(f, name), dtype=float)
        _require(np.isfinite(x), f"fault.{name} = {x} must be finite")
    sev = np.asarray(f.severity, dtype=float)
    _require((sev >= 0) & (sev <= 1), f"fault.severity = {sev} must be in [0, 1]")
    active = kinds != 0
    _require(np.asarray(f.t0, dtype=float)[active] >= 0, "fault.t0 must be >= 0")
    _require(np.asarray(f.duration, dtype=float)[kinds == 3] > 0, "fault.duration must be > 0 for a ramp")
    worst = 1.0 - sev - np.abs(np.asarray(f.amp, dtype=float)) * (kinds == 2)
    if np.any(worst[active] < 0):
        raise ValueError(f"fault profile goes below zero effectiveness on channel(s) "
                         f"{[F.CHANNELS[i] for i in np.nonzero(active & (worst < 0))[0]]}")
    for name in ("p0", "v0", "noise"):
        _require(np.isfinite(np.asarray(getattr(s, name), dtype=float)), f"scenario.{name} must be finite")
    _require(np.asarray(s.noise, dtype=float) >= 0, "noise must be >= 0")
