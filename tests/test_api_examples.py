"""The Python-API examples (examples/*.py other than the plug-in) run end to end on short horizons and give
what their docstrings say: a batched rollout, a campaign from Python, a gradient through the loop that agrees
with finite differences, and a vehicle of the user's own."""

import importlib.util
import os

import numpy as np
import pytest

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "examples")


def example(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", os.path.join(EXAMPLES, f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_batched_rollout(capsys):
    r = example("batched_rollout").main(runs=16, horizon=0.5, controller="se3")  # the quickest compile
    assert r["severity"].shape == r["worst_ez"].shape == (16,) and np.all(np.isfinite(r["worst_ez"]))
    assert np.all(np.diff(r["severity"]) > 0) and "largest |e_z| after the onset" in capsys.readouterr().out


def test_campaign_from_python(tmp_path, capsys):
    s = example("campaign_from_python").main(runs=8, horizon=0.5, out=str(tmp_path), controllers=("se3",))
    assert set(s["controllers"]) == {"se3"} and all(c["success"]["n"] == 8 for c in s["controllers"].values())
    assert (tmp_path / "runs.csv").exists() and "success" in capsys.readouterr().out


def test_gradient_through_the_loop_agrees_with_finite_differences():
    r = example("gradient_through_loop").main(horizon=0.5)
    assert r["grad"] != 0 and r["grad"] == pytest.approx(r["finite_difference"], rel=1e-4)


def test_own_vehicle_flies():
    r = example("own_vehicle").main(horizon=3.0)
    assert r["margins"]["finite"] > 0 and r["margins"]["tilt"] > 0 and np.isfinite(r["worst_error"])
