"""`quadftc tune` end to end on the tiny problem, and its refusals (exit code 2, no traceback)."""

import json

import numpy as np
import pytest

from quadftc_jax.cli import main
from quadftc_jax.config import load_gains
from quadftc_jax.params import Params

TINY_TOML = """
[base]
scenario = "paper"
[base.sim]
dtype = "float64"
log_every = 1
estimator = "none"
[train]
remat = "none"
horizon = 0.2
n = 2
chunk = 2
eval_every = 2
eps_start = 2.0
anneal_frac = 0.5
[heldout]
n = 2
[sample]
onset = [0.05, 0.15]
load_t0 = [0.05, 0.15]
[optimizer]
steps = 4
checkpoint_every = 2
learning_rate = 0.05
[gradient_free]
runs_per_gradient = 2
[gains.bounds]
alpha = [1.1, 3.0]
beta = [1.05, 1.95]
k1 = [0.01, 1.0]
k2 = [0.1, 10.0]
q = [0.17, 17.0]
p = [0.08, 8.0]
delta = [0.03, 7.0]
c = [0.1, 12.0]
"""


def test_tune_writes_gains_that_simulate_reads(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_TOML)
    out = tmp_path / "out"
    assert main(["tune", str(cfg), "--out", str(out)]) == 0
    for f in ("gains.toml", "report.json", "report.md", "checkpoint.npz", "loss_curve.png", "trajectories.png"):
        assert (out / f).exists(), f
    params = load_gains(str(out / "gains.toml"), Params.paper())  # the form `simulate --gains` reads (validated)
    assert not np.array_equal(params.nftsm.k1, Params.paper().nftsm.k1)
    r = json.loads((out / "report.json").read_text())
    held = r["heldout_results"]
    assert set(held) == {"deployed", "exact"} and set(held["deployed"]) == {"paper", "tuned", "tpe"}
    assert r["train"]["final_loss"] < r["train"]["initial_loss"]
    assert r["targets"]["gradient_vs_gradient_free"]["tpe_runs"] == 4 * 2 * 2  # steps x batch x runs/gradient
    first = (out / "gains.toml").read_text()
    assert main(["tune", str(cfg), "--out", str(out), "--resume"]) == 0  # finished: resumes at the last step
    assert (out / "gains.toml").read_text() == first
    assert "resuming" in capsys.readouterr().out


@pytest.mark.parametrize("extra, match", [
    ("[optimizer]\nname = 'adamx'\n", "optimizer.name"),
    ("[base.gains.nftsm]\nbeta = 2.5\n", "beta"),
    ("[train]\nn = 0\n", "empty"),
    ("[optimizer]\nlearning_rate = inf\n", "learning_rate"),
])
def test_bad_tune_configs_exit_2(tmp_path, capsys, extra, match):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(extra)
    assert main(["tune", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
