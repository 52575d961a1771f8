"""Tune configs from TOML (the shipped ``tune_paper``), strictly checked: unknown keys and bad values are
refused with the field named (ConfigError).

The scenario distribution is a campaign file's (``[campaign]`` name, scenario and seed, ``[sim]``, ``[vary]``,
``[ppf]``, ``[requirements]``; ``campaign.spec``): the training, validation and held-out sets are that
campaign under three seeds (``campaign.seed``, ``validation.seed``, ``heldout.seed``; the held-out set may
use its own ``[heldout.vary]``), sampled by ``campaign.sampling``. ``sim.horizon`` is the mission's:
validation and the held-out proof campaign always fly it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os

import jax
import numpy as np

from quadftc_jax import registry
from quadftc_jax.campaign import spec as cspec
from quadftc_jax.formats.config import ConfigError, with_gains
from quadftc_jax.formats.limits import number
from quadftc_jax.formats.schema.common import read
from quadftc_jax.formats.schema.tune import DEFAULT_WEIGHTS, METHODS, PROOF_GAINS, TuneFile, anneal_steps
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.model.params import Params, group, validate_config, with_defaults
from quadftc_jax.model.params import with_gains as with_group
from quadftc_jax.tune.loop import make_optimizer
from quadftc_jax.tune.objective import TERMS, ObjectiveSpec
from quadftc_jax.tune.reparam import Space, gains_from_z, space_of

__all__ = ["DEFAULT_WEIGHTS", "METHODS", "PROOF_GAINS", "TuneConfig", "anneal_steps", "from_dict", "load"]


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    raw: dict  # the parsed TOML, as written (plus a --starts override), for the fingerprint and report
    train_spec: object  # campaign.spec.CampaignSpec of the training set (runs = train.n)
    val_spec: object  # the validation set (runs = validation.n, seed = validation.seed)
    heldout_spec: object  # the held-out proof campaign (runs = heldout.runs)
    params: Params  # the campaign's Params (the vehicle's) with [gains.initial]: the initial gains
    train: dict
    heldout: dict
    weights: tuple
    spec: ObjectiveSpec
    optimizer: dict
    free: tuple
    bounds: dict  # {free gain: (low, high)} as given or declared (``space_of`` checks and broadcasts them)
    gradient_free: dict
    space: Space  # the tuned controller, its gains group and fields
    dropped: tuple = ()  # the file's [gains] keys of another controller that --controller dropped

    @property
    def cfg(self):
        """The mission's SimConfig (deployed sign, full horizon), flying the tuned controller."""
        return dataclasses.replace(self.train_spec.sim, controller=self.space.controller)

    @property
    def base(self):
        """The initial gains (the tuned controller's gains group, host numpy, one run)."""
        return group(self.params, self.space.group)

    def fingerprint(self) -> str:
        """Hash of everything that determines the training iterates and their validation (the resume guard)."""
        keep = {k: v for k, v in self.raw.items() if k not in ("gradient_free", "heldout")}
        return hashlib.sha256(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


PASSED = ("requirements", "ppf", "wind", "vehicle", "reference")  # the campaign tables a tune file passes on


def _campaign(d: dict, seed: int, runs: int, vary: dict, where: str, root: str | None):
    """The campaign spec of one set: the config's distribution under ``seed`` with ``runs`` runs, flown by the
    tuned controller (``gains.controller``, a spec's path relative to ``root``)."""
    ctrl = (d.get("gains") or {}).get("controller", "anftsmc")
    table = {"campaign": {**d.get("campaign", {}), "seed": seed, "runs": runs, "controllers": [ctrl]},
             "sim": d.get("sim", {}), "vary": vary, **{k: d[k] for k in PASSED if k in d}}
    try:
        return cspec.from_dict(table, root=root)
    except ConfigError as e:
        raise ConfigError(str(e) if where == "vary" else f"heldout: {e}") from e


def _horizon(train, objective, sim) -> float:
    """The training horizon (0: the mission's), each curriculum stage and track_from checked against it."""
    number(train.horizon, "train.horizon", 0.0, sim.horizon, why="s, 0 = sim.horizon")
    h = float(train.horizon) or sim.horizon
    for x in train.curriculum:
        number(x, "train.curriculum", 0.0, h, lo_open=True, why="s, each at most train.horizon")
    for x in (*train.curriculum, h):
        try:
            validate_config(dataclasses.replace(sim, horizon=float(x)))
        except ValueError as e:
            raise ConfigError(f"train horizon {x} s: {e}") from e
    shortest = min([*train.curriculum, h])
    if objective.track_from >= shortest:
        raise ConfigError(f"objective.track_from = {objective.track_from!r} s must be before the shortest training "
                          f"horizon ({shortest:g} s): the tracking terms would average no sample")
    return h


def _space(f, d: dict, spec, root: str | None) -> tuple[Params, tuple, dict, Space]:
    """(initial Params, free gains, their bounds, Space) of the tuned controller: its declaration's tunable
    fields and default box (``Controller.tunable``) under [gains.free], [gains.bounds] and [gains.initial]."""
    decl = registry.controller(registry.relative_to(f.gains.controller, root or ""))
    where = f"gains.controller = {f.gains.controller!r}"
    initial = d.get("gains", {}).get("initial", {})
    params = with_defaults(spec.params(), [decl.name])
    fields = [x.name for x in dataclasses.fields(group(params, decl.gains))]
    unknown = sorted(set(initial) - set(fields))
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(f'gains.initial.{k}' for k in unknown)}; allowed: {fields} "
                          f"({decl.name}'s gains)")
    params = with_gains(params, {decl.gains: initial} if initial else {}, "gains.initial")
    declared = decl.tunable(params) if callable(decl.tunable) else dict(decl.tunable)
    if not declared:
        raise ConfigError(f"{where}: it declares no tunable gains (Controller.tunable); nothing to tune")
    given = f.gains.free if f.gains.free is not None else list(declared)
    unknown = [n for n in given if n not in declared]
    if unknown:
        raise ConfigError(f"gains.free: {unknown} not tunable gains of {decl.name!r}; tunable: {list(declared)}")
    free = tuple(n for n in declared if n in given)
    extra = sorted(set(f.gains.bounds) - set(free))
    if extra:
        raise ConfigError(f"gains.bounds: only free gains can have bounds; got {extra} (free: {list(free)})")
    bounds = {n: f.gains.bounds.get(n, declared[n]) for n in free}
    base = group(params, decl.gains)
    try:
        space, box = space_of(decl, base, free, bounds)
    except ValueError as e:
        raise ConfigError(f"gains: {e}") from e
    for side, z in (("low", 0.0), ("high", 1.0)):  # every gain at one end of its box: still valid gains?
        with jax.enable_x64(True):
            corner = gains_from_z(space, {n: np.full(np.shape(box[n][0]), z) for n in free}, base, box)
        try:
            decl.validate(with_group(params, decl.gains, jax.tree_util.tree_map(np.asarray, corner)))
        except ValueError as e:
            raise ConfigError(f"gains.bounds: the search box's {side} ends give gains {decl.name!r} refuses: {e}") \
                from None
    return params, free, bounds, space


def _file_controller(spec, root: str | None) -> str | None:
    """The name of the controller a tune file's ``gains.controller`` names, or None where it names none that
    loads (``--controller`` then replaces it)."""
    try:
        return registry.controller(registry.relative_to(spec, root or "")).name if isinstance(spec, str) else None
    except registry.PluginError:
        return None


def from_dict(d: dict, starts: int | None = None, controller: str | None = None,
              root: str | None = None) -> TuneConfig:
    """Check a parsed tune config (``formats.schema.tune.TuneFile``); ``starts`` overrides ``train.starts``
    (``--starts K``), ``controller`` the tuned controller (``--controller``: a name, or a spec whose path is
    relative to the working directory); ``root``: the folder the file's paths are relative to (its own)."""
    if starts is not None:
        number(starts, "--starts", 1, 1024, integer=True)
        if isinstance(d, dict) and isinstance(d.get("train", {}), dict):
            d = {**d, "train": {**(d.get("train") or {}), "starts": starts}}
    dropped = ()
    if controller is not None and isinstance(d, dict) and isinstance(d.get("gains", {}), dict):
        g = d.get("gains") or {}
        try:
            name = registry.controller(registry.absolute(controller)).name
        except registry.PluginError as e:
            raise ConfigError(f"--controller: {e}") from None
        if name != _file_controller(g.get("controller", "anftsmc"), root):  # the same one: the file as it is
            dropped = tuple(f"gains.{k}" for k in ("free", "bounds", "initial") if k in g)
            d = {**d, "gains": {**{k: v for k, v in g.items() if f"gains.{k}" not in dropped},
                                "controller": registry.absolute(controller)}}
    f = read(TuneFile, d, names={"heldout.vary.": "heldout: vary.", "gains.controller": "--controller"}
             if controller is not None else {"heldout.vary.": "heldout: vary."})
    try:  # the tuned controller loads before its campaigns are read
        registry.controller(registry.relative_to(f.gains.controller, root or ""))
    except registry.PluginError as e:
        raise ConfigError(f"{'--controller' if controller is not None else 'gains.controller'}: {e}") from None
    vary, held = d.get("vary", {}), d.get("heldout", {}).get("vary", {})
    train_spec = _campaign(d, f.campaign.seed, f.train.n, vary, "vary", root)
    val_spec = _campaign(d, f.validation.seed, f.validation.n, vary, "vary", root)
    heldout_spec = _campaign(d, f.heldout.seed, f.heldout.runs, held or vary, "heldout.vary", root)
    h = _horizon(f.train, f.objective, train_spec.sim)
    o, opt = f.objective, f.optimizer.model_dump()
    make_optimizer(opt["name"], opt["learning_rate"], opt["schedule"], opt["steps"], opt["clip_norm"])
    params, free, bounds, space = _space(f, d, train_spec, root)
    return TuneConfig(raw=d, train_spec=train_spec, val_spec=val_spec, heldout_spec=heldout_spec, params=params,
                      train={**f.train.model_dump(), "horizon": h},
                      heldout={**f.heldout.model_dump(), "vary": held},
                      weights=tuple(float(getattr(o.weights, k)) for k in TERMS),
                      spec=ObjectiveSpec(float(o.time_power), float(o.ppf_start), o.aggregate, float(o.cvar_frac),
                                         float(o.margin_goal), float(o.margin_temp), float(o.track_from)),
                      optimizer=opt, free=free, bounds=bounds, gradient_free=f.gradient_free.model_dump(),
                      space=space, dropped=dropped)


def load(path: str, starts: int | None = None, controller: str | None = None) -> TuneConfig:
    return from_dict(read_toml(path), starts, controller, os.path.dirname(os.path.abspath(path)))
