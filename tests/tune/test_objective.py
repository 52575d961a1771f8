"""The cost terms of one run on hand-made records: a crash (divergence, tilt, funnel edge) pays the crash term
and zeroes the samples from the crash on, so a diverging run's cost stays finite."""

from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

from quadftc_jax import Params
from quadftc_jax.tune.objective import TERMS, ObjectiveSpec, terms

T = 10


def _rec(e_x=None, phi=None):
    """A float32 record of T samples, 0.1 s apart: position error e_x [m] on x, roll phi [rad], mu = 1."""
    z3 = np.zeros((T, 3), np.float32)
    e_pos = z3.copy()
    e_pos[:, 0] = 0.01 if e_x is None else e_x
    att = z3.copy()
    att[:, 0] = 0.0 if phi is None else phi
    return SimpleNamespace(t=jnp.arange(T, dtype=jnp.float32) * 0.1, alive=jnp.ones(T, bool), e_pos=jnp.asarray(e_pos),
                           e_att=jnp.asarray(z3), U_R=jnp.asarray(z3 + 0.1), Uz=jnp.full(T, 40.0, jnp.float32),
                           att=jnp.asarray(att), mu=jnp.ones((T, 3), jnp.float32))


def _terms(rec):
    ppf = Params.paper().ppf
    return dict(zip(TERMS, np.asarray(terms(rec, ppf, 1.0, ObjectiveSpec(), jnp.float32(0.6))).tolist()))


def test_a_clean_run_pays_no_crash_and_counts_every_sample():
    t = _terms(_rec())
    assert t["crash"] == 0.0 and t["pos"] == pytest.approx(1e-4)


@pytest.mark.parametrize("case", ["diverges", "tilts", "leaves the funnel"])
def test_a_crash_pays_and_zeroes_the_samples_from_it_on(case):
    """From sample 4 on: an error of 1e30 m (its square overflows float32), a roll of 80 deg (back to level
    after one sample), or an error at the funnel's edge (r = 1)."""
    e = np.full(T, 0.01, np.float32)
    phi = np.zeros(T, np.float32)
    if case == "diverges":
        e[4:] = 1e30
    elif case == "tilts":
        phi[4] = np.radians(80.0)
    else:
        e[4] = Params.paper().ppf.kappa_u[0]
    t = _terms(_rec(e, phi))
    assert all(np.isfinite(v) for v in t.values()), t
    assert t["crash"] == 1.0
    assert t["pos"] == pytest.approx(4 * 1e-4 / T)  # samples 0-3 only
    assert t["effort"] == pytest.approx(4 * 0.03 / T)


def test_track_from_averages_the_tracking_terms_over_the_later_samples_only():
    """objective.track_from = 0.5 s: pos is the mean of |e_pos|^2 over t >= 0.5 s (the campaign's RMS window),
    a large start transient (samples 0-4) does not count; effort still averages every sample."""
    e = np.full(T, 0.01, np.float32)
    e[:5] = 0.5
    ppf = Params.paper().ppf
    spec = ObjectiveSpec(track_from=0.5)
    t = dict(zip(TERMS, np.asarray(terms(_rec(e), ppf, 1.0, spec, jnp.float32(0.6))).tolist()))
    assert t["pos"] == pytest.approx(1e-4) and t["effort"] == pytest.approx(0.03)
    assert _terms(_rec(e))["pos"] == pytest.approx((5 * 0.25 + 5 * 1e-4) / T)
