"""The shipped configs (quadftc_jax/configs, package data): found by name by every command that takes a config,
an unknown name refused with the shipped names listed, `quadftc configs` lists and prints them, and each is
read by the reader of its kind."""

import os

import pytest

from quadftc_jax import configs
from quadftc_jax.tools import cli
from quadftc_jax.tools.cli import main

KINDS = {"control_rate": "campaign", "crazyflie_asmc": "gains", "crazyflie_mission": "campaign",
         "faults_mc": "campaign",
         "figure8_se3": "campaign",
         "grid_severity_onset": "campaign", "paper": "run", "paper_motor4": "run", "tune_motors": "tune",
         "tune_control_rate": "tune", "tune_crazyflie": "tune", "tune_paper": "tune", "tune_paper_long": "tune"}
TAKES_A_CONFIG = {"simulate": "paper", "campaign": "faults_mc", "tune": "tune_paper_long", "falsify": "faults_mc"}


def _seen(monkeypatch, cmd):
    """Replace the command's function by one that records the config it is given."""
    seen = []
    monkeypatch.setattr(cli, f"cmd_{cmd}", lambda args: seen.append(args.config) or 0)
    return seen


def test_the_shipped_configs_are_package_files():
    assert configs.names() == sorted(KINDS)
    for n in KINDS:
        p = configs.path(n)
        assert os.path.isfile(p) and os.path.dirname(p) == os.path.dirname(configs.__file__)
        assert configs.path(f"{n}.toml") == p


@pytest.mark.parametrize("cmd", sorted(TAKES_A_CONFIG))
def test_every_command_that_takes_a_config_takes_a_shipped_name(monkeypatch, cmd):
    name = TAKES_A_CONFIG[cmd]
    seen = _seen(monkeypatch, cmd)
    assert main([cmd, name]) == 0 and main([cmd, f"{name}.toml"]) == 0
    assert seen == [configs.path(name)] * 2


def test_tune_defaults_to_the_shipped_tune_paper(monkeypatch):
    seen = _seen(monkeypatch, "tune")
    assert main(["tune"]) == 0 and seen == [configs.path("tune_paper")]


def test_an_existing_file_wins_over_a_shipped_name(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "faults_mc").write_text("[campaign]\nruns = 2\n")
    seen = _seen(monkeypatch, "campaign")
    assert main(["campaign", "faults_mc"]) == 0 and seen == ["faults_mc"]


@pytest.mark.parametrize("cmd", sorted(TAKES_A_CONFIG))
@pytest.mark.parametrize("arg", ["faults_mx", "no/such/faults_mc.toml"])
def test_a_config_that_is_neither_a_file_nor_a_shipped_name_is_refused_listing_them(capsys, monkeypatch, cmd, arg):
    _seen(monkeypatch, cmd)
    assert main([cmd, arg]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"quadftc: error: {arg}: No such file or directory")
    assert all(n in err[0] for n in KINDS) and "quadftc configs" in err[0]


def test_configs_lists_every_shipped_config_with_its_kind_and_header(capsys):
    assert main(["configs"]) == 0
    rows = capsys.readouterr().out.strip().splitlines()
    assert rows[0].split()[:2] == ["name", "kind"] and len(rows) == 1 + len(KINDS)
    for row, (name, kind) in zip(rows[1:], sorted(KINDS.items()), strict=True):
        n, k, header = row.split(None, 2)
        assert (n, k) == (name, kind) and header == configs.header(configs.path(name)) != ""


def test_configs_name_prints_the_file_and_an_unknown_name_is_refused(capsys):
    assert main(["configs", "faults_mc"]) == 0
    with open(configs.path("faults_mc"), encoding="utf-8") as f:
        assert capsys.readouterr().out == f.read()
    assert main(["configs", "faults_mx"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "faults_mx: not a shipped config; shipped: control_rate, crazyflie_asmc, crazyflie_mission" in err[0]


@pytest.mark.parametrize("name", sorted(KINDS))
def test_each_shipped_config_is_read_by_the_reader_of_its_kind(name):
    from quadftc_jax import campaign
    from quadftc_jax.formats.config import load_gains, load_toml
    from quadftc_jax.model.params import Params
    from quadftc_jax.tune import tconfig

    path = configs.path(name)
    read = {"run": load_toml, "campaign": campaign.load, "tune": lambda p: tconfig.load(p, None),
            "gains": lambda p: load_gains(p, Params.paper())}
    assert read[configs.kind(path)](path) is not None
