"""Where a command's time went (tools/clock.py): the phases partition the wall (compile from jax's spans, merged
and taken out of the phase they fell in); a campaign's summary.json holds them as time_s and the CLI prints them
in one line, not with --quiet."""

import json
import os
import subprocess
import sys
import time
import types

import jax
import pytest

from quadftc_jax.tools import clock
from quadftc_jax.tools.cli import main

CFG = """
[campaign]
name = "t"
scenario = "nofault"
runs = 8
seed = 3
controllers = ["asmc"]
[sim]
horizon = 0.4
rk4 = "scan"
[vary]
noise = { dist = "uniform", low = 0.0, high = 0.3 }
"""
KEYS = {*clock.PHASES, "wall"}


def test_phases_partition_the_wall_and_compile_spans_are_merged(monkeypatch):
    now = [0.0]
    monkeypatch.setattr(clock, "time", types.SimpleNamespace(time=lambda: now[0]))
    ck = clock.Clock()
    now[0] = 1.0  # startup: until the first phase
    with ck.phase("flying"):
        ck.compile_span(1.5, 3.0)  # two threads compiling at once: counted once
        ck.compile_span(2.0, 3.5)
        now[0] = 4.0
        with ck.phase("writing"):  # the innermost phase counts
            now[0] = 4.5
        now[0] = 5.0
    ck.compile_span(5.5, 6.5)  # still compiling: up to now
    now[0] = 6.0
    assert ck.split() == {"startup": 1.0, "compile": 2.5, "flying": 1.5, "metrics": 0.0, "writing": 0.5,
                          "plots": 0.0, "other": 0.5, "wall": 6.0}
    with pytest.raises(ValueError, match="compile"), ck.phase("compile"):
        pass


def _sums_to_wall(t):
    assert set(t) == KEYS and all(v >= 0 for v in t.values())
    assert sum(t[k] for k in clock.PHASES) == pytest.approx(t["wall"], abs=0.01)


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "c.toml"
    p.write_text(CFG)
    return str(p)


def test_a_campaign_records_and_prints_where_its_time_went(cfg, tmp_path, capsys):
    assert main(["campaign", cfg, "--out", str(tmp_path / "a")]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("time: ")]
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    t = s["time_s"]
    _sums_to_wall(t)
    assert t["flying"] + t["compile"] > 0 and t["plots"] > 0 and t["writing"] > 0 and t["metrics"] > 0
    per = s["compile_s_this_session"]  # each controller's chunks' compile seconds, summed over the device threads
    assert set(per) == {"asmc"} and 0 <= per["asmc"] <= t["compile"] * len(jax.local_devices()) + 1e-3
    assert lines == [clock.line(t)]
    assert main(["campaign", cfg, "--out", str(tmp_path / "q"), "--quiet"]) == 0
    assert "time: " not in capsys.readouterr().out
    assert "time_s" in json.loads((tmp_path / "q" / "summary.json").read_text())


def test_a_fresh_process_counts_its_start(cfg, tmp_path):
    t0 = time.time()
    r = subprocess.run([sys.executable, "-m", "quadftc_jax.tools.cli", "campaign", cfg, "--out", str(tmp_path / "p"),
                        "--quiet"], check=False, env={**os.environ, "PYTHONPATH": os.getcwd()}, capture_output=True,
                       text=True, timeout=600)
    outside = time.time() - t0
    assert r.returncode == 0, r.stderr
    t = json.loads((tmp_path / "p" / "summary.json").read_text())["time_s"]
    _sums_to_wall(t)
    assert 0.9 * outside - 0.1 < t["wall"] <= outside + 0.05  # the interpreter's start and the imports included
    assert t["startup"] > 0
