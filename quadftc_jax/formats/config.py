"""Run configs from TOML (the shipped ``paper``): a named scenario plus overrides, strictly checked.

The file's keys, types and defaults are ``formats.schema.run.RunFile``'s and a gains file's
``formats.schema.gains.GainsFile``'s: unknown keys are refused with their dotted name, so a typo never
silently runs the default.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np

from quadftc_jax import registry
from quadftc_jax.control.ppf import R0, auto_mu0
from quadftc_jax.formats.limits import ConfigError
from quadftc_jax.formats.schema.common import read
from quadftc_jax.formats.schema.gains import GROUPS, GainsFile
from quadftc_jax.formats.schema.run import MOTORS, RunFile
from quadftc_jax.formats.schema.vehicle import airframe, params_of, warn_windless, with_drag
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.model import faults as F
from quadftc_jax.model import params as P
from quadftc_jax.model.params import Params
from quadftc_jax.model.payload import FAMILIES, Load
from quadftc_jax.model.scenarios import Scenario, for_vehicle, get, initial_error, with_reference
from quadftc_jax.model.trajectories import from_table
from quadftc_jax.pytree import replace

__all__ = ["MOTORS", "ConfigError", "from_dict", "gains_from_table", "load_gains", "load_toml", "read_toml",
           "reference_of", "with_gains"]


def _faults(items: list) -> tuple[F.Fault, F.Fault]:
    """(virtual-channel fault, motor fault) from the validated [[fault]] tables."""
    from quadftc_jax.model.actuators import no_motor_fault

    f, fm = F.no_fault(), no_motor_fault()
    for it in items:
        motor = it.channel in MOTORS
        names = MOTORS if motor else F.CHANNELS
        v = {k: float(getattr(it, k)) for k in ("severity", "t0", *{"sine": ("amp", "omega", "phase"),
                                                                      "ramp": ("duration",)}.get(it.kind, ()))}
        g = F.put(fm if motor else f, F.on_channel(names.index(it.channel), len(names)), kind=it.kind, **v)
        f, fm = (f, g) if motor else (g, fm)
    return f, fm


def _apply(params: Params, table: dict) -> Params:
    """``params`` with the given fields of a validated {group: {field: value}} table (input order); a
    plug-in's group starts from its ``defaults(params)`` when Params.plugins lacks it."""
    plugs = {c.gains: c for c in registry.loaded().values()}
    for g, sub in table.items():
        obj, new = P.group(params, g) if g not in plugs or g in params.plugins else plugs[g].defaults(params), {}
        for k, v in sub.items():
            old = np.asarray(getattr(obj, k), dtype=np.float64)
            arr = np.asarray(v, dtype=np.float64)
            new[k] = np.broadcast_to(arr, old.shape).copy() if old.shape else float(arr)
        params = P.with_gains(params, g, replace(obj, **new))
    return params


def plugin_groups(table: dict, where: str = "gains") -> dict:
    """{group: fields} of the plug-in controllers' gains groups in a gains table ({group: {field: value}}),
    checked: each field one of the group's (from its ``defaults``) and a finite number or array (a group of
    no loaded plug-in is left to the gains file's schema). ConfigError naming ``<where>.<group>.<field>``."""
    plugs = {c.gains: c for c in registry.loaded().values()}
    out = {}
    for g, sub in table.items():
        if g not in plugs or g in GROUPS:
            continue
        if not isinstance(sub, dict):
            raise ConfigError(f"{where}.{g} must be a table of {plugs[g].name}'s gains")
        fields = [f.name for f in dataclasses.fields(plugs[g].defaults(Params.paper()))]
        for k, v in sub.items():
            if k not in fields:
                raise ConfigError(f"unknown key(s) {where}.{g}.{k}; allowed: {fields}")
            arr = np.asarray(v) if isinstance(v, (int, float, list)) and not isinstance(v, bool) else None
            if arr is None or arr.dtype.kind not in "iuf" or not np.all(np.isfinite(arr)):
                raise ConfigError(f"{where}.{g}.{k} = {v!r}; must be a finite number or a list of them")
        out[g] = sub
    return out


def gains_from_table(params: Params, table: dict) -> Params:
    """Override parameter groups from a {group: {field: value}} table (groups of ``Params``, and the gains
    groups of the plug-in controllers loaded, ``plugin_groups``)."""
    plug = plugin_groups(table)
    read(GainsFile, {g: v for g, v in table.items() if g not in plug}, "gains")
    return _apply(params, table)


def reference_of(table: dict, root: str | None):
    """The trajectory of a validated ``[reference]`` table (a ``file``'s path relative to ``root``); its
    constructor's ValueError (naming ``reference.<field>``) becomes a ConfigError."""
    try:
        return from_table(table, root)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def from_dict(d: dict[str, Any], root: str | None = None):
    """(Scenario, Params, SimConfig, seed) from a parsed config table; ``root``: the folder a ``[reference]``
    file's path is relative to (the config file's). A ``[reference]`` starts the vehicle at the same initial
    error from it (``scenarios.with_reference``) unless p0 / v0 are given. ``controller`` may be a spec (a
    file's path relative to ``root``), loaded first so that ``[gains.<its group>]`` can set its gains."""
    if isinstance(d.get("controller"), str):
        d = {**d, "controller": registry.controller(registry.relative_to(d["controller"], root or "")).name}
    plug = plugin_groups(d["gains"]) if isinstance(d.get("gains"), dict) else {}
    f = read(RunFile, {**d, "gains": {g: v for g, v in d["gains"].items() if g not in plug}} if plug else d)
    scen: Scenario = get(f.scenario)
    af = None if f.vehicle is None else airframe(f.vehicle)
    if af is not None:  # its payload default (none but for "paper"); a [load] still sets one
        scen = for_vehicle(scen, af.name)
    if f.load is not None:
        vals = {k: float(v) for k, v in f.load if k != "family"}
        scen = replace(scen, load=Load(family=FAMILIES[f.load.family], **vals))
    if "fault" in f.model_fields_set:
        fault, motor_fault = _faults(f.fault)
        scen = replace(scen, fault=fault, motor_fault=motor_fault)
    if f.sensor_noise is not None:
        scen = replace(scen, sensor_noise=np.broadcast_to(np.asarray(f.sensor_noise, np.float64), (12,)).copy())
    if f.noise is not None:
        scen = replace(scen, noise=np.full(6, float(f.noise)))
    if f.wind is not None:
        scen = replace(scen, wind=f.wind.wind())
    if f.reference is not None:
        scen = with_reference(scen, reference_of(d["reference"], root))
    for k in ("p0", "v0"):
        if getattr(f, k) is not None:
            scen = replace(scen, **{k: np.asarray(getattr(f, k), dtype=np.float64)})
    gains = d.get("gains", {})
    ppf = f.gains.ppf
    auto = ppf is not None and ppf.mu0 == "auto"
    if auto:  # mu0 = "auto": open the funnel so the start sits at ratio r0 (control.ppf.auto_mu0)
        gains = {**gains, "ppf": {k: v for k, v in gains["ppf"].items() if k not in ("mu0", "r0")}}
    cfg = f.sim.config(f.controller)
    if af is None:
        params = _apply(Params.paper(), gains)
    else:
        L = scen.load
        params = _apply(params_of(af, cfg.dt, float(L.rho0), float(max(L.rho0, L.rho_end))), gains)
        cfg = with_drag(cfg, af, "drag" in f.sim.model_fields_set)
    if auto:
        params = replace(params, ppf=auto_mu0(params.ppf, initial_error(scen), R0 if ppf.r0 is None else ppf.r0))
    if f.wind is not None:
        warn_windless(params.vehicle.d_lin)
    return scen, params, cfg, f.seed


def with_gains(params: Params, table: dict, where: str) -> Params:
    """``params`` with the groups of a gains table replaced, validated; errors are prefixed with ``where``
    (the gains file)."""
    from quadftc_jax.model.params import validate_params

    try:
        params = gains_from_table(params, table)
        validate_params(params)
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from e
    return params


def load_gains(path: str, params: Params) -> Params:
    """``params`` with the groups of a gains file replaced (``quadftc tune`` writes one).

    The file holds ``[group]`` tables of ``Params`` fields, e.g. ``[nftsm]`` with ``alpha = [...]`` (6,),
    the same form as a run config's ``[gains.<group>]`` tables. The result is validated.
    """
    return with_gains(params, read_toml(path), path)


def load_toml(path: str, scenario: str | None = None, vehicle: dict | None = None):
    """Parse and check a run config file; ``scenario`` replaces its base scenario (the file's
    load, fault, noise and initial-state overrides still apply on top), ``vehicle`` its ``[vehicle]`` table."""
    d = read_toml(path)
    if scenario is not None:
        d["scenario"] = scenario
    if vehicle is not None:
        d["vehicle"] = vehicle
    return from_dict(d, os.path.dirname(os.path.abspath(path)))
