"""The three methods on a box whose worst case is known; the counterexample re-flies to its margin;
the same seeds give the same result; an interrupted search resumes to the same one."""

import json
import os
import pickle

import jax
import numpy as np
import pytest

from quadftc_jax.falsify import folder, methods, options, run
from quadftc_jax.falsify.box import from_spec
from quadftc_jax.falsify.objective import Evaluator
from quadftc_jax.falsify.run import fragile
from quadftc_jax.formats.config import load_toml
from quadftc_jax.formats.limits import ConfigError
from quadftc_jax.loop.sim import simulate
from quadftc_jax.model.params import Params
from quadftc_jax.tools.cli import main
from quadftc_jax.verdicts.requirements import run_margins


def _scan(cfg, n=16):
    spec, opts, _ = options.load(cfg)
    box = from_spec(spec, opts.hold)
    ev = Evaluator(box, "asmc", Params.paper(), opts.seed, opts.requirement, opts.chunk, jax.local_devices())
    return ev(np.linspace(0.0, 1.0, n)[:, None], np.zeros(n, int))[0]


def test_each_method_finds_the_known_worst_case(searched, cfg):
    _, rep = searched
    scan = _scan(cfg)
    assert np.all(np.diff(scan) < 0)  # altitude margin falls with the z channel's severity: worst at the top
    ms = rep["controllers"]["asmc"]["methods"]
    assert set(ms) == {"gradient", "cmaes", "random"}
    for name, m in ms.items():
        assert m["best"] < scan[-2], name  # beyond the scan's last-but-one point (severity 0.84)
        assert m["point"]["fault0.severity"] > 0.84, name
        assert m["runs"] <= 96 and m["violation"]
    assert ms["gradient"]["best"] == pytest.approx(scan[-1], abs=1e-4)  # the projection lands on the corner
    g = ms["gradient"]
    assert g["gradient_cost"]["ratio"] > 0 and g["gradient_cost"]["charged"] == 3.0
    assert rep["controllers"]["asmc"]["violation_found"]


def test_counterexample_reflies_bit_for_bit_through_simulate(searched, tmp_path):
    """`quadftc simulate` of the written worst run flies it in the search's batched layout ([layout]) under the
    campaign's [requirements]: the very margin the search scored, bit for bit, and the float64 one close by."""
    out, rep = searched
    c = rep["controllers"]["asmc"]
    w = c["worst"]
    path = os.path.join(out, w["counterexample"])
    scen, params, cfg, seed = load_toml(path)
    assert (cfg.controller, cfg.sign, cfg.dt, seed) == ("asmc", "tanh", 0.005, 0)
    assert w["reproduced"] == w["objective"] and w["bit_identical"] and w["fragile"] is False
    assert abs(w["float64"] - w["objective"]) < 1e-2 and c["headline"]["objective"] == w["objective"]
    assert main(["simulate", path, "--out", str(tmp_path / "s")]) == 0
    m = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert m["requirements"]["margins"]["altitude_loss"] == w["objective"]
    assert (tmp_path / "s" / "trajectory.npz").exists()
    single = run_margins(simulate(scen, params, cfg, key=seed), scen, params, cfg)  # the single-run program
    assert single["margins"]["altitude_loss"] == pytest.approx(w["objective"], abs=1e-3)


def test_a_run_is_fragile_when_its_verdict_flips_in_float64():
    # measured on faults_mc (benchmarks/bench_falsify.py --dt 0.005): batched float32 -16.53 (diverged at 9.26 s)
    assert fragile(-16.52695, 0.31) and fragile(0.5, -0.01) and fragile(-0.0005, 0.0012)
    assert not fragile(-16.52695, -6.304) and not fragile(0.5, 0.49) and not fragile(0.0, -0.0009)


def test_report_files_curves_and_distinct_failures(searched):
    out, rep = searched
    for f in ("report.json", "report.md", "curves.png", "manifest.json", "config.toml"):
        assert os.path.getsize(os.path.join(out, f)) > 0
    with open(os.path.join(out, "report.json")) as f:
        assert (
            json.load(f)["controllers"]["asmc"]["worst"]["objective"]
            == rep["controllers"]["asmc"]["worst"]["objective"]
        )
    for m in rep["controllers"]["asmc"]["methods"].values():
        c = np.asarray(m["curve"])
        assert np.all(np.diff(c[:, 0]) >= 0) and np.all(np.diff(c[:, 1]) <= 0) and c[-1, 1] == m["best"]
    fails = rep["controllers"]["asmc"]["failures"]
    sev = [f["point"]["fault0.severity"] for f in fails]
    assert len(fails) == 5 and sev[0] == max(sev)
    assert all(abs(a - b) >= 0.1 * 0.9 - 1e-9 for i, a in enumerate(sev) for b in sev[:i])  # dedup radius 0.1
    assert all(os.path.exists(os.path.join(out, f["config"])) for f in fails)


def test_gradient_screens_with_random_search_draws_then_descends_from_the_best(searched):
    out, _ = searched
    with open(os.path.join(out, "state", "asmc", "gradient.pkl"), "rb") as f:
        g = pickle.load(f)
    with open(os.path.join(out, "state", "asmc", "random.pkl"), "rb") as f:
        r = pickle.load(f)
    n = g.screen_runs
    assert n == 10 and np.array_equal(g.history.z[:n], r.history.z[:n])
    h = g.history  # the first iterates: the K best screened points at least 0.1 apart
    picks = methods.distinct(h.z[:n], h.arm[:n], h.obj[:n], g.K, 0.1)
    assert 1 < len(picks) < g.K  # fewer distinct ones than starts: the others keep uniform points
    np.testing.assert_allclose(h.z[n:n + len(picks)], np.array([p[0] for p in picks]), atol=1e-6)
    assert h.obj[n] == pytest.approx(h.obj[:n].min(), abs=1e-6)


def test_same_seed_same_result(searched, cfg, tmp_path):
    _, rep = searched
    again = run.search(cfg, str(tmp_path), stream=None, flags={"method": "gradient"})
    a, b = rep["controllers"]["asmc"]["methods"]["gradient"], again["controllers"]["asmc"]["methods"]["gradient"]
    assert a["curve"] == b["curve"] and a["point"] == b["point"]


def test_interrupted_search_resumes_to_the_same_result_and_refits_a_corrupt_state(searched, cfg, tmp_path, monkeypatch,
                                                                                    capsys):
    _, rep = searched
    out = str(tmp_path / "f")
    save, calls = folder.Folder.save, []

    def interrupting(self, *a):
        save(self, *a)
        calls.append(1)
        if len(calls) == 9:  # inside the second method
            raise KeyboardInterrupt

    monkeypatch.setattr(folder.Folder, "save", interrupting)
    with pytest.raises(KeyboardInterrupt):
        run.search(cfg, out, stream=None)
    monkeypatch.setattr(folder.Folder, "save", save)
    with open(os.path.join(out, "state", "asmc", "gradient.pkl"), "ab") as f:
        f.write(b"x")
    with pytest.raises(ConfigError, match="holds a falsification already"):
        run.search(cfg, out, stream=None)
    again = run.search(cfg, out, stream=None, resume=True)
    assert "gradient.pkl does not match its checksum" in capsys.readouterr().err
    for name, m in rep["controllers"]["asmc"]["methods"].items():
        assert again["controllers"]["asmc"]["methods"][name]["curve"] == m["curve"], name


def test_resume_with_a_changed_config_is_refused(searched, cfg, tmp_path):
    out, _ = searched
    with open(cfg) as f:
        changed = f.read().replace("budget = 96", "budget = 95")
    p = tmp_path / "changed.toml"
    p.write_text(changed)
    with pytest.raises(ConfigError, match=r"the config changed .*falsify"):
        run.search(str(p), out, stream=None, resume=True)


def test_gradient_restarts_a_stalled_start_in_a_new_arm():
    from quadftc_jax import campaign

    spec = campaign.from_dict({"campaign": {"controllers": ["asmc"]}, "sim": {"horizon": 1.0},
                               "vary": {"noise": {"dist": "uniform", "low": 0.0, "high": 0.1},
                                        "fault": [{"channel": {"dist": "choice", "values": ["x", "y", "z"]},
                                                   "t0": 0.5}]}})
    box = from_spec(spec)
    g = methods.Gradient(box, 100, 7, seed=0, starts=4, lr=0.1, patience=1, screen=0.0, wave=8, radius=0.1)
    z0, arms0 = g.z.copy(), g.arms.copy()
    g._restart(np.array([True, False, False, False]))
    assert g.restarts == 1 and not np.array_equal(g.z[0], z0[0]) and np.array_equal(g.z[1:], z0[1:])
    assert np.array_equal(g.arms[1:], arms0[1:]) and g.best[0] == np.inf
    assert int(g.opt_state[0].count[0]) == 0
