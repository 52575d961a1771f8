"""One small synthetic search, flown once per session: ASMC, 1 s, a z-channel step fault whose severity is
the only continuous quantity (the worst case is the top of its range: a weaker z channel loses more altitude).
Every step logged: the programs hold the step alone, without the separate Record evaluation that a
log_every > 1 block adds (before the step was compiled once, log_every 4 had traced it twice: 54.7 against
30.8 CPU-s for the surrogate's gradient)."""

import pytest

from quadftc_jax.falsify import run

CFG = """
[campaign]
name = "syn"
scenario = "nofault"
seed = 0
controllers = ["asmc"]
[sim]
horizon = 1.0
dt = 0.005
log_every = 1
[vary]
noise = 0.05
[[vary.fault]]
channel = {channels}
kind = "step"
severity = {{ dist = "uniform", low = 0.0, high = 0.9 }}
t0 = {t0}
[falsify]
requirement = "{requirement}"
budget = 96
starts = 8
chunk = 8
grad_cost = 3.0
lr = 0.2
{extra}
"""


def write_cfg(tmp_path_factory, name="c", channels='"z"', t0="0.2", extra="", requirement="altitude_loss"):
    p = tmp_path_factory.mktemp("cfg") / f"{name}.toml"
    p.write_text(CFG.format(channels=channels, t0=t0, extra=extra, requirement=requirement))
    return str(p)


@pytest.fixture(scope="session")
def cfg(tmp_path_factory):
    return write_cfg(tmp_path_factory)


@pytest.fixture(scope="session")
def searched(cfg, tmp_path_factory):
    """(folder, report) of the three methods on the synthetic box."""
    out = str(tmp_path_factory.mktemp("search"))
    return out, run.search(cfg, out, stream=None)
