"""End to end against the loop: ``quadftc campaign`` run as a user runs it (a fresh process, cold and then warm
compile cache) beside ``quadftc bench``'s steps/s for the same loop (ANFTSMC, float32, all cores).

    python benchmarks/bench_end_to_end.py [--runs 1024,4096,16384] [--out benchmarks/out]

Per run count: wall seconds, end-to-end RK4 steps/s (runs x steps per run / wall), its fraction of the
bench's figure at the same batch, peak RSS of the process, and the command's own time breakdown
(summary.json ``time_s``) where it records one. Writes <out>/end_to_end.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


def _fly(argv: list[str], env: dict) -> tuple[float, int]:
    """(wall seconds, peak RSS bytes) of one ``quadftc`` process; its output is discarded."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "quadftc_jax", *argv], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    err = p.stderr.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"quadftc {' '.join(argv)} failed: {err.strip()[-500:]}")
    return wall, usage.ru_maxrss * 1024  # Linux reports kilobytes


def _bench(batches: list[int], env: dict, tmp: str) -> dict:
    """batch -> the bench's jax steps/s on all cores, ANFTSMC float32."""
    out = os.path.join(tmp, "bench")
    _fly(["bench", "--batches", *map(str, batches), "--dtypes", "float32", "--controllers", "anftsmc",
          "--no-gradient", "--repeats", "3", "--out", out], env)
    with open(os.path.join(out, "bench.json")) as f:
        recs = json.load(f)["records"]
    ndev = max(r.get("devices", 1) for r in recs if r.get("impl") == "jax")
    return {r["batch"]: r for r in recs if r.get("impl") == "jax" and r["devices"] == ndev}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", default="1024,4096,16384", help="campaign sizes, comma-separated")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "out"))
    ap.add_argument("--bench-max", type=int, default=4096,
                    help="largest batch the bench times (a larger campaign is compared with it: the loop's steps/s "
                         "is flat beyond a few thousand runs, and timing a 16384 batch 4 times takes 15 min)")
    a = ap.parse_args()
    sizes = [int(x) for x in a.runs.split(",")]
    import jax
    import jaxlib

    from quadftc_jax.campaign.spec import DEFAULT, load
    from quadftc_jax.loop.lanes import cpu_model

    steps_per_run = load(DEFAULT).sim.n_steps

    records = []
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "QUADFTC_CACHE_DIR": os.path.join(tmp, "cache")}
        bench = _bench(sorted({min(n, a.bench_max) for n in sizes}), {**env, "QUADFTC_CACHE_DIR": "off"}, tmp)
        for n in sizes:
            out = os.path.join(tmp, f"c{n}")
            argv = ["campaign", "--runs", str(n), "--controllers", "anftsmc", "--quiet", "--out", out]
            for cache in ("cold", "warm"):
                if cache == "warm":
                    shutil.rmtree(out)
                wall, rss = _fly(argv, env)
                with open(os.path.join(out, "summary.json")) as f:
                    summary = json.load(f)
                steps = n * steps_per_run
                b = bench.get(n) or bench[max(k for k in bench if k <= n)]
                rec = {"runs": n, "cache": cache, "wall_s": wall, "peak_rss_bytes": rss, "steps": steps,
                       "end_to_end_steps_per_s": steps / wall, "bench_batch": b["batch"],
                       "bench_steps_per_s": b["steps_per_s"], "fraction_of_bench": steps / wall / b["steps_per_s"],
                       "time_s": summary.get("time_s")}
                records.append(rec)
                print(f"{n:6d} runs {cache}: {wall:7.1f} s, {rec['end_to_end_steps_per_s'] / 1e6:6.3f} M steps/s "
                      f"= {rec['fraction_of_bench']:.0%} of bench ({b['steps_per_s'] / 1e6:.3f} M at batch "
                      f"{b['batch']}), peak RSS {rss / 2**30:.2f} GiB", flush=True)
    os.makedirs(a.out, exist_ok=True)
    path = os.path.join(a.out, "end_to_end.json")
    with open(path, "w") as f:
        json.dump({"jax": jax.__version__, "jaxlib": jaxlib.__version__, "cpu": cpu_model(),
                   "cores": os.cpu_count(), "records": records}, f, indent=1)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
