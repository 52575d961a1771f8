"""Figure of a tuning run: training loss per start against steps; training and validation cost against
simulated runs, beside the gradient-free baselines' best so far, each with its final cost and 1/3 of its runs
(the budget target: the gradient's curve below the first line left of the second). Log cost axes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _nan(x):
    return np.nan if x is None else x


def loss_curves(path, st, baselines: dict):
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    h = st.history
    loss = np.array([[_nan(x) for x in r["loss"]] for r in h], dtype=float)
    ax[0].plot([r["step"] + 1 for r in h], loss, "o-", ms=2)
    ax[0].set(xlabel="step", ylabel="training loss (smooth surrogate)", title="gradient training loss, per start",
              yscale="log")
    pts = st.info["points"]
    runs = [pt["runs"] for pt in pts]
    best = lambda xs: np.nanmin([_nan(x) for x in xs]) if any(x is not None for x in xs) else np.nan
    ax[1].plot(runs, [best(pt["train"]) for pt in pts], "o-", ms=3, label="gradient: training cost")
    ax[1].plot(runs, [best(pt["validation"]) for pt in pts], "s--", ms=3, label="gradient: validation (mission)")
    for m, b in baselines.items():
        hist = np.array([[k + 1, _nan(c)] for k, _, c in b["history"]], dtype=float)
        n = b["runs"] / max(len(b["history"]), 1)
        (line,) = ax[1].plot(hist[:, 0] * n, hist[:, 1], "-", label=f"{m}: training cost (best so far)")
        ax[1].axhline(hist[-1, 1], ls=":", lw=1, c=line.get_color(), label=f"{m}: final cost, 1/3 of its runs")
        ax[1].axvline(b["runs"] / 3, ls=":", lw=1, c=line.get_color())
    ax[1].set(xlabel="simulated runs (budget)", ylabel="cost, deployed sign", yscale="log",
              title="cost against budget")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
