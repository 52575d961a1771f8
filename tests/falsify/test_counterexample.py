"""A counterexample config of a point on the Crazyflie mission (vehicle, figure-8, wind with turbulence, a
motor fault, the motor layer): written with its scene and layout, `resimulate` gives the margins the
search's own evaluator gives, bit for bit; a point whose vehicle is varied per run has no run-file form."""

import numpy as np
import pytest

from quadftc_jax.campaign import spec as cspec
from quadftc_jax.falsify.box import from_spec
from quadftc_jax.falsify.counterexample import config_text, resimulate
from quadftc_jax.falsify.objective import Evaluator
from quadftc_jax.formats.config import load_toml
from quadftc_jax.formats.tables import read_toml

MISSION = {
    "campaign": {"name": "cf", "scenario": "nofault", "controllers": ["se3"], "runs": 16},
    "vehicle": {"name": "crazyflie"},
    "sim": {"horizon": 0.6, "actuators": "motors", "log_every": 5},
    "reference": {"kind": "lissajous", "centre": [0.0, 0.0, 1.0], "amplitude": [1.0, 0.5, 0.0],
                  "omega": [0.6283, 1.2566, 0.0]},
    "wind": {"speed": 3.0, "turbulence": "light", "altitude": 2.0, "gust": {"amplitude": [0.5, 0.0, 0.0]}},
    "ppf": {"mu0": "auto"},
    "vary": {"noise": {"dist": "loguniform", "low": 0.005, "high": 0.05},
             "wind": {"speed": {"dist": "uniform", "low": 1.0, "high": 4.0}},
             "fault": [{"channel": {"dist": "choice", "values": ["motor1", "motor3"]},
                        "severity": {"dist": "uniform", "low": 0.2, "high": 0.5},
                        "t0": {"dist": "uniform", "low": 0.1, "high": 0.4}}]},
}


def test_a_mission_point_reflies_bit_for_bit(tmp_path):
    spec = cspec.from_dict(MISSION)
    box = from_spec(spec)
    params = spec.params()
    z, arm = np.full(box.d, 0.7), 1
    path = tmp_path / "ce.toml"
    path.write_text(config_text(box, params, "se3", 3, z, arm, ["test"]))
    raw = read_toml(str(path))
    assert raw["vehicle"] == {"name": "crazyflie"} and raw["reference"]["kind"] == "lissajous"
    assert raw["layout"] == {"lanes": 16, "varied": ["ppf"]} and "requirements" in raw
    scen, p, cfg, seed = load_toml(str(path))
    assert float(p.vehicle.m0) < 0.05 and cfg.actuators == "motors" and seed == 3
    w = box.table(z[None], [arm])["wind.speed"][0]
    assert float(scen.wind.speed) == w and np.all(np.asarray(scen.wind.sigma) > 0)  # the varied speed, the turbulence
    _, margins = Evaluator(box, "se3", params, 3, None, 16, [None])(z[None], [arm])
    again = resimulate(str(path))
    got = np.array([np.nan if v is None else v for v in again["margins"].values()])
    np.testing.assert_array_equal(got, margins[0])  # bit for bit, NaN where a requirement does not apply


def test_a_point_whose_vehicle_varies_has_no_run_file_form():
    spec = cspec.from_dict({**MISSION, "vary": {**MISSION["vary"],
                                                "vehicle": {"scale": {"m0": {"dist": "uniform", "low": 0.9,
                                                                             "high": 1.1}}}}})
    box = from_spec(spec)
    with pytest.raises(ValueError, match=r"vehicle is varied per run \(\[vary.vehicle\]\)"):
        config_text(box, spec.params(), "se3", 0, np.full(box.d, 0.5), 0, [])
