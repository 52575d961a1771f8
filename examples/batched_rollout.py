"""B runs in one compiled program: the paper's scenario with a z-channel step fault whose severity grows
from run to run, flown by ANFTSMC with ``rollout_batch`` (scenario leaves batch-first, params shared).

    python examples/batched_rollout.py            # 64 runs, 10 s

Prints the severity and the largest altitude error after the fault of every eighth run.
"""

import jax
import jax.numpy as jnp
import numpy as np

import quadftc_jax as qf


def main(runs: int = 64, horizon: float = 10.0, controller: str = "anftsmc") -> dict:
    """(severities (B,), largest |e_z| after the onset (B,) [m]) of ``runs`` runs of ``horizon`` s."""
    cfg = qf.SimConfig(controller=controller, horizon=horizon, log_every=10)
    params, base = qf.Params.paper(), qf.scenarios.nofault()
    t0 = 0.4 * horizon
    severity = np.linspace(0.0, 0.8, runs)
    scens = [qf.pytree.replace(base, fault=qf.faults.with_step(qf.faults.no_fault(), channel=2, severity=float(s),
                                                              t0=t0)) for s in severity]
    qf.simulate(scens[-1], params, cfg, key=0)  # validates the inputs once (the batched rollout does not)
    batch = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *scens)  # every leaf (B, ...)
    p32, s32 = qf.pytree.cast_floats(params, jnp.float32), qf.pytree.cast_floats(batch, jnp.float32)
    keys = jax.random.split(jax.random.key(0), runs)
    fly = jax.jit(qf.rollout_batch, static_argnums=(3, 4, 5))
    recs, _ = fly(p32, s32, keys, cfg, None, (None, 0))  # Record leaves (B, T, ...)
    t = np.asarray(recs.t[0])
    ez = np.abs(np.asarray(recs.e_pos)[:, :, 2])
    worst = ez[:, t >= t0].max(axis=1)
    for s, w in list(zip(severity, worst, strict=True))[::8]:
        print(f"severity {s:.2f}: largest |e_z| after the onset {1e3 * w:.1f} mm")
    return {"severity": severity, "worst_ez": worst}


if __name__ == "__main__":
    main()
