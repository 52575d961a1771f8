"""Proof by campaign: the held-out campaign flown with the initial and with the tuned gains (the same draws,
``campaign.run`` into DIR/heldout/initial and DIR/heldout/tuned, each resumable), then paired run by run:
success rates with Wilson and Clopper-Pearson 95 % intervals, the exact McNemar test on success, the
Wilcoxon signed-rank test on the smallest margin with its non-inferiority verdict (``margin_kept``: was
tracking bought with robustness margin?), RMS position error and crashes."""

from __future__ import annotations

import json
import math
import os

import numpy as np
from scipy import stats as sps

from quadftc_jax import campaign
from quadftc_jax.campaign import results, stats

SETS = ("initial", "tuned")


def toml_value(v) -> str:
    """A TOML value of a number (floats exactly, by repr), bool, string, list or dict (inline)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not isinstance(v, float) or math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(d: dict) -> str:
    """TOML text of a table of tables (one ``[section]`` per top-level key, values inline)."""
    lines = []
    for sec, t in d.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in t.items()]
        lines.append("")
    return "\n".join(lines)


def fly(spec, out: str, gains_paths: dict, chunk: int, resume: bool, progress: bool, controller: str) -> dict:
    """Fly the held-out campaign once per gain set into out/<name>; returns {name: runs.csv columns}.
    The campaign file is written to out/campaign.toml (``quadftc campaign`` can fly it again)."""
    os.makedirs(out, exist_ok=True)
    cpath = os.path.join(out, "campaign.toml")
    with open(cpath, "w") as f:
        f.write("# the held-out campaign of `quadftc tune` (fly it with --gains ../initial_gains.toml or "
                "../gains.toml)\n" + dumps(spec.raw))
    cols = {}
    for name, g in gains_paths.items():
        d = os.path.join(out, name)
        campaign.run(spec, d, config_path=cpath, gains_path=g, resume=resume and os.path.exists(d),
                     chunk=chunk or None, progress=progress)
        cols[name] = results.read_runs_csv(os.path.join(d, "runs.csv"))
        cols[name]["crash"] = _crashes(d, spec.runs, controller)
    return cols


def _crashes(d: str, runs: int, controller: str) -> np.ndarray:
    m = results.load_chunks(d, controller)
    order = np.argsort(m["run"], kind="stable")
    return np.asarray(m["crash"], bool)[order][:runs]


def _wilcoxon(diff: np.ndarray) -> float | None:
    diff = diff[np.isfinite(diff)]
    if not diff.size or not np.any(diff != 0):
        return 1.0 if diff.size else None
    return float(sps.wilcoxon(diff).pvalue)


MARGIN_DELTA = 0.01  # non-inferiority margin of the paired smallest-requirement-margin test (margin units)
MARGIN_ALPHA = 0.05  # its one-sided level: "no worse" is claimed at 95 % confidence


def margin_kept(ma: np.ndarray, mb: np.ndarray, delta: float = MARGIN_DELTA, alpha: float = MARGIN_ALPHA) -> dict:
    """Whether the tuned smallest margins ``mb`` are no worse than the initial ``ma`` (paired, same runs).

    Non-inferiority: one-sided Wilcoxon signed-rank test of H0 "median(mb - ma) <= -delta" against
    "> -delta" (``noninferior_p``); ``kept`` when it is rejected at ``alpha``. ``worse_p`` is the one-sided
    test of "median(mb - ma) < 0"; ``bought`` (tracking bought with margin) when that is significant at
    ``alpha``. Also the paired low quantiles (p1, p5, p10) of both, where the failures live."""
    d = (mb - ma)[np.isfinite(ma) & np.isfinite(mb)]

    def p_one(x, alternative):
        if not x.size:
            return None
        return 1.0 if not np.any(x != 0) else float(sps.wilcoxon(x, alternative=alternative).pvalue)

    ni, worse = p_one(d + delta, "greater"), p_one(d, "less")
    q = lambda m, k: float(np.nanpercentile(m, k)) if np.isfinite(m).any() else None
    return {"delta": delta, "alpha": alpha, "runs": int(d.size), "worse_runs": int(np.sum(d < 0)),
            "median_change": float(np.median(d)) if d.size else None,
            "noninferior_p": ni, "kept": bool(ni is not None and ni < alpha),
            "worse_p": worse, "bought": bool(worse is not None and worse < alpha),
            "quantiles": {f"p{k}": {"initial": q(ma, k), "tuned": q(mb, k)} for k in (1, 5, 10)}}


def paired(a: dict, b: dict) -> dict:
    """Paired comparison of two runs.csv column sets of the same runs (a: initial, b: tuned)."""
    if not np.array_equal(a["run"], b["run"]):
        raise RuntimeError("the two held-out campaigns do not hold the same runs")
    sa, sb = a["success"] > 0.5, b["success"] > 0.5
    ma, mb = a["margin_min"], b["margin_min"]
    ra, rb = a["rms_pos_norm"], b["rms_pos_norm"]
    reqs = sorted(k[5:] for k in a if k.startswith("pass."))
    rms = lambda r: float(np.nanmean(r)) if np.isfinite(r).any() else None  # (None: no sample after settling)
    return {
        "runs": len(sa),
        "success": {"initial": stats.rate(sa), "tuned": stats.rate(sb)},
        "mcnemar": stats.mcnemar(sb, sa),  # only_first: tuned holds, initial fails
        "requirements": {n: {"initial": stats.rate(a[f"pass.{n}"] > 0.5), "tuned": stats.rate(b[f"pass.{n}"] > 0.5),
                             "mcnemar": stats.mcnemar(b[f"pass.{n}"] > 0.5, a[f"pass.{n}"] > 0.5)} for n in reqs},
        "margin_min": {"initial": results.percentiles(ma), "tuned": results.percentiles(mb),
                       "median_paired_gain": float(np.nanmedian(mb - ma)), "wilcoxon_p": _wilcoxon(mb - ma),
                       "improved_runs": int(np.sum(mb > ma)), "kept": margin_kept(ma, mb)},
        "rms_pos_norm_m": {"initial_mean": rms(ra), "tuned_mean": rms(rb),
                           "ratio_initial_over_tuned": rms(ra) / rms(rb) if rms(ra) and rms(rb) else None,
                           "initial": results.percentiles(ra), "tuned": results.percentiles(rb)},
        "crashes": {"initial": int(a["crash"].sum()), "tuned": int(b["crash"].sum())},
    }
