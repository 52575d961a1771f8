"""Your own vehicle from Python: a 1.2 kg "x" quad defined field by field, checked for consistency, its gains
derived from it (``Params.for_vehicle``), flown by SE(3) on a 1 m circle through a front-right motor losing
30 % of its thrust, with the motor layer acting (``actuators = "motors"``).

    python examples/own_vehicle.py                # 12 s
"""

import numpy as np

import quadftc_jax as qf
from quadftc_jax.model import trajectories
from quadftc_jax.model.actuators import no_motor_fault
from quadftc_jax.model.scenarios import for_vehicle, with_reference
from quadftc_jax.model.vehicles import Airframe
from quadftc_jax.verdicts.requirements import run_margins

MINE = Airframe(name="mine", m0=1.2, J0=(0.012, 0.012, 0.022), arm=0.17, b=0.016, f_min=0.0, f_max=7.5, tau=0.03,
                layout="x", d_lin=(0.1, 0.1, 0.2))


def main(horizon: float = 12.0) -> dict:
    """The run's verdict ({"held", "margin_min", "margins"}) and its largest position error [m]."""
    cfg = qf.SimConfig(controller="se3", horizon=horizon, log_every=10, actuators="motors", drag=True)
    problems = MINE.check(cfg.dt)
    if problems:
        raise SystemExit("; ".join(problems))
    params = qf.Params.for_vehicle(MINE)  # mass, inertia, mixer, motor limits; the built-in gains scaled to it
    scen = for_vehicle(qf.scenarios.nofault(), MINE.name)  # no payload
    scen = with_reference(scen, trajectories.circle(radius=1.0, altitude=1.0, period=8.0))
    scen = qf.pytree.replace(scen, motor_fault=qf.faults.with_step(no_motor_fault(), 0, severity=0.3, t0=0.5 * horizon))
    rec = qf.simulate(scen, params, cfg, key=0)
    verdict = run_margins(rec, scen, params, cfg)
    worst = float(np.max(np.linalg.norm(rec.e_pos, axis=-1)[rec.t > 2.0], initial=0.0))
    print(f"{MINE.name}: {'requirements held' if verdict['held'] else 'FAILED'} (smallest margin "
          f"{verdict['margin_min']:.3f}); largest position error after 2 s {100 * worst:.1f} cm")
    return {**verdict, "worst_error": worst}


if __name__ == "__main__":
    main()
