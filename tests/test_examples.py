"""The examples/ files end to end through the CLI on short horizons: the example PID simulated (with its
gains file), its campaign beside the built-in controllers (16 runs, 1 s) and a falsify of a small budget.
``quadftc bench --controllers`` is not flown here: its quick mode still compiles and times batch 1 and 4096
(minutes on a shared 2-core machine); the speed check of a plug-in is a manual `quadftc bench` run."""

import json
import os
import re

from quadftc_jax.tools.cli import main

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples")
PID = os.path.join(EXAMPLES, "pid_controller.py") + ":PID"


def test_simulate_the_example_pid_with_its_gains_file(tmp_path, capsys):
    out = str(tmp_path / "s")
    assert main(["simulate", "--controller", PID, "--gains", os.path.join(EXAMPLES, "pid_gains.toml"),
                 "--horizon", "0.5", "--out", out]) == 0, capsys.readouterr().err
    with open(os.path.join(out, "metrics.json")) as f:
        assert json.load(f)["controller"] == "pid"


def _short_copy(tmp_path, horizon: float = 1.0) -> str:
    """The example campaign with a 1 s horizon and onsets within it (the file's own path made absolute)."""
    with open(os.path.join(EXAMPLES, "pid_campaign.toml")) as f:
        text = f.read()
    text = text.replace('"pid_controller.py:PID"', repr(PID).replace("'", '"'))
    text = re.sub(r"horizon = [0-9.]+", f"horizon = {horizon}", text)
    text = text.replace("t0 = { dist = \"uniform\", low = 2.0, high = 8.0 }",
                        "t0 = { dist = \"uniform\", low = 0.2, high = 0.8 }")
    path = tmp_path / "pid_campaign.toml"
    path.write_text(text)
    return str(path)


def test_the_example_campaign_flies_the_pid_beside_the_builtins(tmp_path, capsys):
    """The file names the PID beside the three built-ins; flown here beside SE(3) only (a built-in's program
    compiles in tens of seconds on 2 cores, and each is flown beside plug-ins in tests/test_plugin_errors.py)."""
    from quadftc_jax.campaign import spec as cspec

    path = _short_copy(tmp_path)
    assert cspec.load(path).controllers == ("anftsmc", "asmc", "se3", "pid")
    out = str(tmp_path / "c")
    assert main(["campaign", path, "--runs", "16", "--controllers", f"se3,{PID}", "--out", out, "--quiet"]) == 0, \
        capsys.readouterr().err
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    assert list(s["controllers"]) == ["se3", "pid"]
    assert all(r["runs"] == 16 for r in s["controllers"].values())


def test_falsify_the_example_pid_on_a_small_budget(tmp_path, capsys):
    out = str(tmp_path / "f")
    assert main(["falsify", _short_copy(tmp_path), "--controller", PID, "--method", "random", "--budget", "8",
                 "--out", out, "--quiet"]) == 0, capsys.readouterr().err
    with open(os.path.join(out, "report.json")) as f:
        assert list(json.load(f)["controllers"]) == ["pid"]
    with open(os.path.join(out, "pid", "counterexample.toml")) as f:  # a simulate config naming the spec
        assert f"controller = \"{PID}\"" in f.read()
