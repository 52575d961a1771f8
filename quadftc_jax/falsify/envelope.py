"""`quadftc falsify CONFIG --envelope`: the fault-tolerance envelope of each controller.

For every channel (or motor) that ``vary.fault[0].channel`` can take, the smallest severity of that
fault at which a search of the rest of the box (onset, kind, load, noise, ...) finds a run breaking a
requirement. Severity is bisected over vary.fault[0].severity's range: the top of the range is tried
first (nothing found there: the controller holds up to it, as far as the search can tell), then the
bottom (a failure there: the envelope is the bottom), then ``levels`` halvings of the bracket. Each
level is an inner search (``[falsify] envelope_method``, ``envelope_budget`` runs) with channel and
severity held. A search finds failures, it does not prove their absence: the result is the smallest
severity at which one was found, and bisection assumes that a failure at one severity implies
failures above it.
"""

from __future__ import annotations

import functools
import os
import sys

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from quadftc_jax.falsify import methods, options, report
from quadftc_jax.falsify.box import from_spec
from quadftc_jax.falsify.context import Context
from quadftc_jax.falsify.folder import Folder
from quadftc_jax.falsify.run import check_corners, write_point
from quadftc_jax.formats.limits import ConfigError
from quadftc_jax.verdicts.metrics import json_ready

CHANNEL, SEVERITY = "fault0.channel", "fault0.severity"


def _axes(spec, hold):
    """(channels, (low, high) of severity) of vary.fault[0]; ConfigError if it cannot be bisected."""
    by = {d.name: d for d in spec.dists}
    if CHANNEL not in by:
        raise ConfigError("--envelope needs a [[vary.fault]] table (its first fault's channel and severity)")
    sev = by.get(SEVERITY)
    if sev is None or sev.kind not in ("uniform", "loguniform", "normal") or SEVERITY in hold:
        raise ConfigError("--envelope bisects vary.fault[0].severity: give it a range (e.g. dist = \"uniform\") and "
                          "do not hold it")
    if CHANNEL in hold:
        raise ConfigError("--envelope runs over every channel of vary.fault[0].channel: do not hold it")
    return list(by[CHANNEL].values), sev.support()


def envelope(config_path: str, out: str, *, controller: str | None = None, flags: dict | None = None,
             resume: bool = False, stream=sys.stdout, vehicle: dict | None = None) -> dict:
    """Run (or finish) the envelope of ``config_path`` into ``out`` (``vehicle``: a [vehicle] table replacing
    the file's, --vehicle); returns envelope.json's content."""
    spec, opts, _ = options.load(config_path, controller, flags, vehicle)
    channels, (lo, hi) = _axes(spec, opts.hold)
    base = from_spec(spec, opts.hold)
    params, devices = spec.params(), jax.local_devices()
    folder = Folder(out, {**spec.raw, "falsify": opts.as_dict(), "mode": "envelope"}, config_path, resume, opts.chunk)
    reqs, r = spec.requirements, len(spec.requirements.names)
    rep = {
        "name": spec.name,
        "config": config_path,
        "method": opts.envelope_method,
        "budget_per_level": opts.envelope_budget,
        "levels": opts.levels,
        "severity_range": [lo, hi],
        "objective": opts.requirement or "smallest requirement margin",
        "seed": opts.seed,
        "controllers": {},
    }
    for c in spec.controllers:
        st = (folder.load(c, "envelope") if resume else None) or {"levels": {}, "timing": None}
        check_corners(Context(base, c, params, opts, devices))
        rows = {}
        for ch in channels:
            level = functools.partial(_level, folder, st, base, c, ch, params, opts, devices, r, stream)
            rows[ch] = _bisect(level, lo, hi, opts.levels)
            fail = rows[ch].pop("fail_level")
            if fail is not None:
                box = base.hold({CHANNEL: ch, SEVERITY: fail["severity"]}, "envelope")
                p = os.path.join(out, c, "envelope", f"{ch}.toml")
                rows[ch]["failure"] = write_point(p, box, params, c, opts.seed, tuple(fail["cand"]),
                                                  f"smallest failing {ch} severity found", reqs)
                rows[ch]["config"] = None if "unwritable" in rows[ch]["failure"] else os.path.relpath(p, out)
        rep["controllers"][c] = rows
    write(out, rep)
    return rep


def _level(folder: Folder, st: dict, base, c: str, ch: str, params, opts, devices, r: int, stream, s: float) -> dict:
    """The inner search at severity s of channel ch (cached in the controller's state ``st``, saved after it)."""
    key = f"{ch}@{s!r}"
    if key not in st["levels"]:
        box = base.hold({CHANNEL: ch, SEVERITY: s}, "envelope")
        ctx = Context(box, c, params, opts, devices)
        m = methods.make(opts.envelope_method, box, opts.envelope_budget, r, opts, opts.chunk * len(devices))
        if m.name == "gradient" and st["timing"] is not None:
            m.timing = st["timing"]  # measured once per controller
        while not m.done:
            m.step(ctx)
        if m.name == "gradient":
            st["timing"] = m.timing
        best = report.candidates({m.name: m})[0]
        st["levels"][key] = {"severity": s, "objective": best[0], "cand": best}
        folder.save(c, "envelope", st)
        if stream is not None:
            print(f"{c} {ch}: severity {s:.4g} -> best margin {best[0]:.4g}", file=stream, flush=True)
    return st["levels"][key]


def _bisect(level, lo: float, hi: float, steps: int) -> dict:
    """Smallest failing severity by bisection: {smallest_failing_severity (None: none up to hi), bracket,
    levels tried [[severity, best margin], ...], fail_level (the level of that severity)}."""
    tried = []

    def f(s):
        lv = level(s)
        tried.append([s, lv["objective"]])
        return lv

    top = f(hi)
    if top["objective"] > 0:
        return {"smallest_failing_severity": None, "bracket": [hi, None], "tried": tried, "fail_level": None}
    bottom = f(lo)
    if bottom["objective"] <= 0:
        return {"smallest_failing_severity": lo, "bracket": [None, lo], "tried": tried, "fail_level": bottom}
    a, b, fail = lo, hi, top
    for _ in range(steps):
        mid = 0.5 * (a + b)
        lv = f(mid)
        if lv["objective"] <= 0:
            b, fail = mid, lv
        else:
            a = mid
    return {"smallest_failing_severity": b, "bracket": [a, b], "tried": tried, "fail_level": fail}


def _cell(row: dict, hi: float) -> str:
    s = row["smallest_failing_severity"]
    if s is None:
        return f"> {hi:g} (none found)"
    a = row["bracket"][0]
    return f"{s:.3g}" if a is None else f"{s:.3g} (holds at {a:.3g})"


def table(rep: dict) -> str:
    """Markdown table: channel x controller -> smallest failing severity found."""
    ctrls = list(rep["controllers"])
    hi = rep["severity_range"][1]
    chans = list(next(iter(rep["controllers"].values())))
    lines = ["| channel | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    lines += [f"| {ch} | " + " | ".join(_cell(rep["controllers"][c][ch], hi) for c in ctrls) + " |" for ch in chans]
    return "\n".join(lines)


def write(out: str, rep: dict) -> None:
    from quadftc_jax.campaign.results import write_json

    write_json(os.path.join(out, "envelope.json"), json_ready(rep))
    text = (
        f"# Fault-tolerance envelope: {rep['name']}\n\nSmallest severity of vary.fault[0] at which the inner "
        f"search ({rep['method']}, {rep['budget_per_level']} runs per level, {rep['levels']} bisection steps over "
        f"[{rep['severity_range'][0]:g}, {rep['severity_range'][1]:g}]) found a run with {rep['objective']} <= 0.\n\n"
        + table(rep)
        + "\n"
    )
    report.write_text(os.path.join(out, "envelope.md"), text)
    plot(os.path.join(out, "envelope.png"), rep)


def plot(path: str, rep: dict) -> None:
    ctrls = list(rep["controllers"])
    chans = list(next(iter(rep["controllers"].values())))
    lo, hi = rep["severity_range"]
    fig, ax = plt.subplots(figsize=(1.2 * len(chans) * len(ctrls) + 2, 4))
    w = 0.8 / len(ctrls)
    for k, c in enumerate(ctrls):
        x = np.arange(len(chans)) + (k - (len(ctrls) - 1) / 2) * w
        s = [rep["controllers"][c][ch]["smallest_failing_severity"] for ch in chans]
        none = [v is None for v in s]
        h = [hi if v is None else v for v in s]
        bars = ax.bar(x, h, w, label=c)
        for b, n in zip(bars, none, strict=True):
            if n:
                b.set_hatch("//")
                b.set_alpha(0.4)
    ax.set_xticks(np.arange(len(chans)), chans)
    ax.set(ylim=(lo, hi * 1.05), xlabel="fault channel", ylabel="smallest failing severity",
           title="fault-tolerance envelope (hatched: no failure found up to the range's top)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
