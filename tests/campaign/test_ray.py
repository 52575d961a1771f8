"""The Ray executor against a real local Ray cluster (started here on loopback): same runs.csv."""

import os
import shutil
import socket
import subprocess
import sys

import pytest

from quadftc_jax.cli import main

from .conftest import RUNS


def _ray_cli():
    exe = os.path.join(os.path.dirname(sys.executable), "ray")
    return exe if os.path.exists(exe) else shutil.which("ray")


@pytest.fixture
def cluster():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "PYTHONPATH": os.getcwd(), "RAY_USAGE_STATS_ENABLED": "0"}
    subprocess.run([_ray_cli(), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1", "--num-cpus=2",
                    "--include-dashboard=false", "--disable-usage-stats"], check=True, env=env,
                   stdout=subprocess.DEVNULL)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([_ray_cli(), "stop", "--force"], check=False, env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)


def test_ray_executor_gives_the_local_runs_csv(cfg, reference, cluster, tmp_path):
    out = tmp_path / "ray"
    assert main(["campaign", cfg, "--executor", "ray", "--address", cluster, "--out", str(out), "--chunk", "10",
                 "--quiet"]) == 0
    assert (out / "runs.csv").read_text() == reference[1]
    assert (out / "runs.csv").read_text().count("\n") == RUNS + 1
