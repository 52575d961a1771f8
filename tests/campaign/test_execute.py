"""run_chunk shares the params groups a campaign does not vary (in_axes None) and batches the others."""

import numpy as np

from quadftc_jax import campaign
from quadftc_jax.campaign.execute import run_chunk
from quadftc_jax.params import Params


def test_varied_gains_batched_give_the_shared_numbers_when_every_run_draws_the_same_value():
    """k1 varied over a one-value choice (the paper's 0.1): nftsm goes batched, yet every metric is
    the one of the campaign that varies nothing (all params shared), to float32 rounding."""
    base = {"campaign": {"runs": 3, "controllers": ["anftsmc"]}, "sim": {"horizon": 0.1}}
    vary = {**base, "vary": {"gains": {"nftsm": {"k1": {"z": {"dist": "choice", "values": [0.1]}}}}}}
    idx = np.arange(3)
    shared = run_chunk(campaign.from_dict(base), Params.paper(), "anftsmc", idx, 4)
    batched = run_chunk(campaign.from_dict(vary), Params.paper(), "anftsmc", idx, 4)
    assert shared.keys() == batched.keys()
    for k in shared:
        a, b = np.asarray(shared[k], np.float64), np.asarray(batched[k], np.float64)
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-6, err_msg=k)
