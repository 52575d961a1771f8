"""DeviceRunner gives the same numbers as one call on the whole batch, whatever the split."""

import jax
import jax.numpy as jnp
import numpy as np

from quadftc_jax import Params, SimConfig, scenarios
from quadftc_jax.parallel import DeviceRunner
from quadftc_jax.pytree import cast_floats
from quadftc_jax.sim import rollout_batch


def test_device_runner_matches_one_call_with_uneven_split():
    B = 5
    cfg = SimConfig(horizon=0.05, log_every=5, controller="asmc")
    bt = lambda x: jnp.broadcast_to(x, (B,) + jnp.shape(x))
    p = jax.tree_util.tree_map(bt, cast_floats(Params.paper(), jnp.float32))
    s = jax.tree_util.tree_map(bt, cast_floats(scenarios.paper(), jnp.float32))
    keys = jax.random.split(jax.random.key(1), B)
    want, _ = jax.jit(rollout_batch, static_argnums=3)(p, s, keys, cfg)
    # two "devices" (the same CPU device twice when only one exists): shards of 3 and 2 (+1 pad)
    runner = DeviceRunner(lambda a, b, k, c: rollout_batch(a, b, k, c)[0], devices=jax.local_devices()[:1] * 2,
                          static=(cfg,))
    got = runner(p, s, keys)
    runner.close()
    for a, b in zip(want, got):
        np.testing.assert_array_equal(np.asarray(a), b)


def test_device_runner_keeps_float64_in_its_threads():
    with jax.enable_x64(True):
        runner = DeviceRunner(lambda a: a * 2.0)
        out = runner(jnp.ones(3, jnp.float64))
        runner.close()
    assert out.dtype == np.float64
