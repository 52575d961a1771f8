"""A tuning problem: the base run, the training and held-out sets, the static configs and the arrays."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..params import SimConfig, validate_config, validate_params
from ..pytree import cast_floats, replace
from ..scenarios import Scenario
from ..sim import validate_start
from .engine import Data, evaluate, repeat_gains
from .objective import TERMS
from .reparam import check_bounds, from_gains, to_gains
from .sampler import ScenarioSet, disjoint, sample
from .tconfig import TuneConfig


@dataclasses.dataclass
class Problem:
    tc: TuneConfig
    cfg: SimConfig  # training: smooth surrogate, training horizon, remat
    cfg_deployed: SimConfig  # training horizon, the deployed sign and plain powers (TPE and progress checks)
    cfg_eval: dict  # {"deployed": SimConfig, "exact": SimConfig} at the held-out horizon
    train_set: ScenarioSet
    heldout_set: ScenarioSet
    data: Data
    scen: Scenario  # training scenarios, cast, leading (B,) axis
    keys: jnp.ndarray  # (B,) PRNG keys
    spec: object
    u0: dict  # unconstrained coordinates of the initial gains
    bounds: dict  # free gain -> (lo, hi) float64 arrays

    @property
    def n_runs(self) -> int:
        return self.train_set.n

    @property
    def dtype(self):
        return self.cfg.jnp_dtype

    def gains(self, u):
        """Deployed gains (NFTSMGains, numpy float64) of an iterate."""
        with jax.enable_x64(True):
            g = to_gains({k: jnp.asarray(v, jnp.float64) for k, v in u.items()},
                         cast_floats(self.tc.params.nftsm, jnp.float64),
                         jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), self.bounds))
            return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), g)

    def cast(self, tree):
        return cast_floats(tree, self.dtype)

    def run(self, nftsm, sset: ScenarioSet, cfg: SimConfig, data: Data | None = None):
        """Forward evaluation of one gain set on every scenario of ``sset`` (EvalOut of numpy arrays)."""
        data = self.data if data is None else data
        with jax.enable_x64(self.cfg.dtype == "float64"):
            n = self.cast(nftsm)
            return evaluate(repeat_gains(n, sset.n), data, self.cast(sset.scen), sset.keys(), cfg, self.spec,
                            self.tc.train["chunk"])


def _check_set(tc: TuneConfig, sset: ScenarioSet, cfg: SimConfig, name: str):
    for i in range(sset.n):
        s = jax.tree_util.tree_map(lambda x, i=i: np.asarray(x)[i], sset.scen)
        try:
            validate_start(tc.params, s, cfg)
        except ValueError as e:
            raise ValueError(f"{name} scenario {i}: {e}") from e


def build(tc: TuneConfig) -> Problem:
    """Sample the sets, check everything, cast to the simulation dtype and compute the normalisers."""
    validate_params(tc.params)
    tr, ho = tc.train, tc.heldout
    base = tc.cfg
    cfg = replace(base, horizon=float(tr["horizon"]), sign=tr["sign"], pow_eps=float(tr["pow_eps"]),
                  remat=tr["remat"])
    cfg_dep = replace(base, horizon=float(tr["horizon"]), pow_eps=0.0, remat="none")
    h_eval = float(ho["horizon"]) or float(tr["horizon"])
    cfg_eval = {"deployed": replace(cfg_dep, horizon=h_eval), "exact": replace(cfg_dep, horizon=h_eval, sign="exact")}
    for c in (cfg, cfg_dep, *cfg_eval.values()):
        validate_config(c)
    train_set = sample(tc.scen, tc.sample, int(tr["seed"]), int(tr["n"]), "sample.")
    heldout_set = sample(tc.scen, tc.heldout_sample, int(ho["seed"]), int(ho["n"]), "heldout.sample.")
    if not disjoint(train_set, heldout_set):
        raise ValueError("held-out scenarios repeat training scenarios; change heldout.seed")
    _check_set(tc, train_set, cfg, "training")
    _check_set(tc, heldout_set, cfg_eval["deployed"], "held-out")
    try:
        bounds = check_bounds(tc.free, tc.bounds, tc.params.nftsm)
    except ValueError as e:
        raise ValueError(f"gains: {e}") from e
    u0 = from_gains(tc.params.nftsm, tc.free, bounds)
    dtype = cfg.jnp_dtype
    with jax.enable_x64(cfg.dtype == "float64"):
        data = Data(cast_floats(tc.params, dtype), jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), bounds),
                    jnp.asarray(tc.weights, dtype), jnp.ones(len(TERMS), dtype))
        u0 = {k: jnp.asarray(v, dtype) for k, v in u0.items()}
        p = Problem(tc, cfg, cfg_dep, cfg_eval, train_set, heldout_set, data, cast_floats(train_set.scen, dtype),
                    train_set.keys(), tc.spec, u0, bounds)
        # normalisers: the initial gains' mean terms on the training set, deployed sign (ppf and crash: 1)
        base_terms = p.run(tc.params.nftsm, train_set, cfg_dep).terms.mean(0)
        norm = np.ones(len(TERMS))
        norm[:4] = np.maximum(base_terms[:4], 1e-12)
        p.data = data._replace(norm=jnp.asarray(norm, dtype))
    return p
