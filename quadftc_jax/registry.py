"""The controllers and estimators the closed loop can fly, by name, from the package or from outside it.

Each built-in name maps to ``"module:attribute"``, the ``interface.Controller`` / ``interface.Estimator``
that declares it; the module is imported on first use, so this file imports nothing heavy (``quadftc --help``
reads the names without starting JAX). A controller from outside the package is named by a spec:

- ``"mypkg.pid:PID"``: an importable module and the attribute holding the declaration;
- ``"./pid.py:PID"`` (any path ending in ``.py``): a file, imported under a private module name;
- a name an installed package publishes in the entry-point group ``quadftc.controllers``
  (``quadftc.estimators`` for estimators).

``controller(spec)`` resolves and caches it and registers it under the declaration's own ``name`` (so
that ``controller("pid")``, a ``SimConfig(controller="pid")`` and the results use that name from then on);
every failure is a ``PluginError`` (a ValueError) naming the controller, its source and the stage that failed.
A file spec in a config file is relative to that file's folder (``relative_to``).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import os
import sys

CONTROLLERS = {
    "anftsmc": "quadftc_jax.control.anftsmc:ANFTSMC",  # the paper's adaptive NFTSM FTC (eqs 21-37)
    "asmc": "quadftc_jax.control.asmc:ASMC",  # conventional adaptive SMC baseline [D9]
    "se3": "quadftc_jax.control.se3:SE3",  # geometric tracking on SE(3), Lee, Leok, McClamroch 2010
}
ESTIMATORS = {
    "rbf": "quadftc_jax.estimation.rbf_observer:RBF",  # RBFNN fault observer (eqs 10-14), continuous
    "tsekf": "quadftc_jax.estimation.tsekf:TSEKF",  # two-stage EKF of sigma, discrete (step rate)
    "none": "quadftc_jax.interface:NO_ESTIMATOR",  # sigma-hat = 1, d-hat = 0
}
SCENARIO_NAMES = ("paper", "fdi", "track", "nofault", "paper-motor4")  # the keys of scenarios.SCENARIOS
CONTROLLER_NAMES = tuple(CONTROLLERS)
ESTIMATOR_NAMES = tuple(ESTIMATORS)
GROUPS = {"controller": "quadftc.controllers", "estimator": "quadftc.estimators"}
_TABLES = {"controller": CONTROLLERS, "estimator": ESTIMATORS}
_LOADED: dict[str, dict[str, tuple[str, object]]] = {"controller": {}, "estimator": {}}  # name -> (source, decl)


class PluginError(ValueError):
    """A controller or estimator that cannot be loaded or used: one line naming it, its source and the stage."""


def is_spec(name: str) -> bool:
    """Whether ``name`` names code outside the registry's tables ("module:attr" or "path.py:attr")."""
    return ":" in name


def _entry_point(what: str, name: str) -> str | None:
    eps = importlib.metadata.entry_points(group=GROUPS[what], name=name)
    return next(iter(eps)).value if eps else None


def _load(what: str, name: str, source: str):
    """The object ``source`` ("module:attr" or "path.py:attr") names; PluginError naming the stage."""
    where, _, attr = source.rpartition(":")
    if not where or not attr:
        raise PluginError(f"{what} {name!r} ({source}): expected 'module:attribute' or 'path.py:attribute'")
    try:
        if where.endswith(".py"):
            path = os.path.abspath(where)
            if not os.path.isfile(path):
                raise PluginError(f"{what} {name!r} ({source}), import: no file {where}")
            mod_name = f"_quadftc_plugin_{hashlib.sha256(path.encode()).hexdigest()[:16]}"
            module = sys.modules.get(mod_name)  # one file named two ways is one module (one declaration)
            if module is None:
                spec = importlib.util.spec_from_file_location(mod_name, path)
                module = importlib.util.module_from_spec(spec)
                sys.modules[mod_name] = module  # dataclasses and pickling look their module up here
                try:
                    spec.loader.exec_module(module)
                except BaseException:
                    del sys.modules[mod_name]
                    raise
        else:
            module = importlib.import_module(where)
    except PluginError:
        raise
    except Exception as e:  # a user's module may raise anything while it imports
        raise PluginError(f"{what} {name!r} ({source}), import: {type(e).__name__}: {e}") from e
    if not hasattr(module, attr):
        raise PluginError(f"{what} {name!r} ({source}), lookup: module {where!r} has no attribute {attr!r}")
    return getattr(module, attr)


def _check_type(what: str, name: str, source: str, obj):
    from quadftc_jax import interface

    want = interface.Controller if what == "controller" else interface.Estimator
    if not isinstance(obj, want):
        raise PluginError(f"{what} {name!r} ({source}), declaration: {type(obj).__name__} is not an "
                          f"interface.{want.__name__}")
    bad = [f for f, v in obj._asdict().items() if f in _CALLABLES[what] and v is not None and not callable(v)]
    if bad:
        raise PluginError(f"{what} {name!r} ({source}), declaration: {', '.join(bad)} must be callable")
    return obj


_CALLABLES = {"controller": ("init", "outer", "inner", "validate", "start_checks", "defaults"),
              "estimator": ("init", "read", "rhs", "update", "predict")}


def _register(what: str, name: str, source: str, obj):
    """Record a declaration loaded from outside under its own name; PluginError if the name is not a plain
    word or another declaration holds it."""
    own = obj.name
    if not (isinstance(own, str) and own.replace("_", "").replace("-", "").isalnum()):
        raise PluginError(f"{what} {name!r} ({source}), declaration: name = {own!r} must be a word of letters, "
                          "digits, '_' or '-' (it names result folders and columns)")
    table = _TABLES[what]
    if own in table and _get(what, own) is not obj:
        raise PluginError(f"{what} {name!r} ({source}), declaration: name {own!r} is the built-in {table[own]}'s; "
                          "give it another name")
    held = _LOADED[what].get(own)
    if held is not None and held[1] is not obj:
        raise PluginError(f"{what} {name!r} ({source}), declaration: name {own!r} is already {held[0]}'s; "
                          "give it another name")
    if own not in table:
        _LOADED[what][own] = (source, obj)
    return obj


def source_of(what: str, name: str) -> str:
    """Where ``name`` comes from: its "module:attr" (built-in or spec), the spec it was loaded from, or its
    entry point's value."""
    table = _TABLES[what]
    if name in table:
        return table[name]
    if name in _LOADED[what]:
        return _LOADED[what][name][0]
    if is_spec(name):
        return name
    ep = _entry_point(what, name)
    if ep is None:
        raise PluginError(f"unknown {what} {name!r}; known: {[*table, *_LOADED[what]]}, a 'module:attribute' or "
                          f"'path.py:attribute' spec, or an entry point of {GROUPS[what]!r}")
    return ep


@functools.cache
def _resolve(what: str, name: str) -> tuple[str, object]:
    """(source, declaration) of ``name``, imported and type-checked once per process."""
    source = source_of(what, name)
    obj = _load(what, name, source)
    return source, obj if source == _TABLES[what].get(name) else _check_type(what, name, source, obj)


def _get(what: str, name: str):
    """The declaration ``name`` names; one from outside answers to its own name from then on (registered again
    after a forget of the loaded table, as the tests do between files)."""
    held = _LOADED[what].get(name)
    if held is not None:
        return held[1]
    source, obj = _resolve(what, name)
    return obj if source == _TABLES[what].get(name) else _register(what, name, source, obj)


def controller(name: str):
    """The ``interface.Controller`` registered as ``name`` (or named by a spec); PluginError otherwise."""
    return _get("controller", name)


def estimator(name: str):
    """The ``interface.Estimator`` registered as ``name`` (or named by a spec); PluginError otherwise."""
    return _get("estimator", name)


def relative_to(spec: str, folder: str) -> str:
    """A file spec ("pid.py:PID") with a relative path taken relative to ``folder`` (a config file's);
    names and module specs unchanged."""
    where, _, attr = spec.rpartition(":")
    if not where.endswith(".py") or os.path.isabs(where) or not folder:
        return spec
    return f"{os.path.join(folder, where)}:{attr}"


def absolute(spec: str) -> str:
    """A file spec with its path made absolute (for a file written elsewhere, e.g. a counterexample);
    names and module specs unchanged."""
    where, _, attr = spec.rpartition(":")
    return f"{os.path.abspath(where)}:{attr}" if where.endswith(".py") else spec


def installed(what: str = "controller") -> dict[str, str]:
    """{name: source} of the built-ins, the installed packages' entry points and the declarations loaded
    in this process, of ``what``."""
    table = dict(_TABLES[what])
    for ep in importlib.metadata.entry_points(group=GROUPS[what]):
        table.setdefault(ep.name, ep.value)
    for name, (source, _) in _LOADED[what].items():
        table.setdefault(name, source)
    return table


def loaded(what: str = "controller") -> dict:
    """{name: declaration} of the ``what`` loaded from outside the package in this process."""
    return {name: obj for name, (_, obj) in _LOADED[what].items()}


@contextlib.contextmanager
def standing_in(name: str, decl):
    """Within the block, controller ``name`` (a name no declaration holds) resolves to ``decl``: the check
    flight's instrumented copy of a law (``loop.check``)."""
    if name in CONTROLLERS or name in _LOADED["controller"]:
        raise ValueError(f"standing_in: {name!r} is taken")
    _LOADED["controller"][name] = ("(check flight)", decl)
    try:
        yield
    finally:
        del _LOADED["controller"][name]


def source_of_or_none(name: str, what: str = "controller") -> str | None:
    """``source_of``, or None for a name nothing registers."""
    try:
        return source_of(what, name)
    except PluginError:
        return None
