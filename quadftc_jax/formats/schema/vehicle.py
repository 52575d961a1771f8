"""The ``[vehicle]`` table of run, campaign, tune and falsify files, and ``--vehicle NAME|FILE``.

``name`` picks an airframe of ``model.vehicles.AIRFRAMES`` (default ``paper``); any other key replaces that
field of it (units as in ``model.vehicles.Airframe``). ``airframe`` builds the Airframe; ``problems``
refuses a physically inconsistent one (one ConfigError line naming the field) and ``warnings`` lists the
softer cases. A ``--vehicle`` FILE is a TOML file holding a ``[vehicle]`` table.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Literal

from pydantic import Field

from quadftc_jax.formats.limits import ConfigError
from quadftc_jax.formats.schema.common import Real, Table, read
from quadftc_jax.formats.schema.gains import vec
from quadftc_jax.model.vehicles import AIRFRAMES, LAYOUTS, Airframe

TW_WARN = 1.5  # thrust-to-weight ratio below which a warning is printed


class VehicleTable(Table):
    """An airframe: a library entry (``name``) with any of its fields replaced."""

    name: Literal[tuple(AIRFRAMES)] = Field("paper", description="library airframe the other keys modify")
    m0: Real | None = Field(None, gt=0.0, description="[kg] empty mass")
    J0: vec(3, scalar=False) | None = Field(None, description="[kg m^2] principal inertia (3 numbers)")
    arm: Real | None = Field(None, gt=0.0, description="[m] centre-to-rotor distance")
    b: Real | None = Field(None, gt=0.0, description="[m] rotor yaw torque per newton of thrust")
    f_min: Real | None = Field(None, ge=0.0, description="[N] minimum thrust of one motor")
    f_max: Real | None = Field(None, gt=0.0, description="[N] maximum thrust of one motor")
    tau: Real | None = Field(None, gt=0.0, description="[s] first-order motor time constant")
    layout: Literal[(*LAYOUTS, "custom")] | None = Field(None, description='rotor layout: "+" (eq 1), "x" or '
                                                                           '"custom" (arm_angles, spins)')
    arm_angles: vec(4, scalar=False) | None = Field(None, description="[deg] custom layout: arm angles from +x "
                                                                      "toward +y")
    spins: vec(4, scalar=False) | None = Field(None, description="custom layout: spin signs (+1: reaction torque "
                                                                 "along +z)")
    k_drag: vec(3) | None = Field(None, description="[N m s^2] rotational drag k Omega^2 (the paper's)")
    d_lin: vec(3) | None = Field(None, description="[N s/m] body-frame linear drag on the air-relative velocity")
    J_rho: vec(3) | None = Field(None, description="[m^2] inertia added per kg of payload")
    g: Real | None = Field(None, gt=0.0, description="[m/s^2] gravity")


def _tuple(v, n: int) -> tuple:
    return tuple(float(x) for x in (v if isinstance(v, list | tuple) else [v] * n))


def airframe(t: VehicleTable) -> Airframe:
    """The library airframe ``t.name`` with the table's other keys replaced."""
    base, new = AIRFRAMES[t.name], {}
    for k in t.model_fields_set - {"name"}:
        v = getattr(t, k)
        n = {"J0": 3, "k_drag": 3, "d_lin": 3, "J_rho": 3, "arm_angles": 4, "spins": 4}.get(k)
        new[k] = v if k == "layout" else _tuple(v, n) if n else float(v)
    if new.get("layout", base.layout) != "custom" and ("arm_angles" in new or "spins" in new):
        raise ConfigError('vehicle.arm_angles / vehicle.spins apply only with vehicle.layout = "custom"')
    return dataclasses.replace(base, **new) if new else base


def problems(af: Airframe, dt: float, payload: float = 0.0) -> None:
    """Refuse ``af`` (ConfigError, its first problem's line) if ``Airframe.check`` finds one."""
    bad = af.check(dt, payload)
    if bad:
        raise ConfigError(bad[0])


def warnings(af: Airframe, payload: float = 0.0) -> list[str]:
    """Softer cases, one line each: a thrust-to-weight ratio below TW_WARN at ``payload`` [kg]."""
    m = af.m0 + payload
    tw = 4 * af.f_max / (m * af.g)
    line = (f"warning: vehicle.f_max = {af.f_max} N gives thrust-to-weight {tw:.2f} at {m:.4g} kg (below {TW_WARN}: "
            "little authority left to manoeuvre)")
    return [line] if tw < TW_WARN else []


def table(arg: str) -> dict:
    """The ``[vehicle]`` table that ``--vehicle NAME|FILE`` stands for: ``{"name": NAME}`` for a library name,
    else a TOML file's ``[vehicle]`` table."""
    from quadftc_jax.formats.tables import read_toml

    if arg in AIRFRAMES:
        return {"name": arg}
    if not os.path.isfile(arg):
        raise ConfigError(f"--vehicle {arg!r}: neither a library vehicle ({', '.join(AIRFRAMES)}) nor a file")
    d = read_toml(arg)
    if not isinstance(d.get("vehicle"), dict) or set(d) != {"vehicle"}:
        raise ConfigError(f"--vehicle {arg}: the file must hold one [vehicle] table (and nothing else)")
    read(VehicleTable, d["vehicle"], "vehicle")
    return d["vehicle"]


_WARNED: set[str] = set()


def params_of(af: Airframe, dt: float, payload: float = 0.0, heaviest: float | None = None):
    """``Params.for_vehicle(af, payload)`` once ``af`` passed ``problems`` at step ``dt`` [s] with the heaviest
    payload it carries (``heaviest`` [kg], default ``payload``); each warning line is printed once (stderr)."""
    import sys

    from quadftc_jax.model.params import Params

    heavy = payload if heaviest is None else max(payload, heaviest)
    problems(af, dt, heavy)
    for w in warnings(af, heavy):
        if w not in _WARNED:
            _WARNED.add(w)
            print(w, file=sys.stderr)
    return Params.for_vehicle(af, payload)


def warn_windless(d_lin) -> None:
    """Print once (stderr) that a [wind] cannot act: the wind acts through the body drag, and ``d_lin`` (3,) is 0."""
    import sys

    import numpy as np

    line = ("warning: [wind] acts through the body drag vehicle.d_lin, which is 0 for this vehicle (the paper's has "
            "none): the wind changes nothing; give vehicle.d_lin (N s/m) or fly a vehicle with drag")
    if not np.any(np.asarray(d_lin) > 0) and line not in _WARNED:
        _WARNED.add(line)
        print(line, file=sys.stderr)


def with_drag(cfg, af: Airframe, given: bool):
    """``cfg`` with ``drag = True`` for a vehicle with a body drag (d_lin > 0) unless ``sim.drag`` is
    ``given``."""
    return cfg if given or not any(x > 0 for x in af.d_lin) else dataclasses.replace(cfg, drag=True)
