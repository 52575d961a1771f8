import os
import shutil
import tempfile

import jax
import numpy as np
import pytest

from quadftc_jax import Params, Vehicle, registry


def pytest_configure(config):
    """One persistent XLA compilation cache per test session, in a fresh folder shared by the xdist workers
    and every process the tests start (CLI clients, Ray nodes inherit the variable): a program that several
    test files compile, each through its own jit, is compiled once and loaded by the others (the same
    executable, so no result changes; the suite on 2 cores: 11.1 -> 7.2 min). Every program is written, not
    only those over 1 s of compile: the other worker then loads the small eager ones too (the suite: 450 ->
    420 s, 13.9 -> 12.8 min of CPU, back to back). The CLI's own cache (tools/cache.py) stays off: nothing
    is written to the user's cache folder, and the CLI calls and processes use the session's cache."""
    if not hasattr(config, "workerinput"):  # the controller, or the only process: before the workers start
        os.environ["QUADFTC_CACHE_DIR"] = "off"
        config.xla_cache_dir = tempfile.mkdtemp(prefix="quadftc-xla-cache-")
        os.environ["JAX_COMPILATION_CACHE_DIR"] = config.xla_cache_dir
        os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"  # inherited by the processes tests start
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


# The slowest test files (one worker's wall time on 2 cores, measured), slowest first; the others follow in
# collection order. With --no-loadscope-reorder (pyproject) the workers take files in this order as they
# free up, so the last files to start are short ones and the two workers end close together.
SLOWEST_FIRST = ("tests/test_sim.py", "tests/test_digital.py", "tests/campaign/test_ray.py",
                 "tests/tune/test_gradient.py", "tests/test_examples.py", "tests/test_cache.py",
                 "tests/test_plugin_errors.py",
                 "tests/tune/test_any_controller.py", "tests/test_api_examples.py", "tests/test_vehicle_files.py",
                 "tests/falsify/test_counterexample.py",
                 "tests/test_reference_files.py", "tests/test_references_fly.py", "tests/tune/test_training.py",
                 "tests/campaign/test_control_rate.py", "tests/campaign/test_run.py",
                 "tests/test_bench.py", "tests/test_lanes.py", "tests/falsify/test_search.py", "tests/test_batch.py",
                 "tests/estimation/test_tsekf.py", "tests/test_claims_seeds.py", "tests/test_numpy_twin.py",
                 "tests/test_wind_loop.py", "tests/test_packaging.py", "tests/test_api.py")


def pytest_collection_modifyitems(config, items):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the repository (the names' base)
    missing = [f for f in SLOWEST_FIRST if not os.path.exists(os.path.join(root, f))]
    if missing:
        raise pytest.UsageError(f"tests/conftest.py SLOWEST_FIRST names files that do not exist: {missing}")
    rank = {f: i for i, f in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))  # stable: the rest in order


def pytest_unconfigure(config):
    if getattr(config, "xla_cache_dir", None):
        shutil.rmtree(config.xla_cache_dir, ignore_errors=True)


@pytest.fixture(autouse=True, scope="module")
def _plugins_forgotten():
    """Each test file starts with the plug-ins loaded before it forgotten: a declaration loaded from outside
    the package answers to its own name for the rest of the process (``registry``), which must not leak from
    one file into the next that a worker runs."""
    saved = {what: dict(held) for what, held in registry._LOADED.items()}
    yield
    for what, held in registry._LOADED.items():
        held.clear()
        held.update(saved[what])


@pytest.fixture
def params():
    return Params.paper()


@pytest.fixture
def vehicle():
    return Vehicle.paper()


def rk4(f, x, t, dt):
    k1 = f(x, t)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = f(x + dt * k3, t + dt)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def x64():
    return jax.enable_x64(True)


def arr(*v):
    return np.asarray(v, dtype=np.float64)
