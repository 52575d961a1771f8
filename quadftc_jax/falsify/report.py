"""report.json / report.md / curves.png of a search, and the distinct failures it found."""

from __future__ import annotations

import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from quadftc_jax.campaign.results import atomic_write, write_json
from quadftc_jax.falsify.box import Box
from quadftc_jax.falsify.methods import Method, distinct
from quadftc_jax.tools import clock
from quadftc_jax.verdicts.metrics import json_ready

TARGET_FRACTION = 0.2  # the gradient should reach random search's final best within this share of its budget


def _margins(names, row) -> dict:
    return {n: (None if math.isnan(v) else float(v)) for n, v in zip(names, row, strict=True)}


def candidates(ms: dict[str, Method]) -> list[tuple]:
    """Every exactly scored point of every method: (objective, method, z, arm, margins), worst first."""
    out = [(float(o), name, m.history.z[i], int(m.history.arm[i]), m.history.marg[i])
           for name, m in ms.items() for i, o in enumerate(m.history.obj)]
    return sorted(out, key=lambda c: c[0])


def distinct_failures(cands: list[tuple], k: int, radius: float) -> list[tuple]:
    """Up to k failures (objective <= 0), worst first, none within RMS distance ``radius`` of a worse one
    in the unit box (points of different arms are always distinct)."""
    fails = [c for c in cands if c[0] <= 0]
    if not fails:
        return []
    keep = distinct(np.array([c[2] for c in fails]), np.array([c[3] for c in fails]),
                    np.array([c[0] for c in fails]), k, radius)
    out = []
    for z, a in keep:
        out.append(next(c for c in fails if c[3] == a and np.array_equal(c[2], z)))
    return out


def method_summary(m: Method, box: Box, names) -> dict:
    h = m.history
    i = int(np.argmin(h.obj))
    out = {"runs": float(m.spent), "evaluated": len(h.obj), "best": float(h.obj[i]), "violation": bool(h.obj[i] <= 0),
           "failures": int((h.obj <= 0).sum()), "best_at_runs": float(h.cost[i]), "arm": box.arm_label(int(h.arm[i])),
           "point": box.point(h.z[i], int(h.arm[i])), "margins": _margins(names, h.marg[i]), "curve": h.curve(),
           "wall_s": float(getattr(m, "wall_s", 0.0))}
    if m.name == "gradient":
        out |= {"gradient_cost": m.timing, "steps": m.steps, "restarts": m.restarts, "bad_gradients": m.bad_gradients,
                "starts": m.K, "screen_runs": m.screen_runs}
    if m.name == "cmaes":
        out |= {"population": m.opt.population_size, "restarts": m.restarts,
                "variant": "CatCMA" if m.cats else "CMA"}
    return out


def targets(ms: dict[str, Method]) -> dict | None:
    """The issue's comparison: the runs the gradient needs to reach random search's final best (and
    that as a fraction of random's budget), and gradient vs CMA-ES at the budget both spent."""
    if not {"gradient", "random", "cmaes"} <= set(ms):
        return None
    g, r, c = ms["gradient"].history, ms["random"].history, ms["cmaes"].history
    goal = float(r.obj.min())
    reach = next((float(cost) for cost, o in zip(g.cost, np.minimum.accumulate(g.obj), strict=True) if o <= goal),
                 None)
    b = min(ms["gradient"].spent, ms["cmaes"].spent)
    frac = None if reach is None else reach / ms["random"].spent
    return {"random_final_best": goal, "random_runs": float(ms["random"].spent), "gradient_runs_to_reach": reach,
            "fraction_of_random_budget": frac,
            "reaches_within_fifth": frac is not None and frac <= TARGET_FRACTION,
            "equal_budget_runs": float(b), "gradient_best_at_equal_budget": g.best_at(b),
            "cmaes_best_at_equal_budget": c.best_at(b), "gradient_matches_cmaes": g.best_at(b) <= c.best_at(b)}


def write(out: str, report: dict) -> None:
    write_json(os.path.join(out, "report.json"), json_ready(report))
    write_text(os.path.join(out, "report.md"), markdown(report))
    with clock.phase("plots"):
        curves(os.path.join(out, "curves.png"), report)


def write_text(path: str, text: str) -> None:
    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(path, write)


def markdown(rep: dict) -> str:
    req = rep["objective"]
    lines = [f"# Worst-case search: {rep['name']}", "",
             (f"Objective: {req} (lower is worse; <= 0 breaks a requirement). Box: {len(rep['box']['names'])} "
              f"continuous quantities, {rep['box']['arms']} arm(s); budget {rep['budget']} runs per method; "
              f"seed {rep['seed']}."), ""]
    for c, cr in rep["controllers"].items():
        lines += [
            f"## {c}",
            "",
            "| method | runs | best margin | failures found | at run | arm |",
            "|---|---|---|---|---|---|",
        ]
        for name, mr in cr["methods"].items():
            lines.append(
                f"| {name} | {mr['runs']:.0f} | {mr['best']:.4g} | {mr['failures']} | {mr['best_at_runs']:.0f} "
                f"| {mr['arm']} |"
            )
        g = cr["methods"].get("gradient")
        if g:
            t = g["gradient_cost"]
            lines += ["", (f"Gradient cost: {t['grad_s']:.3g} s for {t['starts']} runs against {t['forward_s']:.3g} s "
                           f"forward (ratio {t['ratio']:.2f}): charged {t['charged']:.2f} runs per run ({g['steps']} "
                           f"steps, {g['restarts']} restarts).")]
        w = cr["worst"]
        h = cr.get("headline")
        if h is not None:
            lines += ["", (f"**Worst failure that holds in both precisions** (by {h['method']}): margin "
                           f"{h['objective']:.4g}, float64 {h['float64']:.4g}; "
                           f"`{h.get('counterexample') or h.get('config')}`"), "", "| quantity | value |", "|---|---|"]
            lines += [f"| {k} | {v if isinstance(v, str) else f'{v:.6g}'} |" for k, v in h["point"].items()]
        verdict = "a violation" if w["objective"] <= 0 else "no violation found"
        again = ""
        if "reproduced" in w:
            again = (f"; `quadftc simulate` of it: {w['reproduced']:.4g} ("
                     f"{'bit for bit' if w['bit_identical'] else '**not bit for bit**'}), float64 {w['float64']:.4g}")
        where = f"`{w['counterexample']}`" if w["counterexample"] else f"not written: {w['unwritable']}"
        lines += ["", f"Worst run found ({verdict}, by {w['method']}): margin {w['objective']:.4g}; {where}" + again]
        if h is None:
            lines += ["", "| quantity | value |", "|---|---|"]
            lines += [f"| {k} | {v if isinstance(v, str) else f'{v:.6g}'} |" for k, v in w["point"].items()]
        if cr["failures"]:
            lines += ["", "Distinct failures: " + ", ".join(f"`{f['config'] or 'not written'}` ({f['objective']:.3g})"
                                                              for f in cr["failures"])]
        weak = [e for e in [w, *cr["failures"]] if e.get("fragile")]
        if weak:
            lines += ["", "Numerically fragile (the verdict flips in float64, so rounding decides it; float32 / "
                          "float64 margins): " + ", ".join(f"`{e.get('counterexample') or e.get('config')}` "
                                                   f"({e['objective']:.4g} / {e['float64']:.4g})" for e in weak)]
        t = cr.get("targets")
        if t:
            reach = ("never" if t["gradient_runs_to_reach"] is None else
                     f"after {t['gradient_runs_to_reach']:.0f} runs ({100 * t['fraction_of_random_budget']:.1f} % of "
                     f"random's {t['random_runs']:.0f})")
            lines += ["", (f"Gradient vs random: random's final best {t['random_final_best']:.4g} reached {reach}. "
                           f"At {t['equal_budget_runs']:.0f} runs: gradient {t['gradient_best_at_equal_budget']:.4g}, "
                           f"CMA-ES {t['cmaes_best_at_equal_budget']:.4g}.")]
        lines.append("")
    return "\n".join(lines)


def curves(path: str, rep: dict) -> None:
    ctrls = list(rep["controllers"])
    fig, axes = plt.subplots(1, len(ctrls), figsize=(5.5 * len(ctrls), 4), squeeze=False)
    for ax, c in zip(axes[0], ctrls, strict=True):
        for name, mr in rep["controllers"][c]["methods"].items():
            cur = np.asarray(mr["curve"], float)
            ax.step(cur[:, 0], cur[:, 1], where="post", label=name)
        ax.axhline(0.0, color="k", lw=0.8, ls="--")
        ax.set(xlabel="simulated runs (gradient charged at its measured cost)", ylabel=f"best {rep['objective']}",
               title=c)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
