"""Where the batched loop's time goes: the full ANFTSMC + RBF observer loop against the same loop
with the observer left out (``estimator = "none"``: sigma-hat = 1, D-hat = 0) and against ASMC,
float32, one batch on all local cores (one XLA host device per core, ``parallel.DeviceRunner``).

    python benchmarks/bench_ablation.py [--batch 4096] [--steps 1000] [--repeats 3]

The loop without the observer is an upper bound for any speed-up of the observer's code: it is what
the full loop would reach if the observer cost nothing. Writes benchmarks/out/ablation.json.
"""

from __future__ import annotations

import argparse
import json
import os

VARIANTS = {  # name: SimConfig fields
    "anftsmc+observer": {"controller": "anftsmc"},
    "anftsmc, no observer": {"controller": "anftsmc", "estimator": "none"},
    "asmc": {"controller": "asmc"},
}


def measure(batch: int, steps: int, repeats: int) -> list[dict]:
    import jax

    jax.config.update("jax_num_cpu_devices", os.cpu_count() or 1)  # before the first computation
    from quadftc_jax.bench import _time, batch_inputs, meta
    from quadftc_jax.parallel import DeviceRunner
    from quadftc_jax.params import SimConfig
    from quadftc_jax.sim import rollout_batch

    p, s, keys = batch_inputs(batch, "float32")
    p = jax.tree_util.tree_map(lambda x: x[0], p)  # one gain set, shared by the runs (as in ``quadftc bench``)
    out = []
    for name, fields in VARIANTS.items():
        cfg = SimConfig(dtype="float32", horizon=steps * 1e-3, log_every=10, **fields)
        runner = DeviceRunner(lambda b, k, a, c: rollout_batch(a, b, k, c, in_axes=(None, 0))[1].plant,
                              static=(cfg,), shared=(p,))
        runner.compile(s, keys)
        stats = _time(lambda r=runner: r(s, keys), repeats)
        runner.close()
        rate = batch * steps / stats["run_s_median"]
        out.append({"variant": name, **fields, "dtype": "float32", "batch": batch, "steps_per_run": steps,
                    "devices": len(runner.devices), **stats, "steps_per_s": rate, **meta()})
        print(f"{name:22s} {rate / 1e6:6.2f} M steps/s on {len(runner.devices)} devices", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    rows = measure(a.batch, a.steps, a.repeats)
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out", "ablation.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(rows, f, indent=1)
    print("wrote", path)


if __name__ == "__main__":
    main()
