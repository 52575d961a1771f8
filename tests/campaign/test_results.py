import math

import numpy as np
import pytest
from scipy import stats as st

from quadftc_jax.campaign import from_dict
from quadftc_jax.campaign.results import percentiles, read_runs_csv, summarise, verdict, write_runs_csv
from quadftc_jax.campaign.stats import clopper_pearson, mcnemar, wilson


def test_wilson_interval_matches_hand_computation():
    # k = 8 of n = 10, z = 1.96: centre (0.8 + 0.1921) / 1.3842 = 0.7167, half 0.2256 -> (0.4902, 0.9433)
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert all(wilson(0, n)[0] == 0.0 and wilson(n, n)[1] == 1.0 for n in range(1, 400))  # exact, no residue
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_clopper_pearson_is_the_beta_quantile_interval_and_mcnemar_the_binomial_test():
    # CP bounds: Beta(a/2; k, n-k+1) and Beta(1-a/2; k+1, n-k)
    lo, hi = clopper_pearson(8, 10)
    assert lo == pytest.approx(st.beta.ppf(0.025, 8, 3)) and hi == pytest.approx(st.beta.ppf(0.975, 9, 2))
    assert clopper_pearson(0, 10)[0] == 0.0 and clopper_pearson(10, 10)[1] == 1.0
    assert clopper_pearson(0, 10)[1] == pytest.approx(1 - 0.025 ** (1 / 10))  # (1 - (a/2)^(1/n)) at k = 0
    a = np.array([1] * 10 + [0] * 2 + [1] * 5, bool)
    b = np.array([0] * 10 + [1] * 2 + [1] * 5, bool)
    t = mcnemar(a, b)  # 10 discordant for a, 2 for b: p = 2 P(X <= 2 | 12, 1/2) = 2 * 79 / 4096
    assert (t["both"], t["only_first"], t["only_second"], t["neither"]) == (5, 10, 2, 0)
    assert t["mcnemar_p"] == pytest.approx(2 * 79 / 4096)
    assert mcnemar(a, a)["mcnemar_p"] == 1.0


def test_verdict_columns_from_margins():
    marg = np.array([[0.5, np.nan, 0.1], [-0.2, 0.3, 0.0], [0.4, 0.2, -1.0]])
    v = verdict(marg, ("tracking", "recovery", "tilt"))
    assert list(v["success"]) == [True, False, False]  # NaN (does not apply) holds; 0 does not
    assert list(v["violated"]) == ["none", "tracking+tilt", "tilt"]
    np.testing.assert_array_equal(v["margin_min"], [0.1, -0.2, -1.0])
    assert list(v["pass.recovery"]) == [True, True, True] and list(v["pass.tilt"]) == [True, False, False]


def _cols():
    spec = from_dict({"campaign": {"runs": 4, "controllers": ["anftsmc", "asmc"]}, "sim": {"horizon": 5.0}})
    names = spec.requirements.names
    m = np.full((8, len(names)), 0.5)
    m[3, names.index("tracking")] = -0.1  # anftsmc run 3 fails tracking
    m[5:, names.index("tilt")] = [-0.3, -2.0, -0.5]  # asmc runs 1-3 tip over
    cols = {"run": np.tile(np.arange(4), 2), "controller": np.repeat(np.array(["anftsmc", "asmc"], object), 4),
            **verdict(m, names),
            "ppf_ratio_max": np.array([0.5, 0.7, 0.9, 1.2, 0.8, 1.5, np.nan, 3.0]),
            "rms_pos_norm": np.array([0.01, 0.02, 0.03, 0.04, 0.1, 0.2, 0.3, 0.4]),
            "rms_att_norm": np.zeros(8), "recovery_pos_max": np.full(8, np.nan), "max_U_R_max": np.ones(8)}
    return spec, cols


def test_summary_on_a_small_campaign_by_hand(tmp_path):
    spec, cols = _cols()
    s = summarise(cols, spec, [])
    a, b = s["controllers"]["anftsmc"], s["controllers"]["asmc"]
    assert (a["success"]["passed"], a["success"]["rate"], b["success"]["passed"]) == (3, 0.75, 1)
    assert a["success"]["wilson95"] == pytest.approx(list(wilson(3, 4)))
    assert a["success"]["clopper_pearson95"] == pytest.approx(list(clopper_pearson(3, 4)))
    assert a["requirements"]["tracking"]["passed"] == 3 and b["requirements"]["tilt"]["passed"] == 1
    assert b["requirements"]["tilt"]["margin"]["min"] == -2.0
    assert a["metrics"]["rms_pos_norm"]["p50"] == pytest.approx(0.025)
    assert b["metrics"]["ppf_ratio_max"]["n"] == 3  # NaN is not applicable, not counted
    assert a["metrics"]["recovery_pos_max"] == {"n": 0}
    assert [w["run"] for w in b["worst"][:3]] == [2, 3, 1]  # smallest margin first
    pair = s["paired"]["anftsmc vs asmc"]["success"]
    assert (pair["both"], pair["only_first"], pair["only_second"], pair["neither"]) == (1, 2, 0, 1)
    assert pair["mcnemar_p"] == pytest.approx(0.5)
    p = percentiles(np.arange(101.0))
    assert (p["p1"], p["p50"], p["p90"], p["p99"], p["max"]) == (1.0, 50.0, 90.0, 99.0, 100.0)
    write_runs_csv(str(tmp_path / "r.csv"), cols)
    back = read_runs_csv(str(tmp_path / "r.csv"))
    np.testing.assert_array_equal(back["ppf_ratio_max"], cols["ppf_ratio_max"])
    assert list(back["controller"]) == list(cols["controller"]) and list(back["violated"])[3] == "tracking"
