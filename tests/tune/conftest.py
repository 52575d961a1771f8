"""One tiny float64 tuning problem shared by the tune tests (a module-level jit compiles once per process).

It logs every step and uses no jax.checkpoint: the gradient of the nested scan with remat compiles 2-3x slower
(measured), and remat does not change the values. No observer (estimator "none") for the same reason.
"""

import jax
import pytest

from quadftc_jax.tune import tconfig
from quadftc_jax.tune.problem import build

TINY = {
    "base": {"scenario": "paper", "sim": {"dtype": "float64", "log_every": 1, "estimator": "none"}},
    "train": {"remat": "none", "horizon": 0.2, "n": 2, "chunk": 2, "eval_every": 2, "eps_start": 2.0, "anneal_frac": 0.5},
    "heldout": {"n": 2},
    "sample": {"onset": [0.05, 0.15], "load_t0": [0.05, 0.15]},
    "optimizer": {"steps": 4, "checkpoint_every": 2, "learning_rate": 0.05},
    "gradient_free": {"runs_per_gradient": 2},
    "gains": {"bounds": {"alpha": [1.1, 3.0], "beta": [1.05, 1.95], "k1": [0.01, 1.0], "k2": [0.1, 10.0],
                         "q": [0.17, 17.0], "p": [0.08, 8.0], "delta": [0.03, 7.0], "c": [0.1, 12.0]}},
}


@pytest.fixture(scope="session")
def tiny_problem():
    with jax.enable_x64(True):
        yield build(tconfig.from_dict(TINY))
