"""The run file (``quadftc simulate``): a named scenario plus overrides, ``[sim]`` and ``[gains]``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from quadftc_jax.formats.limits import SEED_MAX, VECTOR
from quadftc_jax.formats.schema.common import Real, Table
from quadftc_jax.formats.schema.gains import RunGains, vec
from quadftc_jax.formats.schema.reference import ReferenceTable
from quadftc_jax.formats.schema.requirements import RequirementsTable
from quadftc_jax.formats.schema.sim import SimTable
from quadftc_jax.formats.schema.vehicle import VehicleTable
from quadftc_jax.formats.schema.wind import WindTable
from quadftc_jax.model.faults import CHANNELS
from quadftc_jax.model.payload import FAMILIES
from quadftc_jax.model.scenarios import SCENARIOS

MOTORS = ("motor1", "motor2", "motor3", "motor4")  # [[fault]] channel names of the motor layer (eq 1)
FAULT_KEYS = {"step": ("severity", "t0"), "sine": ("severity", "t0", "amp", "omega"),
              "ramp": ("severity", "t0", "duration")}


class LoadTable(Table):
    """The payload curve (model/payload.py) replacing the scenario's."""

    family: Literal[tuple(FAMILIES)] = Field("exp", description="curve family")
    rho0: Real = Field(2.0, description="[kg] initial payload")
    t0: Real = Field(5.0, description="[s] start of the change")
    rate: Real = Field(0.4, description="[1/s] rate of the change")
    rho_end: Real = Field(0.0, description="[kg] final payload")


class FaultTable(Table):
    """One ``[[fault]]``: loss of effectiveness on a channel (one fault per channel)."""

    channel: Literal[CHANNELS + MOTORS] = Field(description="faulted channel (motorN: sim.actuators = \"motors\")")
    kind: Literal[tuple(FAULT_KEYS)] = Field("step", description="time course")
    severity: Real | None = Field(None, description="[1] lost effectiveness (required)")
    t0: Real | None = Field(None, description="[s] onset (required)")
    amp: Real | None = Field(None, description="[1] sine: amplitude (required by a sine)")
    omega: Real | None = Field(None, description="[rad/s] sine: frequency (required by a sine)")
    phase: Real = Field(0.0, description="[rad] sine: phase")
    duration: Real | None = Field(None, description="[s] ramp: rise time (required by a ramp)")

    @model_validator(mode="after")
    def _kind_has_its_keys(self):
        for k in FAULT_KEYS[self.kind]:
            if getattr(self, k) is None:
                raise ValueError(f".{k} is required")
        return self


GROUPS = ("vehicle", "ppf", "nftsm", "asmc", "se3", "observer", "tsekf", "actuators")  # Params groups a layout
#                                                                                          may give per run


class LayoutTable(Table):
    """Fly the run as lane 0 of a campaign's batched program (what a falsify counterexample records): its
    numbers, metrics and margins are then bit for bit those of the same run in the campaign or the search."""

    lanes: int = Field(VECTOR, ge=VECTOR, le=4096, multiple_of=VECTOR,
                       description=f"runs in the batch it flies in (a multiple of {VECTOR})")
    varied: list[Literal[GROUPS]] = Field([], description="the Params groups given per run (the others shared)")


class RunFile(Table):
    """One run: the base scenario, what replaces its parts, the static config and gains."""

    scenario: Literal[tuple(SCENARIOS)] = Field("paper", description="base scenario")
    controller: str | None = Field(None, description="controller flown (default: sim's anftsmc)")
    seed: int = Field(0, ge=0, le=SEED_MAX, description="the run's PRNG seed (32 bits)")
    noise: Real | None = Field(None, description="bound of the uniform disturbance on every channel")
    v0: vec(3, scalar=False) | None = Field(None, description="[m/s] initial velocity")
    p0: vec(3, scalar=False) | None = Field(None, description="[m] initial position")
    sensor_noise: vec(12) | None = Field(None, description="std of the measured P, V, Theta, Omega")
    reference: ReferenceTable | None = Field(None, description="the trajectory flown (default: the scenario's helix)")
    sim: SimTable = SimTable()
    load: LoadTable | None = None
    fault: list[FaultTable] = Field([], description="faults replacing the scenario's")
    wind: WindTable | None = Field(None, description="steady wind, turbulence and gust (default: calm air)")
    vehicle: VehicleTable | None = Field(None, description="the airframe (default: the paper's)")
    gains: RunGains = RunGains()
    requirements: RequirementsTable = Field(RequirementsTable(), description="the requirements of the run's verdict "
                                                                             "(over the defaults)")
    layout: LayoutTable | None = Field(None, description="fly it in a campaign's batched layout (default: the "
                                                         "single-run program)")

    @model_validator(mode="after")
    def _one_fault_per_channel(self):
        seen = set()
        for n, f in enumerate(self.fault):
            if f.channel in seen:
                raise ValueError(f"fault[{n}].channel = {f.channel!r} has a fault already (one fault per channel)")
            seen.add(f.channel)
        return self
