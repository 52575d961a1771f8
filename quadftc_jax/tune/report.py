"""report.json and report.md of a tuning run: training, the budget comparison, and the held-out table
(tuned vs initial (paper) gains, and the gradient-free result, with the deployed and the exact sign)."""

from __future__ import annotations

import json
import os

import numpy as np

from ..metrics import json_ready
from .objective import TERMS, cvar
from .plots import loss_curves, trajectories


def _f(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _nanmean(a):
    a = np.asarray(a, dtype=np.float64)
    return _f(np.nanmean(a)) if np.any(np.isfinite(a)) else None


def heldout_summary(ev, frac: float) -> dict:
    """Side-by-side numbers of one gain set on the held-out set."""
    m = ev.metrics
    crash = np.asarray(m.crash, bool)
    ppf_viol = np.max(np.asarray(m.ppf_ratio), axis=1) >= 1.0
    settle = np.asarray(m.settle_pos, dtype=np.float64)
    return {"mean_cost": _f(np.mean(ev.costs)), "cvar_cost": _f(cvar(ev.costs, frac)),
            "terms_mean": dict(zip(TERMS, (float(v) for v in np.mean(ev.terms, 0)))),
            "rms_pos_m": [_nanmean(v) for v in np.asarray(m.rms_pos).T],
            "rms_att_rad": [_nanmean(v) for v in np.asarray(m.rms_att).T],
            "settle_pos_s": [_nanmean(v) for v in settle.T],
            "unsettled_pos_runs": int(np.sum(np.any(np.isnan(settle), axis=1))),
            "settle_att_s": [_nanmean(v) for v in np.asarray(m.settle_att, dtype=np.float64).T],
            "max_ppf_ratio": _f(np.max(np.asarray(m.ppf_ratio))),
            "ppf_violations": int(np.sum(ppf_viol)), "crashes": int(np.sum(crash)),
            "crash_rate": float(np.mean(crash)), "runs": int(crash.size)}


def _reach(curve, target):
    """Simulated runs at the first point of a (runs, cost) curve at or below target (None: never)."""
    for runs, c in curve:
        if c is not None and c <= target:
            return runs
    return None


def summarise(p, st, gf, evals, budget_runs, wall_s) -> dict:
    tc = p.tc
    frac = tc.spec.cvar_frac
    held = {sign: {g: heldout_summary(ev, frac) for g, ev in d.items()} for sign, d in evals.items()}
    dep = held["deployed"]
    red = 1.0 - dep["tuned"]["mean_cost"] / dep["paper"]["mean_cost"]
    R = st.info["runs_per_gradient"]
    grad_curve = [(k * p.n_runs * R, c) for k, _, c in st.info["deployed_curve"]]
    comparison = None
    if gf is not None:
        tpe_curve = [(float((k + 1) * p.n_runs), b) for k, _, b in gf["history"]]
        tpe_final = gf["history"][-1][2]
        reach = _reach(grad_curve, tpe_final)
        comparison = {"tpe_final_train_cost": tpe_final, "tpe_runs": gf["runs"], "tpe_trials": gf["n_trials"],
                      "tpe_wall_s": gf["wall_s"], "grad_final_train_cost": grad_curve[-1][1],
                      "grad_runs_to_reach_tpe_final": reach,
                      "budget_fraction": None if reach is None else reach / gf["runs"],
                      "target_fraction": 1.0 / 3.0,
                      "target_met": reach is not None and reach <= gf["runs"] / 3.0,
                      "tpe_runs_to_reach_own_final": _reach(tpe_curve, tpe_final)}
    timing = st.info["timing"]
    return {
        "config": tc.raw, "fingerprint": tc.fingerprint(), "wall_s": wall_s,
        "free": list(tc.free), "dtype": tc.cfg.dtype,
        "train": {"n": p.train_set.n, "horizon_s": p.cfg.horizon, "sign": p.cfg.sign, "pow_eps": p.cfg.pow_eps,
                  "remat": p.cfg.remat, "steps": st.step, "skipped_steps": st.skipped,
                  "dropped_runs_total": int(sum(h["bad_runs"] for h in st.history)),
                  "initial_loss": st.history[0]["loss"], "final_loss": st.history[-1]["loss"],
                  "deployed_curve": [[k, k * p.n_runs * R, c] for k, _, c in st.info["deployed_curve"]],
                  "norm": st.info["norm"],
                  "scenarios": p.train_set.draws},
        "heldout": {"n": p.heldout_set.n, "horizon_s": p.cfg_eval["deployed"].horizon, "scenarios": p.heldout_set.draws,
                    "disjoint_from_train": True},
        "budget": {"rule": "one simulated run = one closed-loop rollout of the horizon; a gradient of B runs counts "
                           "B x runs_per_gradient runs (runs_per_gradient = ceil(measured gradient time / forward time) "
                           "on the same batch, or the configured number); progress checks are not counted",
                   "runs_per_gradient": st.info["runs_per_gradient"], "gradient_runs": budget_runs},
        "timing": timing,
        "heldout_results": held,
        "targets": {"mean_cost_reduction_deployed": red, "reduction_target": 0.30,
                    "reduction_met": bool(red >= 0.30 and dep["tuned"]["ppf_violations"] == 0
                                          and dep["tuned"]["crashes"] <= dep["paper"]["crashes"]),
                    "gradient_vs_gradient_free": comparison},
        "history": st.history,
    }


def _row(name, vals, fmt="{:.4g}"):
    cell = lambda v: "-" if v is None else (fmt.format(v) if isinstance(v, float) else str(v))
    return f"| {name} | " + " | ".join(cell(v) for v in vals) + " |"


def _vec(v):
    return "(" + ", ".join("-" if x is None else f"{x:.4g}" for x in v) + ")"


def markdown(r: dict) -> str:
    t, tg = r["train"], r["targets"]
    tm = r["timing"]
    head = (f"Free gains: {', '.join(r['free'])}; {t['n']} training scenarios, {t['horizon_s']} s, trained with "
            f"sign `{t['sign']}` (eps annealed), pow_eps {t['pow_eps']}, remat `{t['remat']}`, {r['dtype']}; "
            f"{t['steps']} steps, skipped {len(t['skipped_steps'])}, runs dropped for a non-finite gradient "
            f"{t['dropped_runs_total']}.")
    grad = (f"Training loss {t['initial_loss']:.4g} -> {t['final_loss']:.4g}. Gradient: compile "
            f"{tm['grad_compile_s']:.1f} s, {tm['grad_s']:.2f} s per step, {tm['grad_over_forward']:.2f}x a forward "
            f"pass; XLA temp memory {tm['grad_temp_bytes'] / 1e6:.1f} MB; process peak RSS "
            f"{tm.get('peak_rss_bytes', 0) / 1e9:.2f} GB.")
    lines = ["# Gain tuning report", "", head, "", grad, "",
             ("Columns: `paper` = the initial gains of the config, `tuned` = the gradient result, `tpe` = Optuna TPE "
             "at the same simulation budget. Terms are raw time means (pos m^2, att rad^2, effort N^2 m^2, "
             "chatter N m/s + N/s, ppf barrier); costs are weighted and normalised (objective.py)."), ""]
    for sign, d in r["heldout_results"].items():
        names = list(d)
        lines += [f"## Held-out ({r['heldout']['n']} scenarios, {r['heldout']['horizon_s']} s), {sign} sign", "",
                  "| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        lines.append(_row("mean cost", [d[g]["mean_cost"] for g in names]))
        lines.append(_row("CVaR cost", [d[g]["cvar_cost"] for g in names]))
        for k in TERMS[:5]:
            lines.append(_row(f"term {k}", [d[g]["terms_mean"][k] for g in names]))
        lines.append(_row("RMS pos x,y,z [m]", [_vec(d[g]["rms_pos_m"]) for g in names]))
        lines.append(_row("RMS att [rad]", [_vec(d[g]["rms_att_rad"]) for g in names]))
        lines.append(_row("settle pos [s]", [_vec(d[g]["settle_pos_s"]) for g in names]))
        lines.append(_row("unsettled runs", [d[g]["unsettled_pos_runs"] for g in names]))
        lines.append(_row("max PPF ratio", [d[g]["max_ppf_ratio"] for g in names]))
        lines.append(_row("PPF violations", [d[g]["ppf_violations"] for g in names]))
        lines.append(_row("crashes", [f"{d[g]['crashes']}/{d[g]['runs']}" for g in names]))
        lines.append("")
    target = (f"- Held-out mean cost, deployed sign: {100 * tg['mean_cost_reduction_deployed']:.1f}% lower than the "
              f"initial gains (target 30%, no PPF violation, no more crashes): "
              f"{'met' if tg['reduction_met'] else 'NOT met'}.")
    lines += ["## Targets", "", target]
    c = tg["gradient_vs_gradient_free"]
    if c is not None:
        reach = c["grad_runs_to_reach_tpe_final"]
        lines.append(f"- Gradient-free (Optuna TPE, {c['tpe_trials']} trials, {c['tpe_runs']:.0f} runs) final training "
                     f"cost {c['tpe_final_train_cost']:.4g}; gradient final {c['grad_final_train_cost']:.4g}; the "
                     f"gradient method reached the TPE final cost after "
                     + ("never" if reach is None else f"{reach:.0f} runs = {100 * c['budget_fraction']:.1f}% of the "
                        "TPE budget") + f" (target <= 33.3%): {'met' if c['target_met'] else 'NOT met'}.")
    lines += ["", f"Budget rule: {r['budget']['rule']}. runs_per_gradient = {r['budget']['runs_per_gradient']}.", ""]
    return "\n".join(lines)


def write_report(out: str, report: dict, p, st, gf, evals) -> None:
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(json_ready(report), f, indent=2, allow_nan=False)
    with open(os.path.join(out, "report.md"), "w") as f:
        f.write(markdown(report))
    loss_curves(os.path.join(out, "loss_curve.png"), st, gf, p.n_runs)
    trajectories(os.path.join(out, "trajectories.png"), evals["deployed"], p.heldout_set.draws)
