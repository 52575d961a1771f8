"""One tiny float64 tuning problem shared by the tune tests (a module-level jit compiles once per process).

It logs every step and uses no jax.checkpoint: the gradient of the nested scan with remat compiles 2-3x slower
(measured), and remat does not change the values. No observer (estimator "none") for the same reason, and
the held-out campaign scans the RK4 stages too (its chunk program compiles in half the time). The
scenario distribution is a campaign [vary] table (one fault with its onset inside the 0.2 s mission).
"""

import os

import jax
import pytest

from quadftc_jax.tune import tconfig
from quadftc_jax.tune.problem import build

BOUNDS = {"alpha": [1.1, 3.0], "beta": [1.05, 1.95], "k1": [0.01, 1.0], "k2": [0.1, 10.0],
          "q": [0.17, 17.0], "p": [0.08, 8.0], "delta": [0.03, 7.0], "c": [0.1, 12.0]}
TINY = {
    "campaign": {"scenario": "nofault", "seed": 0},
    "sim": {"horizon": 0.2, "dtype": "float64", "log_every": 1, "estimator": "none", "rk4": "scan"},
    "vary": {"noise": {"dist": "uniform", "low": 0.0, "high": 0.1},
             "fault": [{"channel": {"dist": "choice", "values": ["x", "z", "phi"]},
                        "severity": {"dist": "uniform", "low": 0.1, "high": 0.5},
                        "t0": {"dist": "uniform", "low": 0.05, "high": 0.15}}]},
    "requirements": {"tracking": {"settle": 0.0, "exclude": 0.0}, "attitude": {"settle": 0.0}},
    "train": {"remat": "none", "n": 2, "chunk": 2, "starts": 2, "eval_every": 2, "eps_start": 2.0, "anneal_frac": 0.5},
    "validation": {"n": 2},
    "heldout": {"runs": 4, "chunk": 2},
    "optimizer": {"steps": 4, "checkpoint_every": 2, "learning_rate": 0.05},
    "gradient_free": {"runs_per_gradient": 2, "cmaes_popsize": 4},
    "gains": {"bounds": BOUNDS},
}


@pytest.fixture(autouse=True)
def _x64():
    """float64 inside each tune test only (a session-long context would leak it into other modules' tests
    run after it by the same pytest-xdist worker)."""
    with jax.enable_x64(True):
        yield


@pytest.fixture(scope="session")
def tiny_problem():
    with jax.enable_x64(True):
        return build(tconfig.from_dict(TINY))


PID = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "pid_controller.py") + ":PID"
TINY_PID = {**TINY, "gains": {"controller": PID}}  # the example plug-in in its declared search box


@pytest.fixture(scope="session")
def tiny_digital_pid_problem():
    """The example PID plug-in in its declared box, flown by the sampled-data loop at 500 Hz (the law every 2
    steps, its commands held in between)."""
    with jax.enable_x64(True):
        return build(tconfig.from_dict({**TINY_PID, "sim": {**TINY["sim"], "control_rate": 500.0}}))
