"""A gradient through the whole closed loop: d (mean squared position error) / d (SE(3) position gain scale),
by jax.grad through ``rollout`` (float64), checked against a central finite difference.

    python examples/gradient_through_loop.py      # 5 s of the paper's scenario
"""

import jax
import jax.numpy as jnp

import quadftc_jax as qf


def main(horizon: float = 5.0, scale: float = 1.0, h: float = 1e-4) -> dict:
    """{"grad": d cost / d scale, "finite_difference": the same by central differences, "cost": at ``scale``}."""
    cfg = qf.SimConfig(controller="se3", horizon=horizon, log_every=10, dtype="float64")
    scen, params = qf.scenarios.paper(), qf.Params.paper()
    qf.simulate(scen, params, cfg, key=0)  # validates the inputs once (the pure rollout does not)

    with jax.enable_x64(True):
        p64, s64 = qf.pytree.cast_floats(params, jnp.float64), qf.pytree.cast_floats(scen, jnp.float64)
        key = jax.random.key(0)

        def cost(k):  # the position gains k_x, k_v scaled by k
            g = qf.pytree.replace(p64.se3, k_x=k * p64.se3.k_x, k_v=k * p64.se3.k_v)
            rec, _ = qf.rollout(qf.pytree.replace(p64, se3=g), s64, key, cfg)
            return jnp.mean(jnp.sum(rec.e_pos**2, axis=-1))

        c, g = jax.jit(jax.value_and_grad(cost))(jnp.float64(scale))
        f = jax.jit(cost)
        fd = (f(scale + h) - f(scale - h)) / (2 * h)
    print(f"cost {float(c):.6g} m^2; d cost / d scale: gradient {float(g):.6g}, finite difference {float(fd):.6g}")
    return {"cost": float(c), "grad": float(g), "finite_difference": float(fd)}


if __name__ == "__main__":
    main()
