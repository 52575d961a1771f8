"""Gradient-free baseline at the same simulation budget: Optuna's TPE sampler (multivariate) over the box
coordinates z in [0, 1] of the free gains (``reparam``), started from the initial gains.

Why Optuna: a well-kept, widely used black-box optimiser with an ask/tell interface (so the closed-loop
evaluation stays ours, batched and jitted), seeded and reproducible; its TPE is one of the two methods the
issue names, and it needs no JAX-version coupling (evosax pins its own JAX stack). Optional extra ``tune``.
"""

from __future__ import annotations

import numpy as np


def _optuna():
    try:
        import optuna
    except ImportError as e:  # pragma: no cover - the `tune` extra installs it
        raise ValueError("gradient_free.method = \"tpe\" needs Optuna: pip install 'quadftc-jax[tune]' "
                         "(or set gradient_free.method = \"none\")") from e
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def tpe(evaluate, z0: dict, n_trials: int, seed: int, on_trial=None):
    """Minimise ``evaluate(z) -> float`` over z (dict of name -> array in [0, 1]) with ``n_trials`` trials.

    The first trial is ``z0`` (the initial gains). Returns (best z, list of (trial, cost, best so far)).
    A non-finite cost is told to Optuna as a failed trial.
    """
    optuna = _optuna()
    shapes = {n: np.shape(v) for n, v in z0.items()}
    study = optuna.create_study(direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=seed, multivariate=True))
    study.enqueue_trial({f"{n}_{i}": float(np.clip(v.ravel()[i], 0.0, 1.0)) for n, v in z0.items()
                         for i in range(v.size)})
    history, best, best_z = [], np.inf, z0
    for k in range(n_trials):
        trial = study.ask()
        z = {n: np.array([trial.suggest_float(f"{n}_{i}", 0.0, 1.0) for i in range(int(np.prod(s)))]).reshape(s)
             for n, s in shapes.items()}
        c = float(evaluate(z))
        if np.isfinite(c):
            study.tell(trial, c)
            if c < best:
                best, best_z = c, z
        else:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
        history.append((k, c if np.isfinite(c) else None, best))
        if on_trial is not None:
            on_trial(k, c, best)
    return best_z, history
