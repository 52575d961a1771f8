"""`quadftc falsify CONFIG`: every method on the box under every controller, resumable, then the worst
run as a simulate config (re-simulated), the distinct failures and the report."""

from __future__ import annotations

import os
import sys
import time

import jax
import numpy as np

from quadftc_jax.falsify import methods, options, report
from quadftc_jax.falsify.box import Box, from_spec
from quadftc_jax.falsify.context import Context
from quadftc_jax.falsify.counterexample import config_text, resimulate
from quadftc_jax.falsify.folder import Folder
from quadftc_jax.falsify.objective import select
from quadftc_jax.model.params import Params
from quadftc_jax.tools import clock


def check_corners(ctx: Context) -> None:
    """Refuse a box whose lowest or highest corner (in any arm) cannot fly, before anything is simulated."""
    b = ctx.box
    arms = np.repeat(np.arange(b.n_arms), 2)
    z = np.tile(np.array([[0.0], [1.0]]), (b.n_arms, b.d))
    ctx.evaluate.check(z, arms)


def fly(folder: Folder, ctx: Context, controller: str, name: str, make, resume: bool, stream, label: str = ""
        ) -> methods.Method:
    """Run (or finish) one method, saving its state after every step."""
    m = folder.load(controller, name) if resume else None
    m = make() if m is None else m
    while not m.done:
        t0 = time.perf_counter()
        with clock.phase("flying"):
            m.step(ctx)
        m.wall_s = getattr(m, "wall_s", 0.0) + time.perf_counter() - t0
        with clock.phase("writing"):
            folder.save(controller, name, m)
        if stream is not None:
            print(f"{controller} {label or name}: {m.spent:.0f}/{m.budget} runs, best {m.history.obj.min():.4g}",
                  file=stream, flush=True)
    return m


def write_point(path: str, box: Box, params: Params, controller: str, seed: int, cand, what: str, reqs) -> dict:
    """Write candidate (objective, method, z, arm, margins) as a simulate config; its summary."""
    obj, method, z, arm, marg = cand
    header = [f"{what}: quadftc falsify, {controller}, found by {method}",
              f"objective {obj!r} ({'a failure' if obj <= 0 else 'not a failure'}); margins "
              + ", ".join(f"{n} {v:.4g}" for n, v in zip(reqs.names, marg, strict=True) if not np.isnan(v)),
              f"arm: {box.arm_label(arm)}",
              "re-fly: quadftc simulate THIS_FILE (its [layout]: the searched margin, bit for bit)"]
    summary = {"objective": obj, "method": method, "arm": box.arm_label(arm), "point": box.point(z, arm)}
    try:
        text = config_text(box, params, controller, seed, z, arm, header)
    except ValueError as e:  # a run with no run-file form (e.g. a vehicle varied per run): said, not written
        return summary | {"unwritable": str(e)}
    os.makedirs(os.path.dirname(path), exist_ok=True)
    report.write_text(path, text)
    return summary


def fragile(searched: float, float64: float) -> bool:
    """True when the run's verdict (a failure: margin <= 0) differs between the precision that scored it and
    float64: rounding, not the controller, then decides its outcome (e.g. whether it diverges)."""
    return (searched <= 0) != (float64 <= 0)


def refly(entry: dict, path: str, reqs, requirement: str | None) -> dict:
    """``entry`` (a written point's summary) with its margin re-flown from ``path`` as ``quadftc simulate``
    flies it (``reproduced``; ``bit_identical`` to the searched one) and in float64 (``float64``, ``fragile``)."""
    def sel(r):
        return float(select(np.array([[np.nan if v is None else v for v in r["margins"].values()]]), reqs.names,
                            requirement)[0])

    a, b = sel(resimulate(path)), sel(resimulate(path, float64=True))
    return entry | {"reproduced": a, "bit_identical": a == entry["objective"], "float64": b,
                    "fragile": fragile(entry["objective"], b)}


def headline(worst: dict, fails: list) -> dict | None:
    """The worst failure re-flown that holds in both precisions (lowest margin, <= 0, and <= 0 in float64), or
    None (none re-flown: ``[falsify] verify = false``, or none written)."""
    held = [e for e in [worst, *fails] if "float64" in e and e["objective"] <= 0 and e["float64"] <= 0]
    return min(held, key=lambda e: e["objective"]) if held else None


def search(config_path: str, out: str, *, controller: str | None = None, flags: dict | None = None,
           resume: bool = False, stream=sys.stdout, vehicle: dict | None = None) -> dict:
    """Run the falsification of ``config_path`` into ``out`` (``vehicle``: a [vehicle] table replacing the
    file's, --vehicle); returns report.json's content."""
    spec, opts, _ = options.load(config_path, controller, flags, vehicle)
    box = from_spec(spec, opts.hold)
    params, devices = spec.params(), jax.local_devices()
    folder = Folder(out, {**spec.raw, "falsify": opts.as_dict(), "mode": "search"}, config_path, resume, opts.chunk)
    reqs, r = spec.requirements, len(spec.requirements.names)
    rep = {"name": spec.name, "config": config_path, "objective": opts.requirement or "smallest requirement margin",
           "budget": opts.budget, "seed": opts.seed, "options": opts.as_dict(),
           "box": {"names": list(box.names), "low": box.lo.tolist(), "high": box.hi.tolist(),
                   "log": box.log.tolist(), "discrete": {n: list(v) for n, v in box.discrete}, "arms": box.n_arms,
                   "held": box.held}, "requirements": reqs.as_dict(), "controllers": {}}
    for c in spec.controllers:
        ctx = Context(box, c, params, opts, devices)
        check_corners(ctx)
        ms = {name: fly(folder, ctx, c, name, lambda name=name: methods.make(name, box, opts.budget, r, opts,
                                                                             opts.chunk * len(devices)), resume, stream)
              for name in opts.methods}
        with clock.phase("metrics"):
            cands = report.candidates(ms)
        cdir = os.path.join(out, c)
        path = os.path.join(cdir, "counterexample.toml")
        with clock.phase("writing"):
            worst = write_point(path, box, params, c, opts.seed, cands[0], "the worst run found", reqs)
        worst |= {"counterexample": None if "unwritable" in worst else os.path.relpath(path, out),
                  "margins": dict(zip(reqs.names, cands[0][4].tolist(), strict=True))}
        if opts.verify and worst["counterexample"]:
            with clock.phase("flying"):
                worst = refly(worst, path, reqs, opts.requirement)
        fails = []
        with clock.phase("metrics"):
            distinct = report.distinct_failures(cands, opts.top_k, opts.dedup)
            summaries = {n: report.method_summary(m, box, reqs.names) for n, m in ms.items()}
            targets = report.targets(ms)
        with clock.phase("writing"):
            for k, cand in enumerate(distinct):
                p = os.path.join(cdir, "failures", f"failure_{k + 1:02d}.toml")
                f = write_point(p, box, params, c, opts.seed, cand, f"distinct failure {k + 1}", reqs)
                fails.append(f | {"config": None if "unwritable" in f else os.path.relpath(p, out)})
        if opts.verify:
            with clock.phase("flying"):
                fails = [refly(f, os.path.join(out, f["config"]), reqs, opts.requirement) if f["config"] else f
                         for f in fails]
        rep["controllers"][c] = {"methods": summaries, "worst": worst, "violation_found": bool(cands[0][0] <= 0),
                                 "failures": fails, "targets": targets, "headline": headline(worst, fails)}
    with clock.phase("writing"):  # report.json, report.md (curves.png: plots)
        report.write(out, rep)
    clock.report(os.path.join(out, "report.json"))
    return rep
