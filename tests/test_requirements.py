"""Requirements: parsing, exact margins on hand-made logs, the smooth form's limit and its gradient."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from quadftc_jax import Params, SimConfig
from quadftc_jax.formats.config import ConfigError
from quadftc_jax.loop.sim import Record, rollout
from quadftc_jax.model import scenarios
from quadftc_jax.pytree import cast_floats
from quadftc_jax.verdicts import requirements
from quadftc_jax.verdicts.requirements import DEFAULT, build, margins

T, DT, H = 1001, 0.01, 10.0  # samples, log step [s], horizon [s]; the nofault scenario's load changes at 5 s


def _record(**over):
    t = np.arange(T) * DT
    z3, z = np.zeros((T, 3)), np.zeros(T)
    f = {
        "t": t,
        "pos": z3,
        "vel": z3,
        "att": z3,
        "omega": z3,
        "e_pos": z3,
        "e_att": z3,
        "att_ref": z3,
        "att_des": np.zeros((T, 2)),
        "U": z3,
        "Uz": z,
        "U_R": z3,
        "sigma": np.ones((T, 6)),
        "sigma_hat": np.ones((T, 6)),
        "m": z + 4,
        "m_hat": z3 + 4,
        "J": z3 + 0.1,
        "J_hat": z3 + 0.1,
        "mu": z3 + 1.0,
        "S": np.zeros((T, 6)),
        "d": np.zeros((T, 6)),
        "d_hat": np.zeros((T, 6)),
        "alive": np.ones(T, bool),
        "sigma_mon": np.ones((T, 6)),
        "f_cmd": np.full((T, 4), 10.0),
        "f_motor": z3,
        "sat": np.zeros(T, bool),
    }
    f.update(over)
    return Record(**{k: jnp.asarray(v) for k, v in f.items()})


def _m(rec, reqs=DEFAULT, temp=0.0):
    p = Params.paper()
    m = margins(rec, cast_floats(scenarios.nofault(), jnp.float32), p.ppf, p.actuators, H, reqs, temp)
    return dict(zip(reqs.names, np.asarray(m.value), strict=True)), float(m.min)


def test_defaults_and_overrides():
    assert DEFAULT.names == ("tracking", "recovery", "attitude", "altitude_loss", "tilt", "finite", "actuators")
    r = build({"tracking": {"band": 0.1}, "ppf": {"enabled": True}, "tilt": {"enabled": False}})
    assert r.get("tracking")["band"] == 0.1 and "ppf" in r.names and "tilt" not in r.names
    assert r.as_dict()["tilt"] == {"enabled": False, "max_deg": 45.0}
    assert hash(r) == hash(build({"tracking": {"band": 0.1}, "ppf": {"enabled": True}, "tilt": {"enabled": False}}))


@pytest.mark.parametrize(
    "table, field",
    [
        ({"trackng": {}}, "requirements.trackng"),
        ({"tracking": {"bnd": 1}}, "requirements.tracking.bnd"),
        ({"tracking": {"band": -1}}, "requirements.tracking.band"),
        ({"tracking": {"band": "x"}}, "requirements.tracking.band"),
        ({"tracking": {"band": float("inf")}}, "requirements.tracking.band"),
        ({"actuators": {"max_fraction": 2}}, "requirements.actuators.max_fraction"),
        ({"tilt": {"enabled": 1}}, "requirements.tilt.enabled"),
        ({"tilt": 3}, "requirements.tilt"),
        (5, "requirements"),
        ({n: {"enabled": False} for n in requirements.DEFAULTS}, "requirements"),
    ],
)
def test_bad_tables_are_refused_naming_the_field(table, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        build(table)


def test_exact_margins_by_hand():
    t = np.arange(T) * DT
    e = np.zeros((T, 3))
    e[:, 0] = 0.05  # |e| = 0.05 everywhere: tracking 1 - 0.05 / 0.2 = 0.75
    e[(t >= 5.2) & (t < 5.5), 0] = 0.5  # inside the load event's exclusion window: neither requirement sees it
    e[(t >= 9.0) & (t < 9.1), 0] = 0.3  # after it: tracking and recovery 1 - 0.3 / 0.2 = -0.5
    e[(t >= 6.0) & (t < 6.1), 2] = -0.15  # 0.15 m below the reference: altitude loss 1 - 0.15 / 0.3 = 0.5
    att = np.zeros((T, 3))
    att[(t >= 1.0) & (t < 1.5), 1] = np.radians(22.5)  # tilt 1 - 22.5 / 45 = 0.5
    e_att = np.zeros((T, 3))
    e_att[(t >= 2.0) & (t < 2.5), 0] = 1.0  # before the attitude requirement's 3 s settling: ignored
    e_att[(t >= 7.0) & (t < 7.1), 2] = 0.05  # attitude 1 - 0.05 / 0.2 = 0.75
    f = np.full((T, 4), 10.0)
    f[:50, 1] = 25.0  # 50 of 1001 samples above f_max = 20 N: actuators 1 - (50 / 1001) / 0.1
    m, lo = _m(_record(e_pos=e, att=att, e_att=e_att, f_cmd=f))
    want = {"tracking": -0.5, "recovery": -0.5, "attitude": 0.75, "altitude_loss": 0.5, "tilt": 0.5, "finite": 1.0,
            "actuators": 1 - 50 / 1001 / 0.1}
    assert m == pytest.approx(want, abs=1e-5) and lo == pytest.approx(-0.5)


def test_a_motor_fault_opens_an_event_window():
    """A motor's fault onset is an event like a channel fault's: recovery and altitude_loss read its window and
    tracking excludes [t0, t0 + exclude) after it (the by-hand run above, with the load held and a motor fault at
    5.5 s: the 0.3 m error at 9 s is inside recovery's window, the 0.5 m one at 6 s inside tracking's exclusion)."""
    from quadftc_jax.model.actuators import no_motor_fault
    from quadftc_jax.model.faults import with_step
    from quadftc_jax.model.payload import constant_load

    t = np.arange(T) * DT
    e = np.zeros((T, 3))
    e[(t >= 6.0) & (t < 6.3), 0] = 0.5
    e[(t >= 9.0) & (t < 9.1), 0] = 0.3
    p = Params.paper()
    calm = dataclasses.replace(scenarios.nofault(), load=constant_load(2.0))
    rec = _record(e_pos=e)

    def m(scen):
        out = margins(rec, cast_floats(scen, jnp.float32), p.ppf, p.actuators, H, DEFAULT, 0.0)
        return dict(zip(DEFAULT.names, np.asarray(out.value), strict=True))

    none, fault = m(calm), m(dataclasses.replace(calm, motor_fault=with_step(no_motor_fault(), 1, 0.3, 5.5)))
    assert np.isnan(none["recovery"]) and np.isnan(none["altitude_loss"]) and none["tracking"] == pytest.approx(-1.5)
    assert fault["recovery"] == pytest.approx(-0.5) and fault["altitude_loss"] == pytest.approx(1.0)
    assert fault["tracking"] == pytest.approx(-0.5)  # the 0.5 m error is inside the exclusion after the fault


def test_finite_ppf_and_requirements_that_do_not_apply():
    alive = np.arange(T) * DT < 8.0
    r = build({"ppf": {"enabled": True}, "recovery": {"within": 20.0}})
    e = np.zeros((T, 3))
    e[100, 1] = -0.9  # ratio 0.9 against mu = 1, kappa_l = 1
    m, lo = _m(_record(alive=alive, e_pos=e), r)
    assert m["finite"] == pytest.approx(-0.2)  # 2 s of the 10 s run lost
    assert m["ppf"] == pytest.approx(0.1, abs=1e-6)
    assert np.isnan(m["recovery"])  # its window starts after the horizon: does not apply, counts as held
    assert lo == pytest.approx(-0.2)


def test_smooth_margins_tend_to_the_exact_ones_from_below():
    t = np.arange(T) * DT
    e = np.stack([0.05 + 0.1 * np.sin(3 * t) ** 2, 0.02 * np.cos(t), -0.1 * np.sin(0.7 * t)], 1)
    f = 10.0 + 12.0 * np.sin(2 * t)[:, None] * np.array([1, -1, 0.5, 0])
    rec = _record(e_pos=e, e_att=0.5 * e, att=0.5 * e, f_cmd=f)
    exact, lo = _m(rec)
    gaps = []
    for temp in (0.1, 0.01, 0.001):
        smooth, slo = _m(rec, temp=temp)
        gaps.append(max([abs(smooth[k] - exact[k]) for k in exact] + [abs(slo - lo)]))
        for k in exact:
            if k not in ("finite", "actuators"):  # soft-mins: a lower bound within temp log T
                assert exact[k] - temp * np.log(T) - 1e-6 <= smooth[k] <= exact[k] + 1e-6, (k, temp)
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 0.01, gaps


def test_the_smooth_margin_has_a_finite_gradient_on_a_paper_run():
    """d(smooth smallest margin)/d(gains) through a short paper run (ASMC, tanh sign, 0.6 s, 5 ms steps: the
    margins do not depend on the controller; the tuner's and the search's own tests cover the ANFTSMC and
    observer paths), and d/d(logged signals). Every step logged: the program holds the step alone, without the
    separate Record evaluation that a log_every > 1 block adds."""
    cfg = SimConfig(controller="asmc", horizon=0.6, dt=0.005, log_every=1, estimator="none")
    scen = cast_floats(scenarios.paper(), jnp.float32)
    params = cast_floats(Params.paper(), jnp.float32)
    reqs = build({"tracking": {"settle": 0.3}, "attitude": {"settle": 0.3}})
    smooth = lambda rec, p: margins(rec, scen, p.ppf, p.actuators, cfg.horizon, reqs, temp=0.02).min
    sig = ("e_pos", "e_att", "att", "f_cmd")

    def loss(gains):
        p = dataclasses.replace(params, asmc=gains)
        rec = rollout(p, scen, jax.random.key(0), cfg)[0]
        return smooth(rec, p), rec

    (val, rec), g = jax.jit(jax.value_and_grad(loss, has_aux=True))(params.asmc)  # rec: the run at the paper gains
    g_rec = jax.jit(jax.grad(lambda xs: smooth(rec._replace(**dict(zip(sig, xs, strict=True))), params)))(
        tuple(getattr(rec, k) for k in sig))
    for tree in (g, g_rec):
        leaves = [
            np.asarray(x) for x in jax.tree_util.tree_leaves(tree) if np.issubdtype(np.asarray(x).dtype, np.floating)
        ]
        assert all(np.all(np.isfinite(x)) for x in leaves) and any(np.any(x != 0) for x in leaves)
    assert np.isfinite(float(val))
