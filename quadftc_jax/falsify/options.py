"""`quadftc falsify` settings: the campaign file's optional ``[falsify]`` table, then the flags.

The rest of the file is parsed by ``campaign.from_dict`` (the same reader and checks as ``quadftc
campaign``), so one file describes both a Monte-Carlo campaign and the search box of a falsification::

    [falsify]
    requirement = "tracking"     # the objective: that requirement's margin (default: the smallest)
    hold = { "fault0.kind" = "step" }   # fix quantities (discrete or continuous) instead of searching them
    budget = 512                 # simulated runs per method and controller
"""

from __future__ import annotations

import dataclasses
import os

from quadftc_jax.campaign.spec import CampaignSpec, from_dict
from quadftc_jax.falsify.names import METHODS
from quadftc_jax.formats.limits import ConfigError, number
from quadftc_jax.formats.schema.common import read
from quadftc_jax.formats.schema.falsify import FalsifyTable
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.model.params import SimConfig, validate_config

FLAG_OF = {"envelope_budget": "--budget", "envelope_method": "--method"}  # what --envelope's flags set


@dataclasses.dataclass(frozen=True)
class Options:
    """Search settings (units in brackets; the file's keys, bounds and defaults: ``FalsifyTable``)."""

    methods: tuple[str, ...]
    budget: int  # simulated runs (of the campaign's horizon) per method and controller
    starts: int  # K: gradient starts flown together
    seed: int  # search RNG and disturbance draws (jax.random.key(seed))
    requirement: str | None  # objective: this requirement's margin; None: the smallest margin
    hold: dict  # {quantity: value} held instead of searched
    chunk: int  # runs per compiled forward batch (random, CMA-ES)
    lr: float  # Adam step in the unit box
    temp: float  # soft-min temperature of the smooth margins
    sign: str  # surrogate sign: tanh | sqrt
    eps_scale: float  # surrogate boundary layer: eps times this
    pow_eps: float  # surrogate smooth powers
    onset: float  # [s] surrogate: step faults as ramps of this length
    dt: float  # [s] surrogate RK4 step (0: the campaign's)
    remat: str  # surrogate checkpointing: none | step | block
    rk4: str  # surrogate RK4 stages: scan | unrolled (SimConfig.rk4)
    screen: float  # gradient: share of the budget spent on uniform points before the descents start
    grad_cost: float  # runs charged per gradient run (0: the measured gradient / forward time ratio)
    patience: int  # gradient: restart a start after this many steps without a better exact margin
    sigma0: float  # CMA-ES initial step in the unit box
    population: int  # CMA-ES population (0: max(the library's default, chunk))
    top_k: int  # distinct failures written as configs
    dedup: float  # two failures of one arm are distinct if their RMS distance in the unit box is >= this
    levels: int  # envelope: bisection steps on severity
    envelope_budget: int  # envelope: runs of the inner search at each severity level
    envelope_method: str  # envelope: inner search method
    verify: bool  # re-fly each counterexample with `quadftc simulate`'s path and record its margin

    def as_dict(self) -> dict:
        return dataclasses.asdict(self) | {"methods": list(self.methods), "hold": dict(self.hold)}


DEFAULTS = FalsifyTable().model_dump()


def parse(table: dict, spec: CampaignSpec, flags: dict | None = None) -> Options:
    """Options from a ``[falsify]`` table with ``flags`` ({key: value}, None = not given) on top."""
    flags = {k: v for k, v in (flags or {}).items() if v is not None}
    named = {f"falsify.{k}": FLAG_OF.get(k, f"--{k}") for k in flags}
    o = read(FalsifyTable, {**table, **flags} if isinstance(table, dict) else table, "falsify", named)
    where = lambda k: named.get(f"falsify.{k}", f"falsify.{k}")
    if o.requirement is not None and o.requirement not in spec.requirements.names:
        raise ConfigError(f"{where('requirement')} = {o.requirement!r}; expected an enabled requirement: "
                          f"{list(spec.requirements.names)}")
    number(o.onset, where("onset"), 0.0, spec.sim.horizon, why="s, at most sim.horizon")
    opts = Options(**{**o.model_dump(exclude={"method"}), "methods": METHODS if o.method == "all" else (o.method,),
                      "seed": spec.seed if o.seed is None else o.seed})
    surrogate_config(spec, opts, spec.sim.controller)  # refuses a surrogate step that cannot divide the run
    return opts


def surrogate_config(spec: CampaignSpec, opts: Options, controller: str) -> SimConfig:
    """The gradient's config: the campaign's with the surrogate's sign, powers, checkpointing and step
    (its log_every rescaled to keep the campaign's sample spacing)."""
    cfg = dataclasses.replace(spec.sim, controller=controller, sign=opts.sign, pow_eps=opts.pow_eps,
                              remat=opts.remat, rk4=opts.rk4)
    if opts.dt and opts.dt != spec.sim.dt:
        every = spec.sim.log_every * spec.sim.dt / opts.dt
        if abs(every - round(every)) > 1e-9 or round(every) < 1:
            raise ConfigError(f"falsify.dt = {opts.dt}: the campaign's sample spacing sim.log_every x sim.dt = "
                              f"{spec.sim.log_every * spec.sim.dt:g} s must be a whole number of surrogate steps")
        cfg = dataclasses.replace(cfg, dt=opts.dt, log_every=round(every))
        try:
            validate_config(cfg)
        except ValueError as e:
            raise ConfigError(f"falsify.dt = {opts.dt}: {e}") from e
    return cfg


def load(path: str, controller: str | None = None, flags: dict | None = None,
         vehicle: dict | None = None) -> tuple[CampaignSpec, Options, dict]:
    """(spec, options, the file's parsed table) of a campaign file; ``controller`` (--controller)
    replaces the file's controllers, ``vehicle`` (--vehicle) its [vehicle] table."""
    d = read_toml(path)
    if isinstance(d.get("vary"), dict) and "control_rate" in d["vary"]:
        raise ConfigError("vary.control_rate: quadftc falsify searches one compiled program; set sim.control_rate "
                          "for a single rate")
    spec = from_dict(d, controllers=[controller] if controller else None, root=os.path.dirname(os.path.abspath(path)),
                     vehicle=vehicle)
    return spec, parse(d.get("falsify", {}), spec, flags), d
