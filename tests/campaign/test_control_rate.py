"""A campaign over ``vary.control_rate``: each rate's runs fly under that rate's compiled program, with the
numbers a single-rate campaign (``sim.control_rate``) gives the same runs; resume, trajectories, summary
and plots follow each run's rate."""

import dataclasses
import glob
import json
import os
import tomllib

import numpy as np
import pytest

from quadftc_jax import campaign, configs
from quadftc_jax.campaign import execute, results
from quadftc_jax.campaign.execute import logged_fn
from quadftc_jax.campaign.labels import label
from quadftc_jax.campaign.plots import _groups, draw
from quadftc_jax.campaign.sampling import grid_index, sample
from quadftc_jax.campaign.stats import wilson
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.model.params import Params

RUNS, CHUNK = 7, 5  # rates (0, 0, 100, 100, 0), (0, 100): groups of 3, 2, 1 and 1, all padded to 5
BASE = """
[campaign]
name = "rate"
scenario = "nofault"
runs = 7
seed = 0
controllers = ["asmc"]
[sim]
horizon = 0.4
dt = 0.005
log_every = 4
rk4 = "scan"    # the machinery does not depend on the RK4 form; the scanned stages compile faster
{sim}
[vary]
{vary}
noise = {{ dist = "loguniform", low = 0.01, high = 0.3 }}
[vary.load]
family = {{ dist = "choice", values = ["exp", "step", "linear"] }}
rho0 = {{ dist = "normal", mean = 2.0, std = 0.5, low = 0.5, high = 3.0 }}
t0 = {{ dist = "uniform", low = 0.05, high = 0.3 }}
[vary.p0_offset]
x = {{ dist = "uniform", low = -0.05, high = 0.05 }}
[[vary.fault]]
channel = {{ dist = "choice", values = ["x", "z", "phi", "theta"] }}
kind = {{ dist = "choice", values = ["step", "ramp", "sine"] }}
severity = {{ dist = "grid", values = [0.2, 0.6] }}
t0 = {{ dist = "uniform", low = 0.05, high = 0.3 }}
duration = 0.1
amp = 0.1
omega = 2.0
[ppf]
mu0 = "auto"
"""
GRID = 'control_rate = { dist = "grid", values = [0, 100] }'


def _run(tmp_path_factory, name, sim="", vary="", **kw):
    out = str(tmp_path_factory.mktemp(name))
    path = os.path.join(out, "c.toml")
    with open(path, "w") as f:
        f.write(BASE.format(sim=sim, vary=vary))
    s = campaign.run(campaign.load(path), os.path.join(out, "r"), config_path=path, chunk=CHUNK, progress=False,
                     **kw)
    return os.path.join(out, "r"), s, path


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """{name: (results folder, summary, config path)}: the [0, 100] Hz grid and the two single-rate campaigns,
    every run's trajectory saved (but the continuous one's). A faults_mc-like distribution: it meets the
    last-bit difference of runs outside whole SIMD vectors (``execute.flown_batch``)."""
    every = {"n_trajectories": RUNS}
    grid = _run(tmp_path_factory, "grid", vary=GRID, **every)
    spec = campaign.load(grid[2])
    varied = execute.inputs(spec, Params.paper(), np.arange(2))[2]
    cfgs = {v: dataclasses.replace(spec.sim, controller="asmc", control_rate=v) for v in (0.0, 100.0)}
    sizes = {v: execute._chunk_fn(c, varied, spec.requirements)._cache_size() for v, c in cfgs.items()}
    flown = {"grid": grid, "compiles": sizes, 0.0: _run(tmp_path_factory, "c0"),
             100.0: _run(tmp_path_factory, "c100", sim="control_rate = 100", **every)}
    flown["logged"] = {v: logged_fn(c, varied)._cache_size() for v, c in cfgs.items()}  # the c100 campaign's too
    return flown


def test_each_rate_compiles_once(flown):
    assert flown["compiles"] == {0.0: 1, 100.0: 1}
    assert flown["logged"] == {0.0: 1, 100.0: 1}  # the saved trajectories: one full-log program per rate


def test_runs_of_each_rate_are_bit_identical_to_a_single_rate_campaign(flown):
    grid = results.load_chunks(flown["grid"][0], "asmc")
    rates = sample(campaign.load(flown["grid"][2]), grid["run"])["control_rate"]
    assert set(rates) == {0.0, 100.0}
    for v in (0.0, 100.0):
        one = results.load_chunks(flown[v][0], "asmc")
        mine = np.sort(grid["run"][rates == v])
        for k, a in grid.items():
            a = a[np.argsort(grid["run"])][mine]
            b = one[k][np.argsort(one["run"])][mine]
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (v, k)
    other = results.load_chunks(flown[100.0][0], "asmc")  # the rate matters: rate-0 runs differ at 100 Hz
    zero = np.sort(grid["run"][rates == 0.0])
    assert not np.array_equal(grid["rms_pos"][np.argsort(grid["run"])][zero],
                              other["rms_pos"][np.argsort(other["run"])][zero])


def test_runs_csv_rows_match_the_single_rate_campaigns(flown):
    g = results.read_runs_csv(os.path.join(flown["grid"][0], "runs.csv"))
    for v in (0.0, 100.0):
        one = results.read_runs_csv(os.path.join(flown[v][0], "runs.csv"))
        rows = g["control_rate"] == v
        for k in set(one) - {"cell"}:  # the grid cell counts the rate too
            assert np.array_equal(g[k][rows], one[k][g["run"][rows].astype(int)], equal_nan=g[k].dtype.kind == "f"), k


def test_saved_trajectories_fly_each_run_at_its_rate(flown):
    rates = dict(zip(*(results.read_runs_csv(os.path.join(flown["grid"][0], "runs.csv"))[k]
                       for k in ("run", "control_rate")), strict=True))
    files = sorted(glob.glob(os.path.join(flown["grid"][0], "trajectories", "asmc_run*.npz")))
    assert len(files) == RUNS
    for f in files:
        i = int(os.path.basename(f)[len("asmc_run"):-4])
        a, b = np.load(f), np.load(os.path.join(flown[100.0][0], "trajectories", os.path.basename(f)))
        assert float(a["control_rate"]) == rates[i]
        same = [np.array_equal(a[k], b[k], equal_nan=True) for k in ("t", "pos", "att", "U_R", "e_pos")]
        assert all(same) if rates[i] == 100.0 else not all(same), i  # the 100 Hz campaign's runs at 100 Hz only


def test_resume_flies_a_lost_chunk_again_at_its_rates(flown, tmp_path):
    out, _, path = flown["grid"]
    copy = str(tmp_path / "r")
    os.makedirs(copy)
    for name in ("manifest.json", "config.toml"):
        with open(os.path.join(out, name), "rb") as f, open(os.path.join(copy, name), "wb") as g:
            g.write(f.read())
    os.makedirs(os.path.join(copy, "chunks", "asmc"))
    keep = results.chunk_path(out, "asmc", 1)
    with open(keep, "rb") as f, open(results.chunk_path(copy, "asmc", 1), "wb") as g:
        g.write(f.read())
    campaign.run(campaign.load(path), copy, config_path=path, resume=True, progress=False)  # chunk 0 flies again
    with open(os.path.join(out, "runs.csv")) as a, open(os.path.join(copy, "runs.csv")) as b:
        assert a.read() == b.read()


def test_summary_has_success_per_rate_and_the_first_failing_rate(flown):
    out = flown["grid"][0]
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)["controllers"]["asmc"]
    cols = results.read_runs_csv(os.path.join(out, "runs.csv"))
    per = s["success_by_control_rate"]
    assert list(per) == ["0", "100"]  # fastest first
    for key, r in per.items():
        ok = cols["success"][cols["control_rate"] == float(key)] > 0
        assert (r["n"], r["passed"]) == (len(ok), int(ok.sum()))
        assert r["wilson95"] == list(wilson(r["passed"], r["n"]))
    fails = [float(k) for k, r in per.items() if r["rate"] < 1]
    assert s["first_failing_rate"] == (fails[0] if fails else None)


def test_the_campaign_table_prints_success_per_rate(flown, capsys):
    from quadftc_jax.tools.cli import print_summary

    s = flown["grid"][1]
    print_summary(s)
    line = [x for x in capsys.readouterr().out.splitlines() if "by control rate" in x]
    per, first = s["controllers"]["asmc"]["success_by_control_rate"], s["controllers"]["asmc"]["first_failing_rate"]
    want = (f"asmc: success by control rate [Hz] (0: continuous) 0 {per['0']['rate']:.3f}, 100 "
            f"{per['100']['rate']:.3f}; first failing rate {'none' if first is None else f'{first:g} Hz'}")
    assert line == [want]


def test_first_failing_rate_goes_down_from_the_continuous_loop():
    rate = np.array([100.0, 100.0, 0.0, 1000.0, 250.0, 250.0])
    ok = np.array([0, 1, 1, 1, 0, 1], bool)
    cols = {"control_rate": rate, "success": ok}
    s = results.by_control_rate(cols, np.ones(6, bool))
    assert list(s["success_by_control_rate"]) == ["0", "1000", "250", "100"]
    assert s["first_failing_rate"] == 250.0
    assert results.by_control_rate(cols, ok)["first_failing_rate"] is None


def test_success_vs_control_rate_is_drawn_on_a_categorical_axis(flown):
    paths = draw(flown["grid"][0])
    assert any(p.endswith("success_vs_control_rate.png") for p in paths)
    masks, x, ticks = _groups(np.array([100.0, 0.0, 1000.0, 100.0]), "control_rate")
    assert ticks == ["0", "1000", "100"] and list(x) == [0, 1, 2] and masks[2].sum() == 2
    assert "Hz" in label("control_rate") and "continuous" in label("control_rate")


@pytest.mark.parametrize("runs, n_rates, n_other, chunk", [(6, 2, 2, 4), (320, 5, 1, 256), (101, 3, 4, 16),
                                                           (50, 4, 3, 7), (9, 5, 1, 2)])
def test_rate_group_is_the_largest_count_of_one_rate_in_a_chunk(runs, n_rates, n_other, chunk):
    vary = {"noise": {"dist": "grid", "values": list(range(n_other))},
            "control_rate": {"dist": "grid", "values": [0, 1000, 500, 250, 100][:n_rates]}}
    spec = campaign.from_dict({"campaign": {"runs": runs}, "sim": {"horizon": 1.0}, "vary": vary})
    assert spec.grid[0].name == "control_rate"  # the slowest grid leaf
    r = sample(spec, np.arange(runs))["control_rate"]
    assert np.array_equal(r, np.array([0, 1000, 500, 250, 100])[grid_index(spec, "control_rate", np.arange(runs))])
    counts = [np.unique(r[k:k + chunk], return_counts=True)[1].max() for k in range(0, runs, chunk)]
    assert execute.rate_group(spec, chunk) == execute.flown_batch(max(counts))


def test_the_other_grid_leaves_keep_their_values_when_control_rate_is_added():
    d = read_toml(configs.path("grid_severity_onset"))
    plain = campaign.from_dict(d, runs=60)
    d["vary"]["control_rate"] = {"dist": "grid", "values": [0, 100]}
    rated = campaign.from_dict(d, runs=60)
    a, b = sample(plain, np.arange(60)), sample(rated, np.arange(60))
    assert all(np.array_equal(a[k], b[k]) for k in a if k != "cell")


def test_a_fixed_control_rate_flies_every_run_at_it():
    text = BASE.format(sim="", vary="control_rate = 100")
    spec = campaign.from_dict(tomllib.loads(text))
    t = sample(spec, np.arange(3))
    assert execute.rate_groups(spec, t, 3)[0][0] == 100.0 and len(execute.rate_groups(spec, t, 3)) == 1


def test_control_rate_is_the_faults_mc_distribution_over_five_rates():
    rate, mc = read_toml(configs.path("control_rate")), read_toml(configs.path("faults_mc"))
    spec = campaign.from_dict(rate)
    assert spec.controllers == ("anftsmc", "asmc", "se3") and spec.runs == 320 and spec.sim.horizon == 25.0
    assert [d.values for d in spec.dists if d.name == "control_rate"] == [[0, 1000, 500, 250, 100]]
    assert {k: v for k, v in rate["vary"].items() if k != "control_rate"} == mc["vary"]
    assert rate["sim"] == mc["sim"] and rate.get("ppf") == mc.get("ppf")
