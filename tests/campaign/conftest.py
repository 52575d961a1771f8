"""Shared fixtures: one small campaign config and its reference results (computed once per session). The
campaign machinery does not depend on the controller: ASMC, which compiles about twice as fast as ANFTSMC."""

import os

import pytest

from quadftc_jax import campaign

CFG = """
[campaign]
name = "t"
scenario = "nofault"
runs = {runs}
seed = 3
controllers = ["asmc"]
[sim]
horizon = 0.4
[vary]
noise = {{ dist = "uniform", low = 0.0, high = 0.3 }}
[[vary.fault]]
channel = {{ dist = "choice", values = ["x", "z", "phi", "theta"] }}
kind = {{ dist = "choice", values = ["step", "ramp"] }}
severity = {{ dist = "uniform", low = 0.0, high = 0.9 }}
t0 = {{ dist = "uniform", low = 0.05, high = 0.3 }}
duration = 0.1
"""
RUNS = 40


@pytest.fixture(scope="session")
def cfg(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "c.toml"
    p.write_text(CFG.format(runs=RUNS))
    return str(p)


@pytest.fixture(scope="session")
def reference(cfg, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("ref"))
    s = campaign.run(campaign.load(cfg), out, config_path=cfg, chunk=8, progress=False)
    with open(os.path.join(out, "runs.csv")) as f:
        return out, f.read(), s


