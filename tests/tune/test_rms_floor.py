"""benchmarks/rms_floor.py's sampling and scoring (its flights are the campaign's run_table, tested there)."""

import importlib.util
from pathlib import Path

import numpy as np

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "rms_floor.py"
_spec = importlib.util.spec_from_file_location("rms_floor", _path)
rms_floor = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rms_floor)


def test_draws_stay_in_the_box_share_a_factor_per_channel_group_and_start_at_the_centre():
    centre = {"k1": np.full(6, 0.1), "alpha": np.full(6, 2.0), "c": np.array([1.2, 1.2, 1.0])}
    bounds = {"k1": (0.01, 1.0), "alpha": (1.1, 3.0), "c": (0.1, 12.0)}
    for spread in (None, 0.1):
        g = rms_floor.draws(np.random.default_rng(0), centre, bounds, 64, spread)
        for n, v in g.items():
            assert v.shape == (64, len(centre[n])) and np.array_equal(v[0], centre[n])
            assert np.all((v >= bounds[n][0]) & (v <= bounds[n][1]))
    g = rms_floor.draws(np.random.default_rng(0), centre, bounds, 64, None)
    assert np.all(g["k1"][:, :3] == g["k1"][:, :1]) and np.all(g["k1"][:, 3:] == g["k1"][:, 3:4])
    f = g["c"] / centre["c"]
    np.testing.assert_allclose(f, np.broadcast_to(f[:, :1], f.shape), rtol=1e-12)  # c: one factor, 3 axes


def test_score_pairs_against_the_initial_gains_and_admits_no_new_failure_or_crash():
    ref = {"rms": np.array([[0.01, 0.02]]), "margin": np.array([[0.5, -1.0]]), "crash": np.array([[False, False]])}
    res = {"rms": np.array([[0.005, 0.01], [0.001, 0.002], [0.0025, 0.005], [np.nan, 0.01]]),
           "margin": np.array([[0.2, -2.0], [-0.1, 0.3], [0.4, 0.1], [0.3, 0.3]]),
           "crash": np.array([[False, False], [False, False], [False, True], [False, False]])}
    ratio, ok = rms_floor.score(res, ref)
    np.testing.assert_allclose(ratio[:3], [2.0, 10.0, 4.0])
    assert ratio[3] == 0.0  # a run without an RMS (NaN) scores nothing
    assert ok.tolist() == [True, True, False, True]  # set 2 crashes a run the initial gains fly
