"""Vehicles as data (issue 28 items 1-2): the [vehicle] table and --vehicle, refusals naming the field, the
matrix mixer under actuators = "motors", [vary.vehicle], the motor-limit flag in virtual mode, the paper
unchanged, and every built-in controller hovering every built-in vehicle with the gains of Params.for_vehicle."""

from __future__ import annotations

import csv
import json

import jax
import numpy as np
import pytest

from quadftc_jax.formats.config import from_dict
from quadftc_jax.formats.limits import ConfigError
from quadftc_jax.loop.sim import rollout_batch, simulate
from quadftc_jax.model import faults as F
from quadftc_jax.model import scenarios
from quadftc_jax.model.params import Params, SimConfig
from quadftc_jax.model.payload import constant_load
from quadftc_jax.model.trajectories import hover
from quadftc_jax.model.vehicles import AIRFRAMES
from quadftc_jax.pytree import replace
from quadftc_jax.tools.cli import main

RUN = """scenario = "nofault"
controller = "se3"
[sim]
horizon = 0.5
[vehicle]
name = "crazyflie"
"""


def _toml(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_run_file_and_flags(tmp_path, capsys):
    """[vehicle] in a run file, --vehicle NAME and --vehicle FILE fly the Crazyflie; the virtual run whose motor
    demand leaves [f_min, f_max] says so (metrics.json motor_excess_max, sat_frac; the printed line)."""
    cfg = _toml(tmp_path, "run.toml", RUN)
    assert main(["simulate", cfg, "--out", str(tmp_path / "a")]) == 0
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["motor_excess_max"] > 0 and m["sat_frac"] > 0
    assert "motor limits:" in capsys.readouterr().out
    base = _toml(tmp_path, "base.toml", RUN.split("[vehicle]")[0])
    veh = _toml(tmp_path, "veh.toml", '[vehicle]\nname = "crazyflie"\n')
    for arg, out in (("crazyflie", "b"), (veh, "c")):
        assert main(["simulate", base, "--vehicle", arg, "--out", str(tmp_path / out)]) == 0
        assert json.loads((tmp_path / out / "metrics.json").read_text())["rms_pos"] == m["rms_pos"]


@pytest.mark.parametrize("table, field", [
    ({"name": "crazyflie", "k_drag": 6e-3}, "vehicle.k_drag"),
    ({"name": "crazyflie", "f_max": 0.05}, "vehicle.f_max"),
    ({"name": "px4_quadx", "layout": "custom", "arm_angles": [0, 90, 180, 270], "spins": [1, 1, 1, 1]},
     "vehicle.spins"),
    ({"name": "crazyflie", "arm_angles": [0, 90, 180, 270]}, "vehicle.arm_angles"),
    ({"name": "crazyflie", "mass": 1.0}, "vehicle.mass"),
])
def test_inconsistent_refused(table, field, tmp_path, capsys):
    with pytest.raises(ConfigError) as e:
        from_dict({"vehicle": table})
    assert field in str(e.value) and "\n" not in str(e.value)
    body = "".join(f"{k} = {json.dumps(v)}\n" for k, v in table.items())
    assert main(["simulate", "--vehicle", _toml(tmp_path, "v.toml", "[vehicle]\n" + body),
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0]


def test_campaign_heaviest_payload_refused():
    d = {"vehicle": {"name": "crazyflie"}, "vary": {"load": {"rho0": {"dist": "uniform", "low": 0.0, "high": 0.05}}}}
    with pytest.raises(ConfigError, match="vehicle.f_max"):
        from_campaign(d)


def from_campaign(d):
    from quadftc_jax.campaign.spec import from_dict as spec_from_dict

    return spec_from_dict(d)


def test_x_mixer_saturates_with_motors():
    """The Crazyflie's "x" matrix mixer under actuators = "motors": the demanded split leaves the range (an
    initial error of 0.5 m), the applied thrusts stay inside [f_min, f_max] and reach f_max."""
    scen, params, _, _ = from_dict({"scenario": "nofault", "vehicle": {"name": "crazyflie"}})
    scen = replace(scen, p0=scen.p0 + np.array([0.3, 0.0, -0.3]))
    rec = simulate(scen, params, SimConfig(controller="se3", horizon=0.3, log_every=1, actuators="motors"), key=0)
    f_max = AIRFRAMES["crazyflie"].f_max
    assert np.asarray(rec.sat).any() and np.max(rec.f_cmd) > f_max
    assert np.max(rec.f_motor) <= f_max * (1 + 1e-6) and np.min(rec.f_motor) >= 0.0
    assert np.isclose(np.max(rec.f_motor), f_max, rtol=1e-6)


def test_campaign_vehicle_and_vary(tmp_path):
    """A tiny campaign on the Crazyflie (8 runs, 1 s) with [vary.vehicle.scale] m0: a runs.csv column per
    run, no payload by default, the sat_frac column. Every run stays alive and upright; the actuators
    requirement is not asserted: in 1 s the catch-up from the helix's 1.3 m start offset is most of the run,
    and the time-scaled attitude gains (docs/vehicles.md) saturate the motors in it as the paper's gains do
    the paper's airframe."""
    cfg = _toml(tmp_path, "c.toml", """[campaign]
name = "cf"
runs = 8
controllers = ["se3"]
[sim]
horizon = 1.0
[vehicle]
name = "crazyflie"
[vary.vehicle.scale]
m0 = {dist = "uniform", low = 0.8, high = 1.2}
""")
    out = tmp_path / "out"
    assert main(["campaign", cfg, "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "runs.csv").open()))
    m0 = [float(r["vehicle.scale.m0"]) for r in rows]
    assert len(set(m0)) == 8 and 0.8 <= min(m0) and max(m0) <= 1.2
    assert all(r["pass.finite"] == "1" and r["pass.tilt"] == "1" for r in rows) and "sat_frac" in rows[0]
    spec = from_campaign({"vehicle": {"name": "crazyflie"}})
    assert float(spec.base_scenario().load.rho0) == 0.0 and float(scenarios.paper().load.rho0) == 2.0


def test_paper_unchanged():
    """name = "paper" gives the paper's Params leaf for leaf and the paper's scenario; its run is bit-identical."""
    s0, p0, c0, _ = from_dict({"sim": {"horizon": 0.2}, "controller": "se3"})
    s1, p1, c1, _ = from_dict({"sim": {"horizon": 0.2}, "controller": "se3", "vehicle": {"name": "paper"}})
    same = lambda a, b: jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b) and all(
        np.array_equal(x, y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True))
    assert same(p0, Params.paper()) and same(p1, p0) and same(s1, s0) and c1 == c0
    r0, r1 = simulate(s0, p0, c0), simulate(s1, p1, c1)
    assert all(np.array_equal(getattr(r0, f), getattr(r1, f)) for f in r0._fields if getattr(r0, f) is not None)


def test_scaling_rules_exact_for_paper():
    p, n, s = Params.for_vehicle(AIRFRAMES["paper"], 2.0), Params.paper().nftsm, Params.paper().se3
    assert np.array_equal(p.nftsm.m_bounds, n.m_bounds) and p.nftsm.J_min == n.J_min
    assert np.array_equal(p.se3.k_x, s.k_x) and np.array_equal(p.se3.k_R, s.k_R)
    m, J = 4.0, np.array([0.14, 0.14, 0.12])  # the paper's SE(3) rule: 3-4 rad/s, 20 rad/s, critically damped
    w = np.array([3.0, 3.0, 4.0])
    assert np.allclose(s.k_x, m * w**2) and np.allclose(s.k_v, 2 * m * w)
    assert np.allclose(s.k_R, J * 400.0) and np.allclose(s.k_W, 2 * J * 20.0)


@pytest.mark.parametrize("controller", ["anftsmc", "asmc", "se3"])
def test_every_controller_hovers_every_vehicle(controller):
    """Each built-in vehicle, with Params.for_vehicle's gains and no payload, 3 s on a hover at (0, 0, 1) from a
    start 5 cm off on each axis, the paper's disturbance, no fault: alive, within 0.1 m after 2 s. The three
    vehicles fly as one batch (the paper's "+" mixer given as its matrix, the same numbers)."""
    ps = []
    for af in AIRFRAMES.values():
        p = Params.for_vehicle(af)
        M = af.mixer()
        ps.append(replace(p, actuators=replace(p.actuators, M=M, M_inv=np.linalg.inv(M))))
    params = jax.tree_util.tree_map(lambda *x: np.stack([np.asarray(a, np.float64) for a in x]), *ps)
    scen = replace(scenarios.nofault(), reference=hover((0.0, 0.0, 1.0)), load=constant_load(0.0),
                   fault=F.no_fault(), p0=np.array([0.05, -0.05, 0.95]), v0=np.zeros(3))
    scen = jax.tree_util.tree_map(lambda x: np.stack([np.asarray(x)] * len(ps)), scen)
    cfg = SimConfig(controller=controller, horizon=3.0, log_every=50, rk4="scan")  # scan: the faster compile
    recs, _ = rollout_batch(params, scen, jax.random.split(jax.random.key(0), len(ps)), cfg)
    t, alive, e = np.asarray(recs.t[0]), np.asarray(recs.alive), np.asarray(recs.e_pos)
    late = np.linalg.norm(e[:, t >= 2.0], axis=-1).max(axis=1)
    for name, ok, err in zip(AIRFRAMES, alive.all(axis=1), late, strict=True):
        assert ok and err < 0.1, f"{controller} on {name}: alive {ok}, max |e| after 2 s = {err:.3g} m"


def test_a_wind_on_a_vehicle_without_body_drag_is_flagged(capsys):
    """The wind acts through vehicle.d_lin: on the paper's airframe (none) a [wind] changes nothing, which a
    warning line says (once), for a run file and a campaign; a vehicle with drag gets no warning."""
    from quadftc_jax.formats.schema import vehicle as schema

    schema._WARNED.clear()
    from_dict({"wind": {"speed": 3.0}})
    from_campaign({"wind": {"speed": 3.0}})
    err = capsys.readouterr().err
    assert err.count("warning: [wind] acts through the body drag vehicle.d_lin, which is 0") == 1
    schema._WARNED.clear()
    from_campaign({"wind": {"speed": 3.0}, "vehicle": {"name": "crazyflie"}})
    assert "warning: [wind]" not in capsys.readouterr().err
