"""`quadftc tune --controller C` for a controller other than ANFTSMC: the example PID plug-in end to end (its
declared box, the gradient, CMA-ES, the paired held-out campaign, a gains file of its own group), SE(3)'s
search space, and the refusals (exit 2, one line naming the field)."""

import json

import numpy as np
import pytest

from quadftc_jax.formats.config import load_gains, read_toml
from quadftc_jax.model.params import Params, group, with_defaults
from quadftc_jax.tools.cli import main
from quadftc_jax.tune import tconfig
from quadftc_jax.tune.proof import dumps

from .conftest import PID, TINY, TINY_PID


def test_tune_the_example_pid_end_to_end(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(dumps({**TINY, "gradient_free": {**TINY["gradient_free"], "methods": ["cmaes"]}}))
    out = tmp_path / "out"
    assert main(["tune", str(cfg), "--controller", PID, "--out", str(out), "--starts", "2"]) == 0
    assert "held-out success" in capsys.readouterr().out
    r = json.loads((out / "report.json").read_text())
    assert (r["controller"], r["group"], r["free"]) == ("pid", "pid", ["k_p", "k_i", "k_d", "k_R", "k_W"])
    assert "Controller pid; free gains (pid)" in (out / "report.md").read_text()
    gains = read_toml(str(out / "gains.toml"))
    assert set(gains) == {"pid"} and set(gains["pid"]) == {"k_p", "k_i", "k_d", "i_max", "k_R", "k_W"}
    base = with_defaults(Params.paper(), ["pid"])
    tuned = group(load_gains(str(out / "gains.toml"), base), "pid")  # validated by the plug-in's own check
    initial = group(base, "pid")
    assert not np.array_equal(tuned.k_p, initial.k_p) and np.array_equal(tuned.i_max, initial.i_max)  # not free
    lo, hi = 0.1 * initial.k_p, 10.0 * initial.k_p  # the declared box: around() the vehicle's defaults
    assert np.all((tuned.k_p > lo) & (tuned.k_p < hi))
    assert r["baselines"]["cmaes"]["runs"] <= r["budget"]["gradient_runs"]
    pr = r["heldout"]["paired"]
    assert pr["runs"] == 4 and 0 <= pr["mcnemar"]["mcnemar_p"] <= 1
    for s in ("initial", "tuned"):  # the held-out campaigns flew the plug-in, with its gains files
        assert set(json.loads((out / f"heldout/{s}/summary.json").read_text())["controllers"]) == {"pid"}
    man = json.loads((out / "heldout/tuned/manifest.json").read_text())
    assert man["gains"] == gains


def test_controller_flag_drops_the_other_controllers_gains_keys(tmp_path):
    cfg = tmp_path / "t.toml"
    cfg.write_text(dumps(TINY))  # [gains.bounds] of ANFTSMC's gains
    tc = tconfig.load(str(cfg), controller="se3")
    assert tc.dropped == ("gains.bounds",) and tc.space.controller == "se3"
    assert tconfig.load(str(cfg), controller="anftsmc").dropped == ()


def test_se3_space_is_its_declared_box_around_the_vehicle_gains():
    tc = tconfig.from_dict({**TINY, "gains": {"controller": "se3", "free": ["k_R", "k_x"]}})
    assert tc.cfg.controller == "se3" and tc.space.group == "se3" and tc.free == ("k_x", "k_R")  # declared order
    np.testing.assert_allclose(tc.bounds["k_x"][0], 0.1 * Params.paper().se3.k_x)
    cf = tconfig.from_dict({**TINY, "vehicle": {"name": "crazyflie"}, "gains": {"controller": "se3"}})
    assert cf.params.vehicle.m0 < 0.05 and np.all(cf.bounds["k_x"][1] == 10.0 * cf.base.k_x)  # the vehicle's gains
    assert cf.train_spec.vehicle.name == "crazyflie"


def test_a_plugin_without_tunable_gains_is_refused(tmp_path):
    mod = tmp_path / "fixed.py"
    mod.write_text("import importlib.util, sys\n"
                   f"spec = importlib.util.spec_from_file_location('pidmod', {PID.rsplit(':', 1)[0]!r})\n"
                   "m = importlib.util.module_from_spec(spec); sys.modules['pidmod'] = m; spec.loader.exec_module(m)\n"
                   "FIXED = m.PID._replace(name='pid_fixed', tunable={})\n")
    with pytest.raises(tconfig.ConfigError, match="declares no tunable gains"):
        tconfig.from_dict({**TINY, "gains": {"controller": f"{mod}:FIXED"}})


@pytest.mark.parametrize("gains, args, match", [
    ({"controller": "se3", "free": ["k_y"]}, [], "gains.free: ['k_y'] not tunable gains of 'se3'"),
    ({"controller": "se3", "bounds": {"k_x": [100.0, 200.0]}}, [], "not strictly inside bounds.k_x"),
    ({"controller": "se3", "initial": {"k_q": 1.0}}, [], "unknown key(s) gains.initial.k_q"),
    ({}, ["--controller", "nope"], "--controller: unknown controller 'nope'"),
    ({"controller": "./missing.py:PID"}, [], "missing.py:PID), import: no file"),
    ({"controller": PID, "bounds": {"k_p": [-1.0, 5.0]}}, [], "bounds.k_p"),
    ({"controller": PID, "bounds": {"k_p": [-1.0, 500.0]}}, [], "the search box's low ends give gains 'pid' refuses"),
    ({"controller": "se3", "bounds": {"alpha": [1.1, 3.0]}}, [], "gains.bounds: only free gains can have bounds"),
])
def test_bad_controller_tune_configs_exit_2(tmp_path, capsys, gains, args, match):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(dumps({**TINY_PID, "gains": gains}) if gains else dumps(TINY))
    assert main(["tune", str(cfg), "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
