"""The optax loop: a few steps lower the loss, K starts in one program equal K separate optimisations,
non-finite steps are skipped, resume is bit-for-bit."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadftc_jax.tune.loop import init_state, load_checkpoint, make_optimizer, save_checkpoint, train


def _opt(p, steps=4):
    o = p.tc.optimizer
    return make_optimizer(o["name"], o["learning_rate"], o["schedule"], steps, o["clip_norm"])


def _leaves(st):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves((st.u, st.opt_state))]


def test_a_few_steps_lower_the_training_loss(tiny_problem):
    p = tiny_problem
    with jax.enable_x64(True):
        opt = _opt(p)
        st = train(init_state(opt, p.u0), opt, p, 4, 1.0, 0, 2, stream=None)
    losses = np.array([h["loss"] for h in st.history])  # (steps, K)
    assert np.all(losses[-1] < losses[0])
    assert not st.skipped and all(max(h["bad_runs"]) == 0 for h in st.history)  # no NaN gradient on any run


def test_starts_in_one_program_equal_separate_optimisations(tiny_problem):
    """vmap over the starts (with per-start gradient clipping and optimiser state) changes nothing: start k
    of the K-start program follows the same iterates whatever the other start is (here: start k again),
    so each start is its own optimisation. The same 2-start program throughout: one compile."""
    p = tiny_problem
    assert p.K == 2
    with jax.enable_x64(True):
        opt = _opt(p, 2)
        both = train(init_state(opt, p.u0), opt, p, 2, 2.0, 1, 2, stream=None)
        for k in range(2):
            twin = p.__class__(**{**p.__dict__, "u0": {n: v[np.array([k, k])] for n, v in p.u0.items()}})
            alone = train(init_state(opt, twin.u0), opt, twin, 2, 2.0, 1, 2, stream=None)
            for n in p.u0:
                np.testing.assert_allclose(np.asarray(both.u[n])[k], np.asarray(alone.u[n])[0], rtol=1e-10, atol=1e-12)
            assert any(not np.array_equal(np.asarray(both.u[n])[k], np.asarray(p.u0[n])[k]) for n in p.u0)  # it moved


def test_resume_is_bit_for_bit(tiny_problem, tmp_path):
    p = tiny_problem
    path = str(tmp_path / "checkpoint.npz")
    with jax.enable_x64(True):
        opt = _opt(p)
        fresh = lambda: init_state(opt, p.u0)
        straight = train(fresh(), opt, p, 4, 2.0, 2, 2, stream=None)
        first = train(fresh(), opt, p, 2, 2.0, 2, 2, stream=None)
        save_checkpoint(path, first, "fp")
        with pytest.raises(ValueError, match="different tune config"):
            load_checkpoint(path, fresh(), "other")
        resumed = train(load_checkpoint(path, fresh(), "fp"), opt, p, 4, 2.0, 2, 2, stream=None)
    for a, b in zip(_leaves(straight), _leaves(resumed), strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert [h["loss"] for h in straight.history] == [h["loss"] for h in resumed.history]


def test_non_finite_steps_are_skipped_and_never_written(tiny_problem):
    """Five non-finite steps in a row stop training early, saying why, with the iterate untouched; the
    checkpoint of the stop does not train again when resumed."""
    p = tiny_problem
    saved = []
    with jax.enable_x64(True):
        bad = p.__class__(**{**p.__dict__, "data": p.data._replace(weights=p.data.weights.at[0].set(jnp.nan))})
        opt = _opt(p)
        st = train(init_state(opt, p.u0), opt, bad, 10, 1.0, 0, 2, checkpoint=saved.append, checkpoint_every=3,
                   stream=None)
        assert st.skipped == [0, 1, 2, 3, 4] and st.step == 5 and saved[-1] is st
        assert re.fullmatch(r"training stopped at step 5 of 10: .*with 0% of the training runs crashed.*"
                            r"learning_rate.*", st.info["stopped"])
        for a, b in zip(jax.tree_util.tree_leaves(st.u), jax.tree_util.tree_leaves(p.u0), strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b))
        assert train(st, opt, bad, 10, 1.0, 0, 2, stream=None).step == 5


@pytest.mark.parametrize("kw, match", [({"name": "adamx"}, "optimizer.name"), ({"name": "sgd", "learning_rate": -1.0},
                                                                               "learning_rate"),
                                       ({"schedule": "step"}, "schedule")])
def test_bad_optimiser_settings(kw, match):
    args = {"name": "adam", "learning_rate": 0.1, "schedule": "constant", "steps": 3, "clip_norm": 1.0, **kw}
    with pytest.raises(ValueError, match=match):
        make_optimizer(**args)


@pytest.mark.parametrize("name", ["adam", "sgd", "lion", "adamw"])
def test_any_optax_optimiser_by_name(name):
    opt = make_optimizer(name, 0.1, "cosine", 10, 1.0)
    u = {"k1": jnp.ones(6)}
    upd, _ = opt.update({"k1": jnp.ones(6)}, opt.init(u), u)
    assert np.all(np.asarray(upd["k1"]) < 0)
