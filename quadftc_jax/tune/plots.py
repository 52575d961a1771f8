"""Figures of a tuning run: loss curves against steps and simulated runs, before/after trajectories."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def loss_curves(path, st, gf, n_runs):
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    h = st.history
    ax[0].plot([r["step"] + 1 for r in h], [np.nan if r["loss"] is None else r["loss"] for r in h], "o-", ms=3)
    ax[0].set(xlabel="step", ylabel="training loss (annealed eps)", title="gradient training loss")
    R = st.info["runs_per_gradient"]
    cur = np.array([[k * n_runs * R, c] for k, _, c in st.info["deployed_curve"]], dtype=float)
    ax[1].plot(cur[:, 0], cur[:, 1], "o-", ms=3, label="gradient (optax)")
    if gf is not None:
        b = np.array([[(k + 1) * n_runs, best] for k, _, best in gf["history"]], dtype=float)
        ax[1].plot(b[:, 0], b[:, 1], "-", label="Optuna TPE (best so far)")
    ax[1].set(xlabel="simulated runs (budget)", ylabel="training cost, deployed sign", title="cost vs budget")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def trajectories(path, evals, draws, run=0):
    """|e_pos| of one held-out run for each gain set, with the PPF funnel kappa mu (kappa = 1 drawn)."""
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for name, ev in evals.items():
        t, e = ev.t[run], ev.e_pos[run]
        for i in range(3):
            ax[i].plot(t, e[:, i], label=name)
    ev = next(iter(evals.values()))
    for i, lab in enumerate("xyz"):
        ax[i].plot(ev.t[run], ev.mu[run][:, i], "k--", lw=0.8)
        ax[i].plot(ev.t[run], -ev.mu[run][:, i], "k--", lw=0.8)
        ax[i].set_ylabel(f"e_{lab} [m]")
    ax[0].legend()
    d = draws[run]
    ax[0].set_title(f"held-out run {run}: {d.get('kind', '')} fault on {d.get('channel', '')}, deployed sign")
    ax[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
