"""The tune file (``quadftc tune``): a campaign's scenario distribution plus the tuner's tables.

``[campaign]`` (name, scenario, seed), ``[sim]``, ``[vary]``, ``[ppf]`` and ``[requirements]`` are the
campaign file's; the training, validation and held-out sets are that campaign under three seeds. Rules tied
to the mission's horizon (train.horizon, the curriculum, objective.track_from) are the reader's
(``tune.tconfig``), which knows the campaign.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, Field, create_model, model_validator

from quadftc_jax.formats.limits import MAX_HORIZON, MAX_RUNS, MAX_TUNE_RUNS, SEED_MAX
from quadftc_jax.formats.schema.campaign import CampaignSim, PPFTable, ScenarioVary, VaryVehicle
from quadftc_jax.formats.schema.common import Real, Table
from quadftc_jax.formats.schema.reference import ReferenceTable
from quadftc_jax.formats.schema.requirements import RequirementsTable
from quadftc_jax.formats.schema.vehicle import VehicleTable
from quadftc_jax.formats.schema.wind import WindTable
from quadftc_jax.model.params import RK4S, SIGNS
from quadftc_jax.model.scenarios import SCENARIOS
from quadftc_jax.tune.objective import AGGREGATES, TERMS

METHODS = ("cmaes", "tpe")
PROOF_GAINS = ("gradient", "best")  # heldout.gains: which gain set gains.toml holds and the proof flies
DEFAULT_WEIGHTS = {"pos": 1.0, "att": 1.0, "effort": 0.05, "chatter": 0.05, "ppf": 1.0, "crash": 10.0,
                   "margin": 1.0}


class TuneCampaign(Table):
    """The scenario distribution's name, base scenario and training seed (the runs and controller are the
    tuner's)."""

    name: str = Field("campaign", min_length=1, description="the campaign's name")
    scenario: Literal[tuple(SCENARIOS)] = Field("paper", description="base scenario")
    seed: int = Field(0, ge=0, le=SEED_MAX, description="seed of the training set")


class TrainTable(Table):
    """The gradient's training set and surrogate."""

    n: int = Field(16, ge=1, le=MAX_TUNE_RUNS, description="training runs per gradient")
    horizon: Real = Field(0.0, ge=0.0, le=MAX_HORIZON, description="[s] training horizon, at most sim.horizon "
                                                                   "(0: sim.horizon)")
    curriculum: list[Real] = Field([], description="[s] ascending shorter horizons trained first")
    sign: Literal[tuple(s for s in SIGNS if s != "exact")] = Field("tanh", description="smooth surrogate sign")
    pow_eps: Real = Field(1e-4, ge=0.0, description="smooth powers' layer")
    remat: Literal["none", "step", "block"] = Field("block", description="jax.checkpoint of the gradient")
    rk4: Literal[RK4S] = Field("scan", description="RK4 stages (sim.rk4)")
    eps_start: Real = Field(3.0, ge=1.0, description="the sign's eps starts at this times the deployed one")
    anneal_frac: Real = Field(0.5, ge=0.0, le=1.0, description="share of the steps over which eps anneals")
    eval_every: int = Field(5, ge=1, description="steps between validations")
    chunk: int = Field(16, ge=1, le=MAX_TUNE_RUNS, description="runs per compiled gradient batch")
    starts: int = Field(1, ge=1, le=1024, description="gain sets descended together (--starts)")
    start_spread: Real = Field(0.15, ge=0.0, le=1.0, description="spread of the other starts around the initial "
                                                                 "gains (without screen)")
    screen: int = Field(0, ge=0, le=4096, description="gain sets flown first to choose the starts (0: none)")


class ValidationTable(Table):
    """The validation set (the best iterate's judge)."""

    n: int = Field(16, ge=1, le=MAX_TUNE_RUNS, description="validation runs")
    seed: int = Field(1, ge=0, le=SEED_MAX, description="seed of the validation set")


class TuneVary(ScenarioVary):
    """The tune file's scenario distribution: a campaign's [vary] without gains and control rate."""

    vehicle: VaryVehicle | None = None


class HeldoutTable(Table):
    """The held-out proof campaign."""

    runs: int = Field(512, ge=1, le=MAX_RUNS, description="held-out runs")
    seed: int = Field(2, ge=0, le=SEED_MAX, description="seed of the held-out set")
    chunk: int = Field(0, ge=0, le=MAX_RUNS, description="campaign chunk (0: the campaign's default)")
    vary: TuneVary | None = Field(None, description="the held-out set's own [vary] (default: [vary])")
    gains: Literal[PROOF_GAINS] = Field("gradient", description="gains.toml holds the gradient's best iterate, or "
                                                                "the lowest validation cost of it and the baselines")

    @model_validator(mode="after")
    def _chunk(self):
        if self.chunk == 1:
            raise ValueError(".chunk = 1; a campaign chunk holds at least 2 runs (0 = the default)")
        return self


Weights = create_model("Weights", __base__=Table, __doc__="Weights of the cost's terms (>= 0).",
                       **{t: (Real, Field(DEFAULT_WEIGHTS[t], ge=0.0, description=f"weight of the {t} term"))
                          for t in TERMS})


class ObjectiveTable(Table):
    """The training cost."""

    weights: Weights = Weights()
    time_power: Real = Field(0.0, ge=0.0, description="tracking terms weighted by t^time_power")
    ppf_start: Real = Field(0.8, ge=0.0, lt=1.0, description="PPF ratio from which the ppf term counts")
    aggregate: Literal[AGGREGATES] = Field("mean", description="over runs: mean or cvar")
    cvar_frac: Real = Field(0.25, gt=0.0, le=1.0, description="cvar: share of the worst runs")
    margin_goal: Real = Field(0.5, ge=0.0, le=1.0, description="smallest margin the margin term aims at")
    margin_temp: Real = Field(0.02, gt=0.0, le=1.0, description="the soft-min temperature")
    track_from: Real = Field(0.0, ge=0.0, description="[s] tracking terms from this time (before the shortest "
                                                      "training horizon)")


class OptimizerTable(Table):
    """The gradient's optimiser (optax)."""

    name: str = Field("adam", description="an optax optimiser (adam, adamw, sgd, lion, ...)")
    learning_rate: Real = Field(0.05, gt=0.0, description="peak learning rate")
    schedule: str = Field("cosine", description="constant, cosine, exponential or warmup_cosine")
    clip_norm: Real = Field(1.0, ge=0.0, description="global-norm clip (0: none)")
    steps: int = Field(20, ge=1, le=MAX_TUNE_RUNS, description="gradient steps")
    checkpoint_every: int = Field(5, ge=0, description="steps between checkpoints (0: none)")


def _distinct(v: list) -> list:
    if len(set(v)) != len(v):
        raise ValueError("names must be distinct")
    return v


def _bounds(v):
    if not (isinstance(v, list) and len(v) == 2):
        raise ValueError("must be [low, high] (numbers or per-channel lists)")
    for x in v:
        arr = np.asarray(x, dtype=object)
        if not all(isinstance(a, (int, float)) and not isinstance(a, bool) and np.isfinite(a) for a in arr.ravel()):
            raise ValueError("must be [low, high] (numbers or per-channel lists, finite)")
    return v


class TuneGains(Table):
    """The tuned controller and its gains."""

    controller: str = Field("anftsmc", min_length=1, description="the tuned controller (quadftc controllers): a name "
                                                                 "or a spec 'mypkg.pid:PID' / 'path.py:PID' "
                                                                 "(--controller)")
    free: Annotated[list[str], AfterValidator(_distinct)] | None = Field(
        None, min_length=1, description="the gains tuned (the others stay at their initial values; default: every "
                                        "field the controller declares tunable)")
    bounds: dict[str, Annotated[Any, AfterValidator(_bounds)]] = Field(
        {}, description="{gain = [low, high]} of free gains (default: the controller's declared box)")
    initial: dict[str, Any] = Field({}, description="the initial gains, as a gains file's table of the controller's "
                                                    "group (default: the controller's for the vehicle)")

    @model_validator(mode="after")
    def _bounds_of_free(self):
        extra = sorted(set(self.bounds) - set(self.free)) if self.free is not None else []
        if extra:
            raise ValueError(f".bounds: only free gains can have bounds; got {extra}")
        return self


def _rate(v):
    if v != "measured" and not (isinstance(v, (int, float)) and not isinstance(v, bool) and 1 <= v <= MAX_TUNE_RUNS):
        raise ValueError(f'expected "measured" or a number in [1, {MAX_TUNE_RUNS}]')
    return v


class GradientFreeTable(Table):
    """The gradient-free baselines flown at the same measured budget."""

    methods: Annotated[list[Literal[METHODS]], AfterValidator(_distinct)] = Field(
        list(METHODS), description="baselines ([] for none)")
    seed: int = Field(0, ge=0, le=SEED_MAX, description="the baselines' seed")
    runs_per_gradient: Annotated[Any, AfterValidator(_rate)] = Field(
        "measured", description='runs charged per gradient: "measured" (its gradient / forward time ratio) or a '
                                'number')
    cmaes_sigma: Real = Field(0.2, gt=0.0, le=1.0, description="CMA-ES initial step in box units")
    cmaes_popsize: int = Field(0, ge=0, le=4096, description="CMA-ES population (0: its default; not 1)")

    @model_validator(mode="after")
    def _popsize(self):
        if self.cmaes_popsize == 1:
            raise ValueError(".cmaes_popsize = 1; CMA-ES needs at least 2 (0 = its default)")
        return self


def anneal_steps(anneal_frac: float, steps: int) -> int:
    """Steps over which the sign's eps goes from eps_start x the deployed eps to the deployed one."""
    return round(anneal_frac * steps)


class TuneFile(Table):
    """A tuning run: the scenario distribution, the sets, the cost, the optimiser and the baselines."""

    campaign: TuneCampaign = TuneCampaign()
    sim: CampaignSim = CampaignSim()
    vary: TuneVary = Field(TuneVary(), description="the scenario distribution (a campaign's [vary]; the "
                                                           "tuned gains and one control rate are the tuner's)")
    ppf: PPFTable = PPFTable()
    wind: WindTable | None = Field(None, description="steady wind, turbulence and gust of every run (default: calm)")
    vehicle: VehicleTable | None = Field(None, description="the airframe (default: the paper's)")
    reference: ReferenceTable | None = Field(None, description="the trajectory flown (default: the scenario's helix)")
    requirements: RequirementsTable = RequirementsTable()
    gains: TuneGains = TuneGains()
    train: TrainTable = TrainTable()
    validation: ValidationTable = ValidationTable()
    heldout: HeldoutTable = HeldoutTable()
    objective: ObjectiveTable = ObjectiveTable()
    optimizer: OptimizerTable = OptimizerTable()
    gradient_free: GradientFreeTable = GradientFreeTable()

    @model_validator(mode="before")
    @classmethod
    def _sections(cls, d):
        if not isinstance(d, dict):
            return d
        unknown = sorted(set(d) - set(cls.model_fields))
        if unknown:
            raise ValueError(f"unknown section(s) {unknown}; allowed: {sorted(cls.model_fields)}")
        for v in (d.get("vary"), (d.get("heldout") or {}).get("vary") if isinstance(d.get("heldout"), dict) else None):
            if isinstance(v, dict) and "gains" in v:
                raise ValueError("vary.gains: the tuned gains cannot be varied; give the initial ones in "
                                 "[gains.initial]")
            if isinstance(v, dict) and "control_rate" in v:
                raise ValueError("vary.control_rate: the tuner flies one compiled program; set sim.control_rate for "
                                 "a single rate")
        return d

    @model_validator(mode="after")
    def _rules(self):
        seeds = (self.campaign.seed, self.validation.seed, self.heldout.seed)
        if len(set(seeds)) < 3:
            raise ValueError("campaign.seed, validation.seed and heldout.seed = {}, {}, {} must differ: the sets are "
                             "drawn apart by their seeds".format(*seeds))
        cur = self.train.curriculum
        if cur != sorted(cur):
            raise ValueError(f"train.curriculum = {cur!r} must be ascending (short horizons first)")
        t = self.train
        if t.screen and "start_spread" in t.model_fields_set:
            raise ValueError("train.start_spread applies only without train.screen (the screen chooses the starts)")
        if t.screen and t.screen + 1 < t.starts:
            raise ValueError(f"train.screen = {t.screen} gives fewer gain sets than train.starts = {t.starts} (the "
                             "screen flies train.screen sets and the initial gains)")
        if t.eps_start == 1 and "anneal_frac" in t.model_fields_set:
            raise ValueError("train.anneal_frac has no effect with train.eps_start = 1 (eps is the deployed one "
                             "throughout): remove it or start eps above 1")
        if (t.eps_start != 1 and "eps_start" in t.model_fields_set
                and anneal_steps(t.anneal_frac, self.optimizer.steps) == 0):
            raise ValueError(f"train.eps_start = {t.eps_start!r} has no effect: train.anneal_frac x optimizer.steps "
                             "rounds to 0 annealing steps (eps is the deployed one throughout)")
        if self.heldout.gains == "best" and not self.gradient_free.methods:
            raise ValueError('heldout.gains = "best" picks among the gradient and gradient_free.methods, which is '
                             "empty: nothing to pick")
        return self


