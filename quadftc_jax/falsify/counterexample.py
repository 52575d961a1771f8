"""A searched run as a ``quadftc simulate`` config, and its re-simulation.

The run is built by ``sampling.build`` (as the search flew it) and written out leaf by leaf: the base
scenario, every active fault of the built scenario (the base's and the searched ones) as ``[[fault]]``
tables, the whole load curve, the noise bound, p0 and v0, the vehicle, trajectory and wind, every
``SimConfig`` field (the deployed sign included), the varied gain fields and the funnel rule of ``[ppf]``,
the disturbance seed, the campaign's requirements and the batched layout the search flew it in.
Floats are written with ``repr`` (exact round trip).
"""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np

from quadftc_jax import registry
from quadftc_jax.campaign.execute import fly_lane, layout
from quadftc_jax.campaign.sampling import build
from quadftc_jax.falsify.box import Box
from quadftc_jax.formats.config import MOTORS, load_toml, read_toml
from quadftc_jax.formats.limits import VECTOR
from quadftc_jax.loop.sim import prepare
from quadftc_jax.model.faults import CHANNELS, KINDS, NONE
from quadftc_jax.model.params import Params, SimConfig
from quadftc_jax.model.payload import FAMILIES
from quadftc_jax.verdicts.requirements import build as build_requirements
from quadftc_jax.verdicts.requirements import margin_dict

FAULT_FIELDS = {"step": ("severity", "t0"), "sine": ("severity", "t0", "amp", "omega", "phase"),
                "ramp": ("severity", "t0", "duration")}


def _val(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_val(x) for x in np.asarray(v).tolist()) + "]"
    return repr(float(v))


def _faults(fault, names) -> list[str]:
    out = []
    kinds = {v: k for k, v in KINDS.items()}
    for i, name in enumerate(names):
        k = int(np.asarray(fault.kind)[i])
        if k == NONE:
            continue
        kind = kinds[k]
        out += ["", "[[fault]]", f"channel = {_val(name)}", f"kind = {_val(kind)}"]
        out += [f"{f} = {_val(np.asarray(getattr(fault, f))[i])}" for f in FAULT_FIELDS[kind]]
    return out


def spec_of(controller: str) -> str:
    """What a config written elsewhere names ``controller`` by: its name (built-in), else its spec (a
    file's path made absolute)."""
    return controller if controller in registry.CONTROLLERS else registry.absolute(registry.source_of("controller",
                                                                                                      controller))


def _table(name: str, d: dict) -> list[str]:
    """``[name]`` with the keys of ``d`` (a sub-dict as ``[name.key]``)."""
    out = ["", f"[{name}]"] + [f"{k} = {_val(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            out += _table(f"{name}.{k}", v)
    return out


def _scene(spec, table: dict, scen) -> list[str]:
    """The [vehicle], [reference] and [wind] tables of one built run (the wind as flown: its intensities and
    scale lengths). A vehicle or trajectory varied per run has no run-file form: ValueError."""
    varied = sorted({n.split(".")[0] for n in table if n.startswith(("vehicle.", "reference."))})
    if varied:
        raise ValueError(f"counterexample: a run whose {' and '.join(varied)} is varied per run ([vary.{varied[0]}]) "
                         "cannot be written as a simulate config")
    out = [] if "vehicle" not in spec.raw else _table("vehicle", spec.raw["vehicle"])
    out += [] if spec.reference is None else _table("reference", spec.reference)
    if spec.wind is not None or any(n.startswith("wind.") for n in table):
        w = jax.tree_util.tree_map(lambda a: np.asarray(a)[0], scen.wind)
        out += _table("wind", {"speed": w.speed, "direction": w.direction, "vertical": w.vertical, "sigma": w.sigma,
                               "length": w.length, "gust": {"amplitude": w.gust, "start": w.gust_start,
                                                            "duration": w.gust_duration}})
    return out


def config_text(box: Box, params: Params, controller: str, seed: int, z, arm: int, header: list[str]) -> str:
    """The simulate config (TOML text) of point (z, arm) under ``controller`` with disturbance seed ``seed``: the
    run's quantities, the campaign's requirements and its ``[layout]`` (lane 0 of a batch of VECTOR runs, the
    groups the campaign gives per run): ``quadftc simulate`` flies it in the program that scored it."""
    spec = box.spec
    table = box.table(np.asarray(z)[None], [arm])
    scen, p = build(spec, table, params, 1)
    one = lambda a: np.asarray(a)[0]
    noise = one(scen.noise)
    if not np.all(noise == noise[0]):
        raise ValueError("counterexample: a per-channel noise bound cannot be written as the config's scalar noise")
    varied = sorted(layout(spec, params, table, 1)[2])
    lines = [f"# {h}" for h in header]
    lines += [f"scenario = {_val(spec.scenario)}", f"controller = {_val(spec_of(controller))}", f"seed = {int(seed)}",
              f"noise = {_val(noise[0])}", f"p0 = {_val(one(scen.p0))}", f"v0 = {_val(one(scen.v0))}", "",
              "[layout]", f"lanes = {VECTOR}", f"varied = {_val(varied)}"]
    lines += _table("requirements", spec.requirements.as_dict())
    lines += _scene(spec, table, scen) + ["", "[sim]"]
    lines += [f"{f.name} = {_val(getattr(spec.sim, f.name))}" for f in dataclasses.fields(SimConfig)
              if f.name != "controller"]
    fam = {v: k for k, v in FAMILIES.items()}[int(one(scen.load.family))]
    lines += ["", "[load]", f"family = {_val(fam)}"]
    lines += [f"{k} = {_val(one(getattr(scen.load, k)))}" for k in ("rho0", "t0", "rate", "rho_end")]
    lines += _faults(jax_free(scen.fault), CHANNELS) + _faults(jax_free(scen.motor_fault), MOTORS)
    gains: dict[str, set] = {}
    for name in table:
        if name.startswith("gains."):
            _, g, f, *_ = name.split(".")
            gains.setdefault(g, set()).add(f)
    for g, fields in gains.items():
        lines += ["", f"[gains.{g}]"] + [f"{f} = {_val(one(getattr(getattr(p, g), f)))}" for f in sorted(fields)]
    if spec.mu0 == "auto":
        lines += ["", "[gains.ppf]", 'mu0 = "auto"', f"r0 = {_val(spec.r0)}"]
    elif spec.mu0 is not None:
        lines += ["", "[gains.ppf]", f"mu0 = {_val(list(spec.mu0))}"]
    return "\n".join(lines) + "\n"


def jax_free(fault):
    """The fault's (1, n) leaves as (n,) numpy arrays."""
    return type(fault)(**{f.name: np.asarray(getattr(fault, f.name))[0] for f in dataclasses.fields(fault)})


def resimulate(path: str, float64: bool = False) -> dict:
    """Fly a written config as ``quadftc simulate`` does (its ``[layout]``, its ``[requirements]``) and return
    its verdict (``requirements.margin_dict``); ``float64``: in double precision instead of its dtype."""
    scen, params, cfg, seed = load_toml(path)
    raw = read_toml(path)
    cfg = dataclasses.replace(cfg, dtype="float64") if float64 else cfg
    reqs = build_requirements(raw.get("requirements"))
    lay = raw.get("layout") or {}
    scen, params = prepare(scen, params, cfg, seed)
    _, _, marg = fly_lane(scen, params, cfg, jax.random.key(seed), frozenset(lay.get("varied", [])), reqs,
                          int(lay.get("lanes", VECTOR)), record=False)
    return margin_dict(marg, reqs)
