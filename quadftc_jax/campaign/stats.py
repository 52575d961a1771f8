"""Statistics of pass/fail outcomes: binomial confidence intervals and the exact McNemar test
(scipy.stats: its exact binomial machinery rather than a hand-written beta quantile)."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (NaN, NaN for n = 0); exactly 0 at k = 0 and 1 at
    k = n (the closed form leaves a rounding residue there, e.g. 5.6e-17)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (0.0 if k == 0 else max(0.0, mid - half), 1.0 if k == n else min(1.0, mid + half))


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of k/n: never narrower than the truth, [0, x] at k = 0."""
    if n == 0:
        return (math.nan, math.nan)
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="exact")
    return (float(ci.low), float(ci.high))


def rate(ok: np.ndarray) -> dict:
    """Pass count, rate and both 95 % intervals of a boolean array."""
    k, n = int(np.sum(ok)), int(np.size(ok))
    return {"n": n, "passed": k, "rate": k / n if n else None, "wilson95": list(wilson(k, n)),
            "clopper_pearson95": list(clopper_pearson(k, n))}


def mcnemar(a: np.ndarray, b: np.ndarray) -> dict:
    """Paired outcomes of two controllers on the same runs and the exact (binomial) McNemar test:
    under H0 the discordant runs split 50/50; p is two-sided (1 when there is no discordant run)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    n = only_a + only_b
    p = 1.0 if n == 0 else float(stats.binomtest(only_a, n, 0.5).pvalue)
    return {"both": int(np.sum(a & b)), "only_first": only_a, "only_second": only_b,
            "neither": int(np.sum(~a & ~b)), "mcnemar_p": p}
