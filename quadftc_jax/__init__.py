"""quadftc-jax: batched JAX simulator of a quadrotor with varying payload and actuator faults, flown
by the ANFTSMC fault-tolerant controller with an RBFNN fault observer (and an adaptive-SMC baseline).

Public API::

    import quadftc_jax as qf
    scen = qf.scenarios.paper()                       # or qf.scenarios.get("fdi"), or build one
    rec = qf.simulate(scen, qf.Params.paper(), qf.SimConfig(controller="anftsmc"), key=0)
    m = qf.run_metrics(rec, scen, qf.Params.paper().ppf, qf.SimConfig())
    xdot = qf.plant_derivative(x, u, m, J, sigma, d, qf.Vehicle.paper())
"""

from . import pytree, scenarios
from .metrics import Metrics, run_metrics, to_jsonable
from .metrics import compute as compute_metrics
from .model import faults, payload
from .model.dynamics import plant_derivative
from .model.faults import Fault
from .model.payload import Load
from .model.reference import Reference
from .params import PPF, Actuators, ASMCGains, NFTSMGains, ObserverParams, Params, SimConfig, TSEKFParams, Vehicle
from .scenarios import Scenario
from .sim import Record, State, rollout, simulate

__all__ = [
           "PPF",
           "ASMCGains",
           "Actuators",
           "Fault",
           "Load",
           "Metrics",
           "NFTSMGains",
           "ObserverParams",
           "Params",
           "Record",
           "Reference",
           "Scenario",
           "SimConfig",
           "State",
           "TSEKFParams",
           "Vehicle",
           "compute_metrics",
           "faults",
           "payload",
           "plant_derivative",
    "pytree",
           "rollout",
           "run_metrics",
           "scenarios",
           "simulate",
           "to_jsonable",
]
