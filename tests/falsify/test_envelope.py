"""--envelope: bisection on severity per channel, consistent with the inner searches, and its files."""

import os

import pytest

from quadftc_jax.falsify import envelope
from quadftc_jax.falsify.counterexample import resimulate
from quadftc_jax.formats.limits import ConfigError

from .conftest import write_cfg


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    cfg = write_cfg(tmp_path_factory, "env", channels='{ dist = "choice", values = ["z", "psi"] }',
                    t0='{ dist = "uniform", low = 0.1, high = 0.3 }',
                    extra='envelope_method = "random"\nenvelope_budget = 8\nlevels = 2')
    out = str(tmp_path_factory.mktemp("env"))
    return cfg, out, envelope.envelope(cfg, out, stream=None)


def test_bisection_brackets_the_smallest_failing_severity(env):
    _cfg, out, rep = env
    rows = rep["controllers"]["asmc"]
    assert set(rows) == {"z", "psi"}
    z = rows["z"]
    a, b = z["bracket"]
    assert z["smallest_failing_severity"] == b and b - a == pytest.approx(0.9 / 4)
    tried = {s: o for s, o in z["tried"]}
    assert tried[b] <= 0 < tried[a] and tried[0.9] <= 0
    assert 0.1 < b < 0.9  # a z-channel loss of 0.9 breaks the altitude requirement, none does not
    assert resimulate(os.path.join(out, z["config"]))["margins"]["altitude_loss"] <= 1e-3
    psi = rows["psi"]  # a yaw-channel loss does not cost altitude within 1 s
    assert psi["smallest_failing_severity"] is None and psi["tried"][0][1] > 0
    text = envelope.table(rep)
    assert "| z |" in text and "> 0.9 (none found)" in text
    for f in ("envelope.json", "envelope.md", "envelope.png"):
        assert os.path.getsize(os.path.join(out, f)) > 0


def test_envelope_needs_a_severity_range(tmp_path_factory):
    cfg = write_cfg(tmp_path_factory, "fixed", t0='{ dist = "uniform", low = 0.1, high = 0.3 }',
                    extra='hold = { "fault0.severity" = 0.5 }')
    with pytest.raises(ConfigError, match="bisects vary.fault\\[0\\].severity"):
        envelope.envelope(cfg, str(tmp_path_factory.mktemp("x")), stream=None)
