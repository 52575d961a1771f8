"""Run configs from TOML (``sweeps/paper.toml``): a named scenario plus overrides, strictly checked.

Unknown keys are refused with their dotted name, so a typo never silently runs the default.
"""

from __future__ import annotations

import dataclasses
import tomllib
from typing import Any

import numpy as np

from .model import faults as F
from .model.payload import FAMILIES, Load
from .params import Params, SimConfig
from .pytree import replace
from .scenarios import Scenario, get

TOP_KEYS = {"scenario", "controller", "seed", "noise", "v0", "p0", "sim", "load", "fault", "gains"}


class ConfigError(ValueError):
    """A malformed run config."""


def _check_keys(table: dict, allowed, where: str):
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(where + k for k in unknown)}; "
                          f"allowed: {sorted(allowed)}")


def _sim_config(table: dict, controller: str | None) -> SimConfig:
    names = {f.name for f in dataclasses.fields(SimConfig)} - {"controller"}
    _check_keys(table, names, "sim.")
    cfg = SimConfig(**table)
    return replace(cfg, controller=controller) if controller else cfg


def _load(table: dict) -> Load:
    _check_keys(table, {"family", "rho0", "t0", "rate", "rho_end"}, "load.")
    fam = table.get("family", "exp")
    if fam not in FAMILIES:
        raise ConfigError(f"load.family = {fam!r}; expected one of {sorted(FAMILIES)}")
    vals = {"rho0": 2.0, "t0": 5.0, "rate": 0.4, "rho_end": 0.0}
    vals.update({k: float(v) for k, v in table.items() if k != "family"})
    return Load(family=FAMILIES[fam], **vals)


def _faults(items: list) -> F.Fault:
    f = F.no_fault()
    for n, it in enumerate(items):
        where = f"fault[{n}]."
        _check_keys(it, {"channel", "kind", "severity", "t0", "amp", "omega", "phase", "duration"}, where)
        ch = it.get("channel")
        if ch not in F.CHANNELS:
            raise ConfigError(f"{where}channel = {ch!r}; expected one of {F.CHANNELS}")
        i = F.CHANNELS.index(ch)
        kind = it.get("kind", "step")
        if kind == "step":
            f = F.with_step(f, i, float(it["severity"]), float(it["t0"]))
        elif kind == "sine":
            f = F.with_sine(f, i, float(it["severity"]), float(it.get("amp", 0.0)), float(it.get("omega", 0.0)),
                            float(it.get("phase", 0.0)), float(it["t0"]))
        elif kind == "ramp":
            f = F.with_ramp(f, i, float(it["severity"]), float(it["t0"]), float(it.get("duration", 1.0)))
        else:
            raise ConfigError(f"{where}kind = {kind!r}; expected step, sine or ramp")
    return f


def _override(obj, table: dict, where: str):
    names = {f.name for f in dataclasses.fields(obj)}
    _check_keys(table, names, where)
    new = {}
    for k, v in table.items():
        old = np.asarray(getattr(obj, k), dtype=np.float64)
        arr = np.asarray(v, dtype=np.float64)
        if arr.shape not in ((), old.shape):
            raise ConfigError(f"{where}{k} has shape {arr.shape}; expected {old.shape} or a scalar")
        new[k] = np.broadcast_to(arr, old.shape).copy() if old.shape else float(arr)
    return replace(obj, **new)


def gains_from_table(params: Params, table: dict) -> Params:
    """Override parameter groups from a {group: {field: value}} table (groups of ``Params``)."""
    groups = {f.name for f in dataclasses.fields(Params)}
    _check_keys(table, groups, "gains.")
    for g, sub in table.items():
        params = replace(params, **{g: _override(getattr(params, g), sub, f"gains.{g}.")})
    return params


def from_dict(d: dict[str, Any]):
    """(Scenario, Params, SimConfig, seed) from a parsed config table."""
    _check_keys(d, TOP_KEYS, "")
    scen: Scenario = get(d.get("scenario", "paper"))
    if "load" in d:
        scen = replace(scen, load=_load(d["load"]))
    if "fault" in d:
        scen = replace(scen, fault=_faults(d["fault"]))
    if "noise" in d:
        scen = replace(scen, noise=np.full(6, float(d["noise"])))
    for k in ("p0", "v0"):
        if k in d:
            scen = replace(scen, **{k: np.asarray(d[k], dtype=np.float64).reshape(3)})
    cfg = _sim_config(d.get("sim", {}), d.get("controller"))
    params = gains_from_table(Params.paper(), d.get("gains", {}))
    seed = d.get("seed", 0)
    if not isinstance(seed, int):
        raise ConfigError(f"seed = {seed!r} must be an integer")
    return scen, params, cfg, seed


def load_toml(path: str, scenario: str | None = None):
    """Parse and check a run config file; ``scenario`` replaces its base scenario (the file's
    load, fault, noise and initial-state overrides still apply on top)."""
    try:
        with open(path, "rb") as f:
            d = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from e
    if scenario is not None:
        d["scenario"] = scenario
    return from_dict(d)
