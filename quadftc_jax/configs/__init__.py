"""The shipped configs (package data): run, campaign, tune and gains files, each found by its name.

Every command that takes a config file also takes a shipped config's name (``quadftc campaign faults_mc``);
``quadftc configs`` lists them and ``quadftc configs NAME`` prints one to copy and edit. No JAX import.
"""

from __future__ import annotations

import os
import tomllib
from importlib import resources

from quadftc_jax.formats.limits import ConfigError

TUNE_TABLES = {"train", "validation", "heldout", "objective", "optimizer", "gradient_free"}
GAINS_GROUPS = {"nftsm", "asmc", "se3", "ppf", "observer", "tsekf"}  # a file of only these tables is a gains file


def names() -> list[str]:
    """The shipped configs' names (file stems), sorted."""
    return sorted(f.name[: -len(".toml")] for f in resources.files(__name__).iterdir() if f.name.endswith(".toml"))


def _unknown(arg: str, what: str) -> ConfigError:
    return ConfigError(f"{arg}: {what}; shipped: {', '.join(names())} (`quadftc configs` describes them)")


def path(name: str) -> str:
    """The file of shipped config ``name`` (with or without ".toml")."""
    stem = name.removesuffix(".toml")
    if stem not in names():
        raise _unknown(name, "not a shipped config")
    return str(resources.files(__name__) / f"{stem}.toml")


def resolve(arg: str) -> str:
    """``arg`` itself where it is an existing path (a folder too: its reader names it), else the shipped
    config of that name; a ConfigError listing the shipped names where it is neither."""
    if os.path.exists(arg):
        return arg
    if os.path.basename(arg) != arg or arg.removesuffix(".toml") not in names():
        raise _unknown(arg, "No such file or directory, nor a shipped config")
    return path(arg)


def kind(file: str) -> str:
    """"tune" (a file with tune tables), "campaign" (a [campaign] table), "gains" (only gains groups: a
    ``--gains`` file) or "run" (a `quadftc simulate` config)."""
    with open(file, "rb") as f:
        d = tomllib.load(f)
    if d and set(d) <= GAINS_GROUPS:
        return "gains"
    return "tune" if TUNE_TABLES & set(d) else "campaign" if "campaign" in d else "run"


def header(file: str) -> str:
    """The first line of the file's header comment ("" without one)."""
    with open(file, encoding="utf-8") as f:
        first = f.readline()
    return first.lstrip("#").strip() if first.startswith("#") else ""


def table() -> list[tuple[str, str, str]]:
    """(name, kind, first header line) of every shipped config."""
    return [(n, kind(path(n)), header(path(n))) for n in names()]


def shown(file: str) -> str:
    """How a command names the config ``file`` in what it writes: a shipped config by its name, another file
    as given (no machine path for a shipped one)."""
    stem = os.path.basename(file).removesuffix(".toml")
    try:
        same = stem in names() and os.path.samefile(file, path(stem))
    except OSError:
        same = False
    return stem if same else file
