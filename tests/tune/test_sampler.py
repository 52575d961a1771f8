"""Scenario sets: seeded, independent of the set size, and held-out disjoint from training."""

import numpy as np
import pytest

from quadftc_jax.scenarios import paper
from quadftc_jax.tune import tconfig
from quadftc_jax.tune.sampler import disjoint, sample

from .conftest import TINY


def test_scenario_i_depends_only_on_seed_and_i():
    a, b = sample(paper(), {}, 3, 3), sample(paper(), {}, 3, 5)
    assert a.draws == b.draws[:3]
    np.testing.assert_array_equal(a.seeds, b.seeds[:3])
    np.testing.assert_array_equal(np.asarray(a.scen.fault.t0), np.asarray(b.scen.fault.t0)[:3])


def test_heldout_is_disjoint_from_training(tiny_problem):
    tr, ho = tiny_problem.train_set, tiny_problem.heldout_set
    assert disjoint(tr, ho) and not disjoint(tr, tr)
    assert not set(tr.seeds) & set(ho.seeds)
    assert all(d not in tr.draws for d in ho.draws)


def test_sampled_faults_and_loads_follow_the_table():
    s = sample(paper(), {"fault_channels": ["z"], "fault_kinds": ["ramp"], "severity": [0.2, 0.3],
                         "rho0": [1.0, 1.2], "keep_base_faults": False}, 7, 6)
    assert {d["channel"] for d in s.draws} == {"z"}
    kind = np.asarray(s.scen.fault.kind)
    assert np.all(kind[:, 2] == 3) and np.all(np.delete(kind, 2, axis=1) == 0)
    assert np.all((np.asarray(s.scen.load.rho0) >= 1.0) & (np.asarray(s.scen.load.rho0) <= 1.2))


@pytest.mark.parametrize("change, match", [
    ({"heldout": {"seed": 0}}, "heldout.seed"),
    ({"train": {"n": 0}}, "empty"),
    ({"sample": {"severity": [0.5, 0.1]}}, "sample.severity"),
    ({"heldout": {"sample": {"fault_channels": ["w"]}}}, "heldout.sample.fault_channels"),
])
def test_bad_sets_are_refused(change, match):
    d = {**TINY, **{k: {**TINY.get(k, {}), **v} for k, v in change.items()}}
    with pytest.raises(ValueError, match=match):
        tconfig.from_dict(d)
