"""Lane group size of ``sim.rollout_batch`` (runs integrated side by side): machine-dependent.

The best size keeps one derivative evaluation's working set in the core's cache, so it depends on the
CPU. ``calibrate`` times the batched loop for a few sizes on one device; ``write_cache`` keeps the result
per machine (CPU model + jax/jaxlib versions) in ``$XDG_CACHE_HOME/quadftc/lanes.json`` (else
``~/.cache/quadftc/lanes.json``), where ``default_lanes`` (and so every campaign on that machine) reads
it. ``QUADFTC_LANES`` overrides both (0 = all runs of a batch together). The lane count does not change
the numbers: every run's arithmetic is the same (tests/test_lanes.py checks bit-identical Records).
"""

from __future__ import annotations

import json
import os
import statistics
import time

CANDIDATES = (64, 128, 256, 512, 1024)
CPU_FALLBACK = 128  # uncalibrated CPU: measured best on a 512 kB-L2 core
ENV = "QUADFTC_LANES"


def cache_path() -> str:
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(root, "quadftc", "lanes.json")


def machine_key() -> str:
    """What a calibration holds for: CPU model and jax / jaxlib versions."""
    import jax
    import jaxlib

    from .bench import cpu_model

    return f"{cpu_model()} | jax {jax.__version__} | jaxlib {jaxlib.__version__}"


def read_cache() -> dict:
    """{machine key: calibration} from the cache file ({} when absent or unreadable)."""
    try:
        with open(cache_path()) as f:
            data = json.load(f)
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def write_cache(result: dict) -> str:
    """Store a ``calibrate`` result under its machine key (other machines' entries kept). Returns the path."""
    path = cache_path()
    data = read_cache()
    data[result["machine"]] = result
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(tmp, path)
    return path


def from_env() -> int | None:
    """QUADFTC_LANES as an integer >= 0, None when unset; ValueError naming it otherwise."""
    raw = os.environ.get(ENV)
    if raw is None or raw.strip() == "":
        return None
    try:
        n = int(raw)
    except ValueError:
        n = -1
    if n < 0:
        raise ValueError(f"{ENV} = {raw!r}: must be an integer >= 0 (0 = all runs together)")
    return n


def default_lanes(backend: str) -> int:
    """QUADFTC_LANES if set; else on CPU this machine's calibrated best (``CPU_FALLBACK`` when not
    calibrated); elsewhere 0 (all runs at once)."""
    env = from_env()
    if env is not None:
        return env
    if backend != "cpu":
        return 0
    best = read_cache().get(machine_key(), {}).get("best")
    return best if isinstance(best, int) and best >= 0 else CPU_FALLBACK


def calibrate(candidates=CANDIDATES, batch: int = 2048, steps: int = 200, repeats: int = 3,
              controller: str = "anftsmc") -> dict:
    """Time ``rollout_batch`` (``controller``, default ANFTSMC + RBF observer; float32, shared paper gains,
    in_axes (None, 0))
    on ``batch`` paper runs for ``steps`` RK4 steps per lane count, on the first device; after a
    warm-up call each, ``repeats`` rounds of one timed call per lane count. Returns {"machine", "cpu", "jax", "jaxlib", "backend",
    "batch", "steps", "repeats", "steps_per_s": {lanes: {"median", "min", "max"}}, "best"} (best:
    the highest median)."""
    import jax
    import jaxlib

    from .bench import batch_inputs, cpu_model
    from .params import SimConfig
    from .sim import rollout_batch

    cfg = SimConfig(controller=controller, horizon=steps * 1e-3, log_every=steps)
    p, s, keys = batch_inputs(batch, "float32")
    p = jax.tree_util.tree_map(lambda x: x[0], p)
    dev = jax.devices()[0]
    p, s, keys = jax.device_put((p, s, keys), dev)
    fns = {n: jax.jit(lambda p, s, k, n=n: rollout_batch(p, s, k, cfg, n, (None, 0))[1].plant) for n in candidates}
    for fn in fns.values():
        jax.block_until_ready(fn(p, s, keys))  # compile + warm-up
    walls = {n: [] for n in candidates}
    for _ in range(repeats):  # rounds over the candidates: a burst of load elsewhere hits them all alike
        for n, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(p, s, keys))
            walls[n].append(time.perf_counter() - t0)
    rates = {}
    for n, w in walls.items():
        r = [batch * steps / x for x in w]
        rates[str(n)] = {"median": statistics.median(r), "min": min(r), "max": max(r)}
    best = max(candidates, key=lambda n: rates[str(n)]["median"])
    return {"machine": machine_key(), "cpu": cpu_model(), "jax": jax.__version__, "jaxlib": jaxlib.__version__,
            "backend": jax.default_backend(), "batch": batch, "steps": steps, "repeats": repeats,
            "steps_per_s": rates, "best": int(best)}
