"""The gradient through the closed loop against central finite differences (float64, 0.2 s)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadftc_jax.tune.engine import loss_and_grad
from quadftc_jax.tune.objective import aggregate
from quadftc_jax.tune.reparam import to_gains


@pytest.mark.parametrize("problem", ["tiny_problem", "tiny_digital_pid_problem"])
def test_gradient_matches_central_differences_for_every_gain(problem, request):
    """Start 0 of the fixture's K = 2 starts (the program the training tests and the CLI runs compile): the
    ANFTSMC's coupled space in the continuous loop, and the example PID plug-in in its declared log-uniform
    box flown at 500 Hz by the sampled-data loop (the gradient through the held commands)."""
    check_against_differences(request.getfixturevalue(problem))


def check_against_differences(p, floor: float = 1e-3):
    """d loss / d u of start 0 against central differences of the deployed-sign-free loss, every gain and
    channel; the perturbed losses are flown as one batch of gain sets (one forward call, not one each)."""
    cfg = p.cfg_at(0)
    with jax.enable_x64(True):
        one = jnp.asarray(1.0, jnp.float64)
        out = loss_and_grad(p.u0, one, p.data, p.train, cfg, p.spec, p.reqs, p.tc.space)
        assert bool(np.all(np.asarray(out.ok))), "a run had a non-finite gradient"
        u0 = {k: v[0] for k, v in p.u0.items()}  # start 0
        h = 1e-5
        points = [(name, i, sgn) for name in out.grad for i in range(u0[name].size) for sgn in (1.0, -1.0)]
        gains = [to_gains(p.tc.space, {**u0, name: u0[name].at[i].add(sgn * h)}, p.data.base, p.data.bounds)
                 for name, i, sgn in points]
        costs = p.run(gains, p.train, cfg).costs  # (points, B)
        losses = {pt: float(aggregate(jnp.asarray(c), p.spec)) for pt, c in zip(points, costs, strict=True)}
        for name, g in out.grad.items():
            g = np.asarray(g)[0]
            fd = np.array([(losses[(name, i, 1.0)] - losses[(name, i, -1.0)]) / (2 * h) for i in range(g.size)])
            assert np.any(fd != 0), name
            err = np.abs(g - fd) / np.maximum(np.abs(fd), floor * np.max(np.abs(fd)))
            assert np.all(err < 1e-2), (name, g, fd)
