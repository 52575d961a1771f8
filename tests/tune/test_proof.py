"""The held-out proof: the campaign file written round-trips through the campaign parser; the paired
statistics; CMA-ES and the budget: the gradient's exchange rate and the 1/3 comparison."""

import numpy as np

from quadftc_jax.campaign import spec as cspec
from quadftc_jax.tune import tconfig
from quadftc_jax.tune.gradient_free import cmaes
from quadftc_jax.tune.proof import dumps, paired
from quadftc_jax.tune.report import compare
from quadftc_jax.tune.run import exchange_rate

from .conftest import TINY


def test_written_campaign_file_is_the_same_campaign(tmp_path):
    import tomllib

    s = tconfig.from_dict(TINY).heldout_spec
    again = cspec.from_dict(tomllib.loads(dumps(s.raw)))
    assert again.raw == s.raw and again.dists == s.dists


def _cols(success, margin, rms, crash):
    n = len(success)
    return {"run": np.arange(n, dtype=float), "success": np.asarray(success, float), "margin_min": np.asarray(margin),
            "rms_pos_norm": np.asarray(rms), "pass.tilt": np.asarray(success, float), "crash": np.asarray(crash, bool)}


def test_paired_statistics():
    n = 40
    a = _cols([0] * 20 + [1] * 20, np.linspace(-1, 1, n), np.full(n, 0.3), [1] * 5 + [0] * 35)
    b = _cols([1] * 38 + [0] * 2, np.linspace(-1, 1, n) + 0.2, np.full(n, 0.1), [0] * n)
    r = paired(a, b)
    assert r["mcnemar"]["only_first"] == 20 and r["mcnemar"]["only_second"] == 2
    assert r["mcnemar"]["mcnemar_p"] < 0.001
    assert r["success"]["tuned"]["rate"] == 38 / 40 and r["success"]["initial"]["wilson95"][0] < 0.5
    assert abs(r["margin_min"]["median_paired_gain"] - 0.2) < 1e-12 and r["margin_min"]["wilcoxon_p"] < 1e-6
    assert abs(r["rms_pos_norm_m"]["ratio_initial_over_tuned"] - 3.0) < 1e-12
    assert r["crashes"] == {"initial": 5, "tuned": 0}


def test_cmaes_minimises_within_its_budget_a_generation_at_a_time():
    target = {"a": np.array([0.2, 0.7]), "b": np.array([0.9])}
    calls = []

    def many(zs):
        calls.append(len(zs))
        return [sum(float(np.sum((z[k] - target[k]) ** 2)) for k in z) for z in zs]

    z0 = {"a": np.array([0.5, 0.5]), "b": np.array([0.5])}
    z, hist = cmaes(many, z0, 400, 0, 0.2, 8)
    assert set(calls) == {8} and len(hist) == sum(calls) <= 400
    assert hist[-1][2] < 1e-4 and all(np.all((v >= 0) & (v <= 1)) for v in z.values())


def test_a_gradient_costs_its_measured_ratio_not_rounded_up():
    timing = {"grad_over_forward": 7.014}
    assert exchange_rate(timing, "measured") == 7.014 and exchange_rate(timing, 2) == 2.0


def test_budget_comparison_reach_at_one_third_of_the_baselines_runs():
    step = 16 * 7.01  # one gradient step's charge, summed in float as the training loop does
    curve, runs = [(0.0, 2.0)], 0.0
    for s in range(1, 49):
        runs += step
        if s % 5 == 0:
            curve.append((runs, 1.0 / s))
    assert curve[3][0] > 45 * step / 3  # the sum of 15 charges lies an ulp above 1/3 of 45 steps' runs
    base = {"wall_s": 1.0, "validation": 0.5, "validation_success": 1.0}
    r = compare(curve, {"at": {**base, "final_train_cost": 1 / 15, "runs": 45 * step, "n_evals": 1},
                        "late": {**base, "final_train_cost": 1 / 20, "runs": 45 * step, "n_evals": 1},
                        "never": {**base, "final_train_cost": 0.0, "runs": 100.0, "n_evals": 1}})
    assert r["at"]["target_met"] and abs(r["at"]["budget_fraction"] - 1 / 3) < 1e-9
    assert not r["late"]["target_met"] and abs(r["late"]["budget_fraction"] - 4 / 9) < 1e-9
    assert r["never"]["grad_runs_to_reach"] is None and not r["never"]["target_met"]
