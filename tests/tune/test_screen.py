"""train.screen: random gain sets screened on the training runs, the best re-flown on the validation set, the
best of those by validation are the K starts, and every screened run is charged to the gradient's budget."""

import json

import numpy as np
import pytest

from quadftc_jax.formats.config import ConfigError
from quadftc_jax.tune import problem, tconfig
from quadftc_jax.tune.loop import init_state, make_optimizer, train
from quadftc_jax.tune.problem import FINALISTS, _grouped, build
from quadftc_jax.tune.reparam import _u, z_from_gains

from .conftest import TINY


def _with(**train):
    return {**TINY, "train": {**TINY["train"], **train}}


def test_the_starts_are_the_best_screened_sets_by_validation_and_their_runs_are_charged(tmp_path, monkeypatch):
    p = build(tconfig.from_dict(_with(screen=5)))
    sc, K = p.screen, p.K
    assert sc["sets"] == 5 and sc["finalists"] == min(FINALISTS * K, 6) and len(sc["starts"]) == K
    assert sc["runs"] == p.screen_runs == 6 * p.n_runs + sc["finalists"] * p.val.n
    # the record's costs are the sets' own: re-fly each start's gains
    starts = [p.gains({n: np.asarray(v)[k] for n, v in p.u0.items()}) for k in range(K)]
    np.testing.assert_allclose(p.agg(p.run(starts, p.train, p.cfg_train_final).costs),
                               [s["train"] for s in sc["starts"]], rtol=1e-6)
    np.testing.assert_allclose(p.agg(p.run(starts, p.val, p.cfg_full).costs),
                               [s["validation"] for s in sc["starts"]], rtol=1e-6)
    assert [s["validation"] for s in sc["starts"]] == sorted(s["validation"] for s in sc["starts"])
    # each start is the box point of the set it names (set i >= 1: the i-th draw of the screen's generator)
    rng = np.random.default_rng(np.random.SeedSequence([int(p.tc.train_spec.seed), 5]))
    z0 = z_from_gains(p.tc.space, p.tc.base, p.bounds)
    zs = [z0] + [_grouped(rng, z0) for _ in range(5)]
    for k, s in enumerate(sc["starts"]):
        for n in p.tc.free:
            np.testing.assert_allclose(np.asarray(p.u0[n])[k], _u(zs[s["set"]][n]), rtol=1e-9)
    # the same config screens the same sets; step 0 of the budget is the screen's runs
    again = build(tconfig.from_dict(_with(screen=5)))
    assert again.screen == sc
    # a tune folder's screen.json: written, then read back (nothing flown) for the same config only
    cache = tmp_path / "screen.json"
    first = build(tconfig.from_dict(_with(screen=5)), str(cache))
    assert first.screen == sc and json.loads(cache.read_text())["fingerprint"] == p.tc.fingerprint()
    flown, real = [], problem._screen
    monkeypatch.setattr(problem, "_screen", lambda q: flown.append(q) or real(q))
    read = build(tconfig.from_dict(_with(screen=5)), str(cache))
    assert not flown and read.screen == sc
    for n in p.u0:
        assert np.array_equal(np.asarray(read.u0[n]), np.asarray(p.u0[n]))
    other = build(tconfig.from_dict(_with(screen=4)), str(cache))  # another config: flown, and the file replaced
    assert len(flown) == 1 and other.screen["sets"] == 4
    assert json.loads(cache.read_text())["fingerprint"] == other.tc.fingerprint()
    opt = make_optimizer("adam", 0.05, "constant", 1, 1.0)
    st = train(init_state(opt, p.u0), opt, p, 1, 1.0, 0, 2, stream=None)
    assert st.history[0]["runs"] == pytest.approx(p.screen_runs + K * p.n_runs * 2)


@pytest.mark.parametrize("train, match", [({"screen": -1}, "train.screen"), ({"screen": 1.5}, "train.screen"),
                                          ({"screen": 4, "start_spread": 0.1}, "start_spread applies only"),
                                          ({"screen": 1, "starts": 3}, "fewer gain sets than train.starts")])
def test_bad_screens_are_refused_naming_the_field(train, match):
    with pytest.raises(ConfigError, match=match):
        tconfig.from_dict(_with(**train))

