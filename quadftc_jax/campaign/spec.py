"""Campaign configs: distributions over per-run quantities, parsed from TOML and checked strictly.

A campaign file (the shipped ``faults_mc``) has a ``[campaign]`` table (name, base scenario, runs or
repeats, seed, controllers), an optional ``[sim]`` table (``SimConfig`` fields), an optional
``[requirements]`` table (the verdict, laid over ``requirements.DEFAULTS``) and a ``[vary]`` tree whose
leaves are distributions::

    [vary]
    noise = { dist = "loguniform", low = 0.01, high = 0.3 }
    [[vary.fault]]                      # one or more faults, each on top of the base scenario's
    channel = { dist = "choice", values = ["x", "y", "z", "phi", "theta", "psi"] }
    severity = { dist = "grid", values = [0.2, 0.4, 0.6] }
    t0 = { dist = "uniform", low = 3.0, high = 20.0 }

A leaf is a bare value (fixed) or a table with ``dist`` = fixed | uniform | loguniform | normal (mean,
std, optional low/high: truncated) | choice (values, optional weights) | grid (values, or low/high/num).
Grid leaves form a full-factorial design; run i takes cell i mod n_cells (first grid leaf slowest). The
file's keys, types, bounds and rules are ``formats.schema.campaign.CampaignFile``'s.

``control_rate`` (Hz, 0 = the continuous loop; ``SimConfig.control_rate``) is a fixed value or a grid (each
rate is its own compiled program), each value checked as ``sim.control_rate`` would be; it is the slowest
grid leaf, so adding it leaves the other grid leaves' values of every run unchanged.

An optional ``[reference]`` table (``formats.schema.reference``; default the base scenario's helix) sets the
trajectory every run flies, started at the base scenario's initial error from it (``scenarios.with_reference``);
``[vary.reference]`` varies that kind's parameters per run (``reference.radius``, ``reference.amplitude.x``, ...),
and for waypoints each interior waypoint coordinate (``reference.points.<i>.<axis>``, i = 1 .. N-2) by ``perturb``.

An optional ``[wind]`` table (``formats.schema.wind``) sets every run's wind; ``[vary.wind]`` varies its speed,
direction and turbulence (W20 [m/s]) per run (``wind.speed``, ``wind.direction``, ``wind.turbulence``).

An optional ``[ppf]`` table sets the funnel's mu0: a number or 3 numbers [m], or ``mu0 = "auto"``
(``control.ppf.auto_mu0``: per run, the funnel opens so that the run's start sits at ratio ``r0``,
default 0.6, 0 < r0 < 1).
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import numpy as np

from quadftc_jax import registry
from quadftc_jax.control.ppf import R0
from quadftc_jax.formats.config import reference_of
from quadftc_jax.formats.limits import MAX_RUNS, ConfigError, number
from quadftc_jax.formats.schema.campaign import AXES, MOTORS, CampaignFile, gain_sweeps
from quadftc_jax.formats.schema.common import read
from quadftc_jax.formats.schema.vehicle import airframe, params_of, problems, warn_windless, with_drag
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.model.params import SimConfig
from quadftc_jax.verdicts.requirements import Requirements
from quadftc_jax.verdicts.requirements import build as build_requirements

INF = math.inf
__all__ = ["AXES", "MOTORS", "CampaignSpec", "Dist", "from_dict", "gain_sweeps", "load"]


@dataclasses.dataclass(frozen=True)
class Dist:
    """One per-run quantity's distribution. ``name`` is its dotted path (a runs.csv column)."""

    name: str
    kind: str  # one of DISTS
    args: dict  # the table's numbers / values
    categories: tuple | None = None  # allowed string values (choice/grid/fixed over labels)

    @property
    def values(self) -> list:
        """The support of a discrete distribution (choice, grid, fixed)."""
        if self.kind == "fixed":
            return [self.args["value"]]
        if self.kind == "grid" and "values" not in self.args:
            return list(np.linspace(self.args["low"], self.args["high"], int(self.args["num"])))
        return list(self.args["values"])

    def support(self) -> tuple[float, float]:
        """(min, max) of a numeric distribution's values."""
        if self.kind in ("uniform", "loguniform"):
            return self.args["low"], self.args["high"]
        if self.kind == "normal":
            return self.args.get("low", -INF), self.args.get("high", INF)
        v = self.values
        return min(v), max(v)


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """A parsed, validated campaign."""

    name: str
    scenario: str  # base scenario (scenarios.SCENARIOS)
    runs: int
    seed: int
    controllers: tuple[str, ...]
    sim: SimConfig
    dists: tuple[Dist, ...]
    n_faults: int  # number of [[vary.fault]] entries
    requirements: Requirements  # the verdict: [requirements] over requirements.DEFAULTS
    raw: dict  # the normalised config (recorded in manifest.json; its digest guards --resume)
    mu0: Any = None  # [ppf] mu0: None (the params' own), "auto" (per run, see r0) or a (3,) tuple [m]
    r0: float = R0  # funnel ratio of each run's start under mu0 = "auto"
    reference: dict | None = None  # the [reference] table (a file's path resolved); None: the scenario's helix
    trajectory: Any = None  # its trajectory (model.trajectories), built once
    vehicle: Any = None  # the [vehicle]'s model.vehicles.Airframe; None: the paper's Params and scenario
    wind: Any = None  # the [wind] table (formats.schema.wind.WindTable); None: calm air unless [vary.wind]

    def base_scenario(self):
        """The base scenario with the vehicle's payload default (``scenarios.for_vehicle``)."""
        from quadftc_jax.model.scenarios import for_vehicle, get

        s = get(self.scenario)
        return s if self.vehicle is None else for_vehicle(s, self.vehicle.name)

    def params(self):
        """The runs' Params before gains files and [vary]: the paper's, or ``Params.for_vehicle`` of the
        [vehicle] at the base scenario's payload."""
        from quadftc_jax.model.params import Params

        if self.vehicle is None:
            return Params.paper()
        return Params.for_vehicle(self.vehicle, float(self.base_scenario().load.rho0))

    @property
    def grid(self) -> tuple[Dist, ...]:
        return tuple(d for d in self.dists if d.kind == "grid")

    @property
    def n_cells(self) -> int:
        return int(np.prod([len(d.values) for d in self.grid])) if self.grid else 1


def _dists(vary, raw: dict, points: list) -> list[Dist]:
    """The Dists of a validated ``[vary]`` in the file's order (control_rate, faults, load, noise, p0_offset,
    reference, gains; each table's keys as written, a fault's kind first)."""
    leaf = lambda name, d: Dist(name, d.dist, d.args, d.labels)
    out = [leaf("control_rate", vary.control_rate)] if vary.control_rate is not None else []
    faults = raw.get("fault", [])
    for n, (f, ft) in enumerate(zip(vary.fault, [faults] if isinstance(faults, dict) else faults, strict=True)):
        for k in ("kind", *(k for k in ft if k != "kind")):
            out.append(leaf(f"fault{n}.{k}", getattr(f, k)))
    for k in raw.get("load", {}):
        out.append(leaf(f"load.{k}", getattr(vary.load, k)))
    if vary.noise is not None:
        out.append(leaf("noise", vary.noise))
    out += [leaf(f"p0_offset.{a}", getattr(vary.p0_offset, a)) for a in raw.get("p0_offset", {})]
    out += [leaf(f"wind.{k}", getattr(vary.wind, k)) for k in raw.get("wind", {})]
    for k, v in raw.get("reference", {}).items():
        value = getattr(vary.reference, k)
        if k == "perturb":  # every coordinate of every interior waypoint, each on its own
            out += [leaf(f"reference.points.{i}.{a}", value) for i in range(1, len(points) - 1) for a in AXES]
        elif isinstance(v, dict) and "dist" not in v:  # per axis: amplitude.x = {...}
            out += [leaf(f"reference.{k}.{a}", getattr(value, a)) for a in v]
        else:
            out.append(leaf(f"reference.{k}", value))
    for g, sub in raw.get("gains", {}).items():
        for f, v in sub.items():
            value = getattr(getattr(vary.gains, g), f)
            if isinstance(v, dict) and "dist" not in v:  # per channel: k1.z = {...}
                out += [leaf(f"gains.{g}.{f}.{c}", getattr(value, c)) for c in v]
            else:
                out.append(leaf(f"gains.{g}.{f}", value))
    for k in raw.get("vehicle", {}):
        sub = raw["vehicle"][k] if k == "scale" else {k: None}
        src = vary.vehicle.scale if k == "scale" else vary.vehicle
        out += [leaf(f"vehicle.{'scale.' if k == 'scale' else ''}{q}", getattr(src, q)) for q in sub]
    return out


def _load_controllers(names: list[str], root: str | None, plugins: dict) -> list[str]:
    """The declarations' names of ``names`` (registered names or specs, a file's path relative to ``root``),
    each loaded; ``plugins`` gets {name: spec} of those from outside the package. PluginError naming the
    first that does not load; ConfigError if two are one name."""
    out = []
    for c in names:
        name = registry.controller(registry.relative_to(c, root or "")).name
        if name in out:
            raise ConfigError(f"campaign.controllers: {c!r} is {name!r} again; the names must be distinct")
        if name not in registry.CONTROLLERS:
            plugins[name] = registry.source_of("controller", name)
        out.append(name)
    return out


def from_dict(d: dict, runs: int | None = None, controllers: list[str] | None = None,
              root: str | None = None, vehicle: dict | None = None) -> CampaignSpec:
    """Parse and validate a campaign table (``formats.schema.campaign.CampaignFile``); ``runs`` and
    ``controllers`` override the file's; ``root``: the folder a ``[reference]`` file's path is relative to (the
    campaign file's); ``vehicle`` replaces its ``[vehicle]`` table (``--vehicle``). A ``[falsify]`` table
    (``quadftc falsify``'s settings) is left to that command. A controller may be a spec (``registry``): a
    file's path relative to ``root`` in the file, to the working directory in ``controllers``; the spec keeps
    the declarations' names, ``raw["plugins"]`` the specs of those from outside ({name: spec}, read back
    here: a Ray worker rebuilds the spec from ``raw``)."""
    plugins = dict(d.get("plugins", {})) if isinstance(d, dict) else {}
    if plugins:
        d = {k: v for k, v in d.items() if k != "plugins"}
        for spec in plugins.values():
            registry.controller(spec)
    if controllers is not None:
        controllers = [registry.absolute(x) for x in controllers]
    if vehicle is not None and isinstance(d, dict):
        d = {**d, "vehicle": vehicle}
    c = d.get("campaign", {}) if isinstance(d, dict) else {}
    over = {k: v for k, v in (("runs", runs), ("controllers", controllers)) if v is not None}
    if over and isinstance(c, dict):
        d = {**d, "campaign": {**c, **over}}
    f = read(CampaignFile, d, names={f"campaign.{k}": f"--{k}" for k in over})
    ref = None if f.reference is None else dict(d["reference"])
    if ref is not None and ref.get("kind") == "file" and root is not None:
        ref["path"] = os.path.join(root, ref["path"])
    trajectory = None if ref is None else reference_of(ref, None)
    points = [] if ref is None else ref.get("points", [])
    if f.vary.reference is not None and f.vary.reference.perturb is not None and len(points) < 3:
        raise ConfigError("vary.reference.perturb: the waypoints have no interior point to perturb")
    dists = _dists(f.vary, d.get("vary", {}), points)
    cells = number(math.prod(len(x.values) for x in dists if x.kind == "grid"), "the grid's number of cells", 1,
                   MAX_RUNS, integer=True)
    n = f.campaign.runs if f.campaign.runs is not None else cells * f.campaign.repeats
    number(n, "runs (grid cells x repeats)", 1, MAX_RUNS, integer=True, why="runs.csv is assembled in memory")
    sim = f.sim.config()
    af = None if f.vehicle is None else _vehicle(f, dists, sim)
    if af is not None:
        sim = with_drag(sim, af, "drag" in f.sim.model_fields_set)
    reqs = build_requirements(d.get("requirements"))
    scen, seed = f.campaign.scenario, f.campaign.seed
    ctrls = _load_controllers(f.campaign.controllers, root, plugins)
    sim_raw = {k: v for k, v in dataclasses.asdict(sim).items() if k != "controller"}
    raw = {"campaign": {**c, "runs": n, "controllers": list(ctrls), "seed": seed, "scenario": scen},
           "sim": sim_raw, "vary": d.get("vary", {}), "requirements": reqs.as_dict()}
    if plugins:  # only with a controller from outside, so the digest of a campaign without one is unchanged
        raw["plugins"] = plugins
    mu0, r0 = f.ppf.mu0, f.ppf.r0
    if ref is not None:  # only when given, so the digest of a campaign without one is unchanged
        raw["reference"] = ref
    if af is not None:  # only when given, so the digest of a campaign without one is unchanged
        raw["vehicle"] = d["vehicle"]
    if f.wind is not None:  # only when given, so the digest of a campaign without one is unchanged
        raw["wind"] = d["wind"]
    if "ppf" in d:  # only when given, so the digest of a campaign without one is unchanged
        raw["ppf"] = {} if mu0 is None else {"mu0": "auto", "r0": r0} if mu0 == "auto" else {"mu0": list(mu0)}
    n_faults = len(f.vary.fault)
    if (f.wind is not None or f.vary.wind is not None) and not any(x.name.startswith("vehicle.d_lin") for x in dists):
        warn_windless((0.0, 0.0, 0.0) if af is None else af.d_lin)
    return CampaignSpec(name=f.campaign.name, scenario=scen, runs=n, seed=seed, controllers=tuple(ctrls), sim=sim,
                        dists=tuple(dists), n_faults=n_faults, requirements=reqs, raw=raw, mu0=mu0, r0=r0,
                        reference=ref, trajectory=trajectory, vehicle=af, wind=f.wind)


def load(path: str, runs: int | None = None, controllers: list[str] | None = None,
         vehicle: dict | None = None) -> CampaignSpec:
    return from_dict(read_toml(path), runs, controllers, os.path.dirname(os.path.abspath(path)), vehicle)


WORST = {"m0": max, "J0": min, "f_max": min, "tau": min, "d_lin": max, "k_drag": max}  # the end checked


def _vehicle(f, dists: list, sim: SimConfig):
    """The [vehicle]'s Airframe, once its worst sampled case (heaviest mass and payload, weakest motor,
    smallest inertia, largest drag over [vary.vehicle] and [vary.load]) passed ``Airframe.check``."""
    from quadftc_jax.model.scenarios import for_vehicle, get

    af = airframe(f.vehicle)
    L = for_vehicle(get(f.campaign.scenario), af.name).load
    by = {x.name: x for x in dists}
    heavy = max([float(L.rho0), float(L.rho_end)] + [by[k].support()[1] for k in ("load.rho0", "load.rho_end")
                                                     if k in by])
    worst = {}
    for k, pick in WORST.items():
        v = np.asarray(getattr(af, k), np.float64)
        for name, base in ((f"vehicle.{k}", 0.0), (f"vehicle.scale.{k}", 1.0)):
            if name in by:
                v = pick(by[name].support()) * (v if base else np.ones_like(v))
        worst[k] = float(v) if v.ndim == 0 else tuple(np.broadcast_to(v, (3,)).tolist())
    try:
        problems(dataclasses.replace(af, **worst), sim.dt, heavy)
    except ConfigError as e:
        varied = any(n.startswith(("vehicle.", "load.")) for n in by)
        raise ConfigError(f"{e}" + (" (the worst sampled case of [vary])" if varied else "")) from None
    params_of(af, sim.dt, float(L.rho0), heavy)  # its warnings
    return af


DEFAULT = os.path.join(os.path.dirname(__file__), "default.toml")  # ``quadftc campaign`` with no config
