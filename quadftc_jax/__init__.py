"""quadftc-jax: batched JAX simulator of a quadrotor with varying payload and actuator faults, flown
by the ANFTSMC fault-tolerant controller with an RBFNN fault observer (and the field's baselines).

Public API::

    import quadftc_jax as qf
    scen = qf.scenarios.paper()                       # or qf.scenarios.get("fdi"), or build one
    rec = qf.simulate(scen, qf.Params.paper(), qf.SimConfig(controller="anftsmc"), key=0)
    m = qf.run_metrics(rec, scen, qf.Params.paper().ppf, qf.SimConfig())
    xdot = qf.plant_derivative(x, u, m, J, sigma, d, qf.Vehicle.paper())

The layout (docs/architecture.md): ``model`` (the world: plant, faults, payload, scenarios, parameters),
``control`` and ``estimation`` (the laws), ``loop`` (the closed loop in time), ``verdicts`` (metrics,
requirements, claims, figures), ``formats`` (the files the commands read), ``campaign``, ``tune``,
``falsify`` and ``tools`` (the command line, the benchmark).

The names below (and every submodule, e.g. ``qf.loop``) are imported on first use, so that importing the
package (``quadftc --help``) does not start JAX. The modules' former top-level paths (``quadftc_jax.sim``,
``quadftc_jax.params``, ...) still import, with a DeprecationWarning, until the next minor release.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings
from typing import ClassVar

_WHERE = {
    "compute_metrics": (".verdicts.metrics", "compute"), "Metrics": (".verdicts.metrics", None),
    "run_metrics": (".verdicts.metrics", None), "to_jsonable": (".verdicts.metrics", None),
    "plant_derivative": (".model.dynamics", None), "Fault": (".model.faults", None),
    "Load": (".model.payload", None), "Reference": (".model.reference", None), "faults": (".model.faults", ""),
    "payload": (".model.payload", ""), "scenarios": (".model.scenarios", ""), "Scenario": (".model.scenarios", None),
    "Record": (".loop.sim", None), "State": (".loop.sim", None), "rollout": (".loop.sim", None),
    "rollout_batch": (".loop.sim", None), "simulate": (".loop.sim", None),
    **{n: (".model.params", None) for n in ("PPF", "Actuators", "ASMCGains", "NFTSMGains", "ObserverParams",
                                            "Params", "SE3Gains", "SimConfig", "TSEKFParams", "Vehicle")},
}

# former top-level module -> its subpackage (deprecated aliases, kept for one release)
MOVED = {
    **{m: "loop" for m in ("closed_loop", "sim", "digital", "start", "lanes", "single_run", "parallel",
                           "timing")},
    **{m: "model" for m in ("params", "scenarios")},
    **{m: "verdicts" for m in ("metrics", "requirements", "claims", "claims_seeds", "plots")},
    **{m: "formats" for m in ("config", "tables", "limits")},
    **{m: "tools" for m in ("cli", "bench")},
}

__all__ = [*_WHERE, "pytree", "registry"]  # noqa: PLE0604 (the lazy names, from _WHERE)


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports ``quadftc_jax.<old>`` as the module at its new path (the same module object), warning once."""

    specs: ClassVar[dict] = {}

    def find_spec(self, fullname, path=None, target=None):
        head, _, name = fullname.partition(".")
        if head != __name__ or name not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        old = spec.name.split(".", 1)[1]
        new = f"{__name__}.{MOVED[old]}.{old}"
        warnings.warn(f"{spec.name} moved to {new}; the old path goes in the next minor release",
                      DeprecationWarning, stacklevel=2)
        module = importlib.import_module(new)
        self.specs[spec.name] = module.__spec__
        return module

    def exec_module(self, module):
        """Nothing to run (the module ran under its new name); import set ``__spec__`` to the alias's: put
        back the module's own."""
        module.__spec__ = self.specs[module.__spec__.name]


if not any(isinstance(f, _Alias) for f in sys.meta_path):
    sys.meta_path.append(_Alias())


def __getattr__(name):
    if name in _WHERE:
        module, attr = _WHERE[name]
        mod = importlib.import_module(module, __name__)
        return mod if attr == "" else getattr(mod, attr or name)
    try:
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as e:
        if e.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
