import math

import numpy as np
import pytest

from quadftc_jax.campaign import from_dict
from quadftc_jax.campaign.results import percentiles, read_runs_csv, summarise, wilson, write_runs_csv


def test_wilson_interval_matches_hand_computation():
    # k = 8 of n = 10, z = 1.96: centre (0.8 + 0.1921) / 1.3842 = 0.7167, half 0.2256 -> (0.4902, 0.9433)
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_summary_on_a_small_campaign_by_hand(tmp_path):
    spec = from_dict({"campaign": {"runs": 4, "controllers": ["anftsmc", "asmc"]}, "sim": {"horizon": 5.0}})
    cols = {"run": np.tile(np.arange(4), 2), "controller": np.repeat(np.array(["anftsmc", "asmc"], object), 4),
            "success": np.array([1, 1, 1, 0, 1, 0, 0, 0], bool),
            "survived": np.array([1, 1, 1, 1, 1, 1, 0, 0], bool),
            "crash_reason": np.array(["none"] * 3 + ["ppf", "none", "ppf", "tilt", "nonfinite"], object),
            "ppf_ratio_max": np.array([0.5, 0.7, 0.9, 1.2, 0.8, 1.5, np.nan, 3.0]),
            "rms_pos_norm": np.array([0.01, 0.02, 0.03, 0.04, 0.1, 0.2, 0.3, 0.4]),
            "rms_att_norm": np.zeros(8), "recovery_pos_max": np.full(8, np.nan), "max_U_R_max": np.ones(8),
            "crash_time": np.array([np.nan] * 3 + [1.0, np.nan, 0.4, 2.0, 3.0])}
    s = summarise(cols, spec, [])
    a, b = s["controllers"]["anftsmc"], s["controllers"]["asmc"]
    assert (a["successes"], a["success_rate"], b["successes"]) == (3, 0.75, 1)
    assert a["wilson95"] == pytest.approx(list(wilson(3, 4)))
    assert b["survival_rate"] == 0.5 and b["crash_reasons"] == {"nonfinite": 1, "tilt": 1, "ppf": 1}
    assert a["metrics"]["rms_pos_norm"]["p50"] == pytest.approx(0.025)
    assert a["metrics"]["rms_pos_norm"]["max"] == pytest.approx(0.04)
    assert b["metrics"]["ppf_ratio_max"]["n"] == 3  # NaN is not applicable, not counted
    assert a["metrics"]["recovery_pos_max"] == {"n": 0}
    assert [w["run"] for w in a["worst"][:2]] == [3, 2]  # the failure first, then the largest ratio
    assert s["paired"] == {"both": 1, "only_anftsmc": 2, "only_asmc": 0, "neither": 1}
    p = percentiles(np.arange(101.0))
    assert (p["p50"], p["p90"], p["p99"], p["max"]) == (50.0, 90.0, 99.0, 100.0)
    write_runs_csv(str(tmp_path / "r.csv"), cols)
    back = read_runs_csv(str(tmp_path / "r.csv"))
    np.testing.assert_array_equal(back["ppf_ratio_max"], cols["ppf_ratio_max"])
    assert list(back["controller"]) == list(cols["controller"])
