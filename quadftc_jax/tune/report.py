"""report.json and report.md of a tuning run: training (K starts, the best iterate by validation), the budget
comparison with CMA-ES and TPE, and the held-out proof campaign (initial against tuned gains, paired)."""

from __future__ import annotations

import json
import os

import numpy as np

from quadftc_jax.tools import clock
from quadftc_jax.tune.objective import cvar
from quadftc_jax.tune.plots import loss_curves
from quadftc_jax.tune.tconfig import anneal_steps
from quadftc_jax.verdicts.metrics import json_ready


def _f(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _reach(curve, target):
    """Simulated runs at the first point of a (runs, cost) curve at or below target (None: never)."""
    for runs, c in curve:
        if c is not None and target is not None and c <= target:
            return runs
    return None


def compare(curve, baselines: dict) -> dict:
    """Each baseline's final training cost against the gradient's (runs, cost) curve: the gradient's runs to
    reach it and their fraction of the baseline's runs; the target is at most 1/3. The gradient's runs are
    float sums of per-step charges, so the comparison allows a relative 1e-9."""
    out = {}
    for m, b in baselines.items():
        reach = _reach(curve, b["final_train_cost"])
        out[m] = {"final_train_cost": b["final_train_cost"], "runs": b["runs"], "evaluations": b["n_evals"],
                  "wall_s": b["wall_s"], "validation": b["validation"], "validation_success": b["validation_success"],
                  "grad_runs_to_reach": reach, "budget_fraction": None if reach is None else reach / b["runs"],
                  "target_fraction": 1.0 / 3.0,
                  "target_met": reach is not None and reach <= b["runs"] / 3.0 * (1.0 + 1e-9)}
    return out


def gradient_curve(st) -> list:
    """(runs, best training cost over the starts) at each checkpoint point."""
    return [(pt["runs"], min((c for c in pt["train"] if c is not None), default=None)) for pt in st.info["points"]]


def summarise(p, st, baselines: dict, pair: dict, held_cost: np.ndarray, wall_s: float, by: str = "gradient") -> dict:
    """report.json's dict; ``by`` names the tuned gains the held-out proof flew (run.pick)."""
    tc = p.tc
    frac = tc.spec.cvar_frac
    curve = gradient_curve(st)
    budget = st.history[-1]["runs"]
    comparison = compare(curve, baselines)
    cost = {"initial_mean": _f(np.mean(held_cost[0])), "tuned_mean": _f(np.mean(held_cost[1])),
            "initial_cvar": _f(cvar(held_cost[0], frac)), "tuned_cvar": _f(cvar(held_cost[1], frac))}
    red = 1.0 - cost["tuned_mean"] / cost["initial_mean"] if cost["initial_mean"] and cost["tuned_mean"] is not None \
        else None
    succ = pair["success"]
    init_rate, mc = succ["initial"]["rate"], pair["mcnemar"]
    if init_rate is not None and init_rate >= 0.99:
        rule = "initial gains pass >= 99 %: the paired smallest margin improves (Wilcoxon p < 0.01)"
        p_margin = pair["margin_min"]["wilcoxon_p"]
        success_met = bool(p_margin is not None and p_margin < 0.01 and pair["margin_min"]["median_paired_gain"] > 0)
    else:
        rule = "success rate above the initial gains' with McNemar p < 0.01"
        success_met = bool(succ["tuned"]["rate"] > init_rate and mc["mcnemar_p"] < 0.01)
    ratio = pair["rms_pos_norm_m"]["ratio_initial_over_tuned"]
    best = st.info["best"]
    first = st.info["points"][0]
    return {
        "config": tc.raw,
        "fingerprint": tc.fingerprint(),
        "wall_s": wall_s,
        "controller": tc.space.controller,
        "group": tc.space.group,
        "free": list(tc.free),
        "dtype": tc.cfg.dtype,
        "train": {
            "n": p.n_runs,
            "starts": p.K,
            "stages": [[s, c.horizon] for s, c in p.stages],
            "mission_horizon_s": p.cfg_full.horizon,
            "sign": p.stages[-1][1].sign,
            "pow_eps": p.stages[-1][1].pow_eps,
            "eps_start": tc.train["eps_start"],
            "has_eps": "eps" in tc.space.fields,
            "anneal_steps": anneal_steps(tc.train["anneal_frac"], tc.optimizer["steps"]),
            "remat": p.stages[-1][1].remat,
            "steps": st.step,
            "stopped": st.info.get("stopped"),
            "skipped_steps": st.skipped,
            "screen": p.screen,
            "dropped_runs_total": int(sum(sum(h["bad_runs"]) for h in st.history)),
            "initial_loss": st.history[0]["loss"],
            "final_loss": st.history[-1]["loss"],
            "points": st.info["points"],
            "norm": st.info["norm"],
            "scenarios": {k: np.asarray(v).tolist() for k, v in p.train_table.items()},
        },
        "validation": {
            "n": p.val.n,
            "seed": tc.val_spec.seed,
            "horizon_s": p.cfg_full.horizon,
            "initial": first["validation"][0],
            "best": best["validation"],
            "best_step": best["step"],
            "best_start": best["start"],
            "last": st.info["points"][-1]["validation"],
        },
        "budget": {
            "rule": "one simulated run = one closed-loop forward rollout of the final training horizon; a "
            "gradient of B runs at horizon h counts B x runs_per_gradient x h / H runs "
            "(runs_per_gradient = gradient time / forward time, the fastest of 3 of each, measured in "
            "this run on the same batch, or the configured number); the screen's runs (training and validation) are "
            "counted from step 0; checkpoint evaluations are not counted",
            "runs_per_gradient": st.info["runs_per_gradient"],
            "gradient_runs": budget,
        },
        "timing": st.info["timing"],
        "baselines": comparison,
        "heldout": {
            "runs": pair["runs"],
            "seed": tc.heldout_spec.seed,
            "horizon_s": p.cfg_full.horizon,
            "gains_rule": tc.heldout["gains"],
            "tuned_by": by,
            "paired": pair,
            "cost": cost,
        },
        "targets": {
            "success": {"rule": rule, "met": success_met},
            "rms_ratio": {"value": ratio, "target": 3.0, "met": bool(ratio is not None and ratio >= 3.0)},
            "mean_cost_reduction": {"value": red, "target": 0.30, "met": bool(red is not None and red >= 0.30)},
            "crashes": {**pair["crashes"], "met": pair["crashes"]["tuned"] <= pair["crashes"]["initial"]},
            "margin_kept": {**{k: pair["margin_min"]["kept"][k] for k in ("delta", "noninferior_p", "worse_p")},
                            "met": pair["margin_min"]["kept"]["kept"]},
            "gradient_vs_cmaes": comparison.get("cmaes", {}).get("target_met"),
        },
        "history": st.history,
    }


def margin_sentence(k: dict) -> str:
    """report.md's plain statement of what the tuning did to the smallest requirement margin."""
    q = k["quantiles"]["p1"]
    tail = f"p1 {_g(q['initial'])} -> {_g(q['tuned'])}"
    if k["bought"] and not k["kept"]:
        return (f"**Tracking was bought with robustness margin**: the smallest requirement margin got worse in "
                f"{k['worse_runs']} of {k['runs']} held-out runs (median paired change {_g(k['median_change'])}, "
                f"one-sided Wilcoxon p = {_g(k['worse_p'], '{:.3g}')}; {tail}).")
    if k["kept"]:
        worse = (f"lower in {k['worse_runs']} of {k['runs']} runs, but " if k["bought"] else "")
        return (f"The smallest requirement margin is no worse than the initial gains' ({worse}non-inferior by "
                f"{k['delta']:g}, one-sided Wilcoxon p = {_g(k['noninferior_p'], '{:.3g}')}; {tail}).")
    return (f"The held-out runs cannot tell whether the smallest requirement margin was kept (median paired change "
            f"{_g(k['median_change'])}, non-inferiority p = {_g(k['noninferior_p'], '{:.3g}')}; {tail}).")


def _ci(r):
    lo, hi = r["wilson95"]
    return f"{100 * r['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _g(x, fmt="{:.4g}"):
    return "-" if x is None else fmt.format(x)


def screen_line(sc: dict) -> str:
    """One sentence on the screen that chose the starts (report.md, and the CLI when it is done)."""
    st = "; ".join(
        f"set {x['set']} (training {_g(x['train'])}, validation {_g(x['validation'])})" for x in sc["starts"]
    )
    return (f"Screen: {sc['sets']} random gain sets and the initial gains flew the training runs (initial "
            f"{_g(sc['initial_train'])}, best {_g(sc['best_train'])}); the best {sc['finalists']} flew the validation "
            f"set; starts: {st} (set 0: the initial gains); {sc['runs']:.0f} runs, counted in the budget.")


def _tuned_by(h: dict) -> str:
    if h["tuned_by"] == "gradient":
        why = "" if h["gains_rule"] == "gradient" else ", the lowest validation cost of it and the baselines"
        return f"the gradient's best iterate{why}"
    return f"{h['tuned_by']}'s result: of the gradient's best iterate and the baselines, the lowest validation cost"


def _eps(t: dict) -> str:
    """How the sign's eps moved in training."""
    e, n = t["eps_start"], t["anneal_steps"]
    if not t.get("has_eps", True):
        return "no boundary layer eps to anneal (the controller's gains have none)"
    if e == 1.0 or n == 0:
        return "eps the deployed one throughout"
    return f"eps annealed from {e:g}x the deployed one over {n} steps"


def markdown(r: dict) -> str:
    t, v, tm, h, tg = r["train"], r["validation"], r["timing"], r["heldout"], r["targets"]
    pr = h["paired"]
    held = "this iterate" if h["tuned_by"] == "gradient" else f"{h['tuned_by']}'s result"
    lines = ["# Gain tuning report", "",
             (f"Controller {r['controller']}; free gains ({r['group']}): {', '.join(r['free'])}; {t['starts']} "
              f"start(s) x {t['n']} training runs, stages (first "
             f"step, horizon s) {t['stages']}, mission {t['mission_horizon_s']} s; trained with sign `{t['sign']}` "
             f"({_eps(t)}), pow_eps {t['pow_eps']}, remat `{t['remat']}`, {r['dtype']}; {t['steps']} steps, "
             f"steps with a skipped start {len(t['skipped_steps'])}, runs dropped for a non-finite gradient "
             f"{t['dropped_runs_total']}."), "",
             *([f"**{t['stopped'][0].upper()}{t['stopped'][1:]}.**", ""] if t.get("stopped") else []),
             *([screen_line(t["screen"]), ""] if t.get("screen") else []),
             (f"Validation ({v['n']} runs, {v['horizon_s']} s, deployed sign): initial {_g(v['initial'])}, best "
             f"{_g(v['best'])} at step {v['best_step']} (start {v['best_start']}); gains.toml holds {held}."), "",
             (f"Gradient ({tm['runs']} runs x {tm['horizon_s']} s, remat `{tm['remat']}`): compile "
             f"{tm['grad_compile_s']:.1f} s, {tm['grad_s']:.2f} s, {tm['grad_over_forward']:.2f}x a forward pass "
             f"({tm['forward_s']:.2f} s); XLA temp memory {tm['grad_temp_bytes'] / 1e6:.1f} MB; process peak RSS "
             f"{tm['peak_rss_bytes'] / 1e9:.2f} GB."), "",
             f"## Held-out proof campaign ({h['runs']} runs, seed {h['seed']}, {h['horizon_s']} s, deployed sign)", "",
             (f"Tuned gains: {_tuned_by(h)}."), "",
             "| | initial | tuned |", "|---|---|---|",
             (f"| success (all requirements), Wilson 95 % | {_ci(pr['success']['initial'])} | "
             f"{_ci(pr['success']['tuned'])} |")]
    for n, q in pr["requirements"].items():
        lines.append(f"| pass {n} | {_ci(q['initial'])} | {_ci(q['tuned'])} |")
    mm = pr["margin_min"]
    rms = pr["rms_pos_norm_m"]
    c = h["cost"]
    lines += [
        f"| smallest margin, median | {_g(mm['initial'].get('p50'))} | {_g(mm['tuned'].get('p50'))} |",
        f"| smallest margin, p1 | {_g(mm['initial'].get('p1'))} | {_g(mm['tuned'].get('p1'))} |",
        f"| RMS position error norm, mean [m] | {_g(rms['initial_mean'])} | {_g(rms['tuned_mean'])} |",
        f"| mean cost | {_g(c['initial_mean'])} | {_g(c['tuned_mean'])} |",
        f"| CVaR cost | {_g(c['initial_cvar'])} | {_g(c['tuned_cvar'])} |",
        f"| crashes | {pr['crashes']['initial']} | {pr['crashes']['tuned']} |",
        "",
        (
            f"McNemar (success): tuned only {pr['mcnemar']['only_first']}, "
            f"initial only {pr['mcnemar']['only_second']}, "
            f"exact p = {pr['mcnemar']['mcnemar_p']:.3g}. Smallest margin: median paired gain "
            f"{mm['median_paired_gain']:.4g}, improved in {mm['improved_runs']}/{h['runs']} runs, Wilcoxon p = "
            f"{_g(mm['wilcoxon_p'], '{:.3g}')}."
        ),
        "",
        margin_sentence(mm["kept"]),
        "",
        "## Baselines at equal budget",
        "",
        "| method | runs | final training cost | validation cost | gradient runs to reach it | fraction |",
        "|---|---|---|---|---|---|",
    ]
    for m, b in r["baselines"].items():
        lines.append(f"| {m} | {b['runs']} | {_g(b['final_train_cost'])} | {_g(b['validation'])} | "
                     f"{_g(b['grad_runs_to_reach'], '{:.0f}')} | {_g(b['budget_fraction'], '{:.1%}')} |")
    lines += [f"| {m} | skipped: {why} | | | | |" for m, why in r.get("skipped_baselines", {}).items()]
    lines += ["", (f"Budget rule: {r['budget']['rule']}. runs_per_gradient = {r['budget']['runs_per_gradient']:.4g}; "
              f"gradient budget {r['budget']['gradient_runs']:.0f} runs."), "", "## Targets", ""]
    lines.append(f"- success: {tg['success']['rule']}: {'met' if tg['success']['met'] else 'NOT met'}")
    lines.append(f"- RMS position error initial / tuned = {_g(tg['rms_ratio']['value'])} (target >= 3): "
                 f"{'met' if tg['rms_ratio']['met'] else 'NOT met'}")
    red = tg["mean_cost_reduction"]["value"]
    lines.append(f"- held-out mean cost {_g(None if red is None else -100 * red, '{:+.1f}')} % (target <= -30 %): "
                 f"{'met' if tg['mean_cost_reduction']['met'] else 'NOT met'}")
    lines.append(f"- crashes {tg['crashes']['initial']} -> {tg['crashes']['tuned']}: "
                 f"{'met' if tg['crashes']['met'] else 'NOT met'}")
    mk = tg.get("margin_kept")
    if mk is not None:
        lines.append(f"- smallest requirement margin no worse than the initial gains' (paired, non-inferiority by "
                     f"{mk['delta']:g}, one-sided Wilcoxon p = {_g(mk['noninferior_p'], '{:.3g}')} < 0.05): "
                     f"{'met' if mk['met'] else 'NOT met'}")
    if tg["gradient_vs_cmaes"] is not None:
        lines.append(f"- gradient reaches CMA-ES's final training cost within 1/3 of its budget: "
                     f"{'met' if tg['gradient_vs_cmaes'] else 'NOT met'}")
    return "\n".join(lines) + "\n"


def write_report(out: str, report: dict, st, baselines: dict) -> None:
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(json_ready(report), f, indent=2, allow_nan=False)
    with open(os.path.join(out, "report.md"), "w") as f:
        f.write(markdown(report))
    with clock.phase("plots"):
        loss_curves(os.path.join(out, "loss_curve.png"), st, baselines)
