"""quadftc falsify from the command line: a run, and bad input as exit 2 with one line naming the field."""

import os

import pytest

from quadftc_jax.tools import cli

from .conftest import write_cfg


def test_cli_random_search_writes_the_folder(cfg, tmp_path, capsys):
    out = str(tmp_path / "o")
    assert cli.main(["falsify", cfg, "--method", "random", "--budget", "16", "--out", out, "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "asmc: VIOLATION" in text and "re-flown" in text and "float64" in text
    assert os.path.exists(os.path.join(out, "asmc", "counterexample.toml"))


@pytest.mark.parametrize("args, extra, field", [
    (["--budget", "0"], "", "--budget = 0"),
    (["--envelope", "--budget", "0"], "", "--budget = 0"),
    (["--starts", "-1"], "", "--starts = -1"),
    ([], "bogus = 1", "falsify.bogus"),
    ([], "", "falsify.requirement = 'speed'"),
    ([], 'hold = { "fault0.t1" = 1.0 }', "falsify.hold.fault0.t1"),
    ([], 'sign = "exact"', "falsify.sign = 'exact'"),
    ([], "dt = 0.003", "falsify.dt = 0.003"),
    (["--envelope"], 'hold = { "fault0.severity" = 0.5 }', "vary.fault[0].severity"),
    (["--vehicle", "nope"], "", "--vehicle 'nope'"),
])
def test_bad_input_is_exit_2_naming_the_field(tmp_path_factory, tmp_path, capsys, args, extra, field):
    cfg = write_cfg(tmp_path_factory, "bad", extra=extra, requirement="speed" if "requirement" in field else
                    "altitude_loss")
    assert cli.main(["falsify", cfg, "--out", str(tmp_path / "o"), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err


def test_an_unwritable_out_or_a_config_that_is_not_toml_is_exit_2(cfg, tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("x = ")
    for argv, what in (
        ([cfg, "--out", str(f)], "is a file"),
        ([str(f), "--out", str(tmp_path / "o")], "not valid TOML"),
        ([str(tmp_path), "--out", str(tmp_path / "o")], str(tmp_path)),
        ([cfg, "--out", str(tmp_path / "o"), "--resume", "--budget", "5"], None),
    ):
        code = cli.main(["falsify", *argv, "--quiet", "--method", "random"])
        err = capsys.readouterr().err.strip().splitlines()
        if what is None:  # --resume on an empty folder starts afresh
            assert code == 0
            continue
        assert code == 2 and len(err) == 1 and what in err[0], err


def test_vehicle_replaces_the_files_vehicle(cfg):
    from quadftc_jax.falsify import options

    spec, _, _ = options.load(cfg, vehicle={"name": "crazyflie"})
    assert spec.vehicle.name == "crazyflie" and spec.raw["vehicle"] == {"name": "crazyflie"}
    assert float(spec.params().vehicle.m0) < 0.05
