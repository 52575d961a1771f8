"""Bounds on user inputs, and the check that numbers from flags and config files go through.

Each bound sits where something would break (memory, the PRNG, the sampler), with a comment saying what.
"""

from __future__ import annotations

import math
import numbers
import os

MAX_HORIZON = 3600.0  # [s] one hour of flight; longer runs are refused rather than left to exhaust memory
MAX_STEPS = 10_000_000  # RK4 steps of one run (horizon / dt): its log is held in memory (~3 GB at log_every 1)
SEED_MAX = 2**32 - 1  # jax.random.key keeps 32 bits of an int seed: 2**32 and -1 would repeat 0 and 2**32 - 1
VECTOR = 16  # runs: a compiled batch is a whole number of 16-run vectors (campaign.execute.flown_batch)
CAMPAIGN_SEED_MAX = 2**31 - 1  # the campaign sampler's jitted key takes the seed as an int32
MAX_RUNS = 1_000_000  # runs of a campaign: runs.csv is assembled in memory (a few kB a row, GBs at this bound)
MAX_TUNE_RUNS = 10_000  # scenarios of a tuning set (built one by one, then vmapped in one batch)
MAX_REPEATS = 100  # bench: timed calls per configuration
MAX_BATCH = 1 << 20  # bench: runs per batch (1,048,576: the GPU run of benchmarks/gpu_bench.sh)
MAX_SEEDS = 256  # reproduce --seeds: every seed keeps both controllers' full 25 s logs, about 30 MB per seed
LOG_LIMIT = 8 << 30  # bytes of logged samples one campaign chunk (or the saved trajectories) may hold per device


class ConfigError(ValueError):
    """A malformed input: a flag, a config file, a results folder (``quadftc`` exits 2 naming it)."""


def number(v, where: str, lo: float = -math.inf, hi: float = math.inf, *, integer: bool = False,
           lo_open: bool = False, why: str = ""):
    """``v`` if it is a finite number (an int if ``integer``; never a bool) in [lo, hi] (lo excluded if
    ``lo_open``), else ConfigError naming ``where`` and the bound (``why``: what the bound protects)."""
    ok = isinstance(v, numbers.Integral if integer else numbers.Real) and not isinstance(v, bool)
    if ok and not isinstance(v, numbers.Integral):  # (an int of any size is finite)
        ok = math.isfinite(v)
    if ok:
        ok = (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        r = repr(v) if len(repr(v)) <= 40 else repr(v)[:37] + "..."
        raise ConfigError(f"{where} = {r}; must be {'an integer' if integer else 'a finite number'}"
                          + _span(lo, hi, lo_open) + (f" ({why})" if why else ""))
    return v


def _span(lo, hi, lo_open: bool, hi_open: bool = False) -> str:
    fmt = lambda x: f"{x:g}" if isinstance(x, float) else str(x)
    if lo == -math.inf and hi == math.inf:
        return ""
    if hi == math.inf:
        return f" {'>' if lo_open else '>='} {fmt(lo)}"
    if lo == -math.inf:
        return f" {'<' if hi_open else '<='} {fmt(hi)}"
    return f" in {'(' if lo_open else '['}{fmt(lo)}, {fmt(hi)}{')' if hi_open else ']'}"


def check_out(path: str, flag: str = "--out") -> None:
    """Refuse an output folder that exists as a file, or cannot be created or written (nothing is created
    here: the command creates it once its inputs are checked)."""
    if not path:
        raise ConfigError(f"{flag} is empty: give a folder")
    head = os.path.abspath(path)
    while not os.path.exists(head):  # the nearest existing ancestor is where the folder would be created
        head = os.path.dirname(head)
    if not os.path.isdir(head):
        raise ConfigError(f"{flag} {path}: {head} is a file, not a folder" if head == os.path.abspath(path) else
                          f"{flag} {path}: cannot be created, {head} is a file")
    if not os.access(head, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path}: " + ("not writable" if head == os.path.abspath(path) else
                                                f"cannot be created, {head} is not writable"))
