"""The gradient through the closed loop against central finite differences (float64, 0.2 s)."""

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax.tune.engine import loss_and_grad
from quadftc_jax.tune.objective import aggregate
from quadftc_jax.tune.reparam import to_gains


def test_gradient_matches_central_differences_for_every_gain(tiny_problem):
    p = tiny_problem
    with jax.enable_x64(True):
        one = jnp.asarray(1.0, jnp.float64)
        out = loss_and_grad(p.u0, one, p.data, p.scen, p.keys, p.cfg, p.spec)
        assert bool(np.all(np.asarray(out.ok))), "a run had a non-finite gradient"

        def loss(u):
            return float(aggregate(jnp.asarray(p.run(to_gains(u, p.data.params.nftsm, p.data.bounds),
                                                     p.train_set, p.cfg).costs), p.spec))

        h = 1e-5
        for name, g in out.grad.items():
            g = np.asarray(g)
            fd = np.zeros_like(g)
            for i in range(g.size):
                for sgn in (1.0, -1.0):
                    u = dict(p.u0)
                    u[name] = p.u0[name].at[i].add(sgn * h)
                    fd[i] += sgn * loss(u) / (2 * h)
            assert np.any(fd != 0), name
            err = np.abs(g - fd) / np.maximum(np.abs(fd), 1e-3 * np.max(np.abs(fd)))
            assert np.all(err < 1e-2), (name, g, fd)
