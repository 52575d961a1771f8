"""Run a campaign into a results folder: validate, resume, execute chunks, write runs.csv/summary.json."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import sys
import time

import jax
import numpy as np

from quadftc_jax.campaign import execute, results
from quadftc_jax.campaign.progress import RunBar
from quadftc_jax.campaign.sampling import build, check, run_keys, sample
from quadftc_jax.campaign.spec import DEFAULT, CampaignSpec
from quadftc_jax.campaign.stats import wilson
from quadftc_jax.formats.config import ConfigError, with_gains
from quadftc_jax.formats.limits import LOG_LIMIT, number
from quadftc_jax.formats.tables import read_toml
from quadftc_jax.loop.check import check_flight
from quadftc_jax.loop.sim import record_sizes
from quadftc_jax.model.params import Params
from quadftc_jax.pytree import cast_floats
from quadftc_jax.tools import clock

CHECK_BLOCK = 65536  # runs sampled at a time when the whole campaign is checked up front
CHUNK_BUDGET = 1 << 30  # bytes of logged trajectory in flight over all devices (sets the default chunk)


def versions() -> dict:
    import jaxlib

    return {"jax": jax.__version__, "jaxlib": jaxlib.__version__, "numpy": np.__version__,
            "python": sys.version.split()[0]}


def run_log_bytes(spec: CampaignSpec) -> int:
    """Memory one run's logged trajectory takes while its chunk flies (bytes, with room for temporaries)."""
    floats = sum(record_sizes().values())  # one logged Record sample
    return spec.sim.n_records * floats * (8 if spec.sim.dtype == "float64" else 4) * 4


def default_chunk(spec: CampaignSpec, n_devices: int) -> int:
    """Largest power of two (2..1024) whose logged trajectories fit CHUNK_BUDGET over all devices,
    and no larger than the runs one device gets."""
    fit = max(2, CHUNK_BUDGET // (run_log_bytes(spec) * n_devices))
    need = -(-spec.runs // n_devices)
    c = 2
    while c * 2 <= min(fit, 1024) and c < need:
        c *= 2
    return c


def _digest(raw: dict, gains: dict) -> str:
    return hashlib.sha256(json.dumps({"config": raw, "gains": gains}, sort_keys=True).encode()).hexdigest()[:16]


def _prepare(out: str, spec: CampaignSpec, gains: dict, config_path: str | None, resume: bool, meta: dict) -> dict:
    """Create or reopen ``out``; refuse to mix a changed config into an interrupted campaign."""
    mpath = os.path.join(out, "manifest.json")
    digest = _digest(spec.raw, gains)
    if os.path.exists(mpath):
        if not resume:
            raise ConfigError(f"{out} holds a campaign already: pass --resume to finish it, or choose a new --out")
        old = results.read_manifest(mpath)
        if old["digest"] != digest:
            diff = sorted(k for k in ("campaign", "sim", "vary", "requirements", "ppf")
                          if old["config"].get(k) != spec.raw.get(k))
            diff += ["gains"] if old["gains"] != gains else []
            raise ConfigError(f"{out}: the config changed since the interrupted run ({', '.join(diff) or 'digest'} "
                              "differ); refusing to mix results: restore the config or choose a new --out")
        return old
    os.makedirs(out, exist_ok=True)
    shutil.copyfile(config_path or DEFAULT, os.path.join(out, "config.toml"))
    manifest = {"digest": digest, "config": spec.raw, "gains": gains, "versions": versions(), **meta,
                "checksums": {c: {} for c in spec.controllers}}
    results.write_json(mpath, manifest)
    return manifest


def check_options(spec: CampaignSpec, devices: int | None, chunk: int | None, n_trajectories: int) -> None:
    """Refuse a device count, chunk size or number of saved trajectories that cannot work, before anything
    is sampled or compiled (a chunk's logs, and the saved trajectories', must fit LOG_LIMIT per device)."""
    per_run = run_log_bytes(spec)
    fit = f"{LOG_LIMIT >> 30} GiB of logs at {per_run / 2**20:.2g} MiB a run"
    if devices is not None:
        number(devices, "--devices", 1, integer=True)
    if chunk is not None:
        number(chunk, "--chunk", 2, max(2, LOG_LIMIT // per_run), integer=True, why=f"runs per chunk: {fit}")
    number(n_trajectories, "--save-trajectories", 0, integer=True)
    if min(2 * n_trajectories, spec.runs) * per_run > LOG_LIMIT:
        raise ConfigError(f"--save-trajectories = {n_trajectories}; at most {LOG_LIMIT // (2 * per_run)} "
                          f"(the {min(2 * n_trajectories, spec.runs)} runs re-flown together must fit {fit})")


def _save_chunk(out: str, manifest: dict, controller: str, k: int, idx: np.ndarray, res: dict) -> None:
    """Save chunk k, then record its sha256 in the manifest (rewritten atomically), so that --resume can
    tell a complete chunk from a truncated or corrupted one."""
    digest = results.save_chunk(out, controller, k, idx, res)
    manifest.setdefault("checksums", {}).setdefault(controller, {})[str(k)] = digest
    results.write_json(os.path.join(out, "manifest.json"), manifest)


def verified_chunks(out: str, manifest: dict, spec: CampaignSpec, chunk: int) -> dict[str, set[int]]:
    """Per controller, the chunks on disk that --resume keeps: the file's sha256 is the one the manifest
    recorded when it was saved, and it holds chunk k's runs. Any other chunk file (truncated, corrupted,
    or saved but not yet recorded when the run was killed) is deleted and flown again, with a warning on
    stderr: a chunk is never trusted without its checksum."""
    done = {}
    for c in spec.controllers:
        sums = manifest.get("checksums", {}).get(c, {})
        done[c] = set()
        for k in sorted(results.done_chunks(out, c)):
            path = results.chunk_path(out, c, k)
            want = sums.get(str(k))
            if want is None:
                why = "has no checksum in manifest.json (saved as the run stopped?)"
            elif results.sha256_file(path) != want:
                why = "does not match its checksum in manifest.json (truncated or corrupted)"
            elif not np.array_equal(results.chunk_runs(path), execute.chunk_indices(spec.runs, chunk, k)):
                why = f"does not hold the runs of chunk {k} of {chunk} runs (manifest.json edited?)"
            else:
                done[c].add(k)
                continue
            print(f"quadftc: warning: {os.path.relpath(path, out)} {why}: flying it again", file=sys.stderr,
                  flush=True)
            os.remove(path)
            sums.pop(str(k), None)
    return done


def check_all(spec: CampaignSpec, params: Params) -> None:
    """Sample and check every run before anything is simulated (ConfigError names the first bad run)."""
    for a in range(0, spec.runs, CHECK_BLOCK):
        idx = np.arange(a, min(a + CHECK_BLOCK, spec.runs))
        scen, p = build(spec, sample(spec, idx), params, len(idx))
        check(spec, scen, p, idx)


def save_trajectories(out: str, spec: CampaignSpec, params: Params, cols: dict, k: int) -> None:
    """Re-simulate (deterministically) the k worst and k random runs of each controller with their
    full log and save them as DIR/trajectories/<controller>_run<i>.npz (each run at its control rate)."""
    rng = np.random.default_rng(spec.seed)
    d = os.path.join(out, "trajectories")
    os.makedirs(d, exist_ok=True)
    for c in spec.controllers:
        worst = cols["run"][results.worst_runs(cols, c, k)].astype(int)
        rand = rng.choice(spec.runs, size=min(k, spec.runs), replace=False)
        idx = np.unique(np.concatenate([worst, rand]))
        for rate, sel in execute.rate_groups(spec, sample(spec, idx), len(idx)):
            cfg = dataclasses.replace(spec.sim, controller=c, control_rate=rate)
            _save_runs(d, spec, params, cfg, idx[sel], worst)


def _save_runs(d: str, spec: CampaignSpec, params: Params, cfg, idx: np.ndarray, worst: np.ndarray) -> None:
    """Fly runs ``idx`` under ``cfg`` with their full log and save each as d/<controller>_run<i>.npz."""
    pad = np.concatenate([idx, np.full(execute.flown_batch(len(idx)) - len(idx), idx[-1])])  # as chunks fly
    scen, p, varied = execute.inputs(spec, params, pad)  # the campaign's layout: the same numbers as its chunks
    with jax.enable_x64(cfg.dtype == "float64"):
        recs = execute.logged_fn(cfg, varied)(cast_floats(p, cfg.jnp_dtype), cast_floats(scen, cfg.jnp_dtype),
                                       run_keys(spec, pad))
    for j, i in enumerate(idx):
        fields = {f: np.asarray(getattr(recs, f))[j] for f in recs._fields if getattr(recs, f) is not None}
        ppf = jax.tree_util.tree_map(lambda a, j=j: a[j], p.ppf) if "ppf" in varied else p.ppf
        with clock.phase("writing"):
            np.savez_compressed(os.path.join(d, f"{cfg.controller}_run{i}.npz"), kappa_u=np.asarray(ppf.kappa_u),
                                kappa_l=np.asarray(ppf.kappa_l), worst=i in worst, control_rate=cfg.control_rate,
                                **fields)


def prefix_is_narrow(out: str, spec: CampaignSpec, n: int, width: float) -> bool:
    """Whether every controller's success rate over runs 0..n-1 (chunks on disk) has a Wilson 95 %
    interval narrower than ``width``."""
    for c in spec.controllers:
        m = results.load_chunks(out, c)
        ok = results.verdict(m[execute.MARGINS][m["run"] < n], spec.requirements.names)["success"]
        lo, hi = wilson(int(ok.sum()), len(ok))
        if len(ok) < n or not hi - lo < width:
            return False
    return True


def _fly_until(spec: CampaignSpec, out: str, chunk: int, done: dict, wave: int, fly, width: float) -> int:
    """Fly chunks 0, 1, ... in waves of ``wave`` chunk numbers (every controller) until the runs of the
    first k chunks satisfy ``prefix_is_narrow`` for the smallest such k; returns that run count.
    Checking every chunk boundary (not wave ends) makes the count independent of the wave size,
    the devices and of interruptions: a resumed campaign stops where an uninterrupted one does."""
    n_chunks = -(-spec.runs // chunk)
    k = 0
    while k < n_chunks:
        ks = range(k, min(k + wave, n_chunks))
        fly([(c, j) for j in ks for c in spec.controllers if j not in done[c]])
        for j in ks:
            n = min((j + 1) * chunk, spec.runs)
            if prefix_is_narrow(out, spec, n, width):
                return n
        k = ks[-1] + 1
    return spec.runs


def run(spec: CampaignSpec, out: str, *, config_path: str | None = None, gains_path: str | None = None,
        resume: bool = False, executor: str = "local", devices: int | None = None, chunk: int | None = None,
        address: str | None = None, n_trajectories: int = 0, progress: bool = True,
        until_ci: float | None = None) -> dict:
    """Run (or finish) a campaign into ``out`` and return its summary.

    ``until_ci``: stop after the first chunk at which every controller's success-rate Wilson 95 %
    interval is narrower than this (or at ``spec.runs``): the runs flown are the first n of the same
    draws, so the results equal a ``runs = n`` campaign's."""
    if until_ci is not None and not 0 < until_ci <= 1:
        raise ConfigError(f"--until-ci = {until_ci}: the interval width must be in (0, 1]")
    check_options(spec, devices, chunk, n_trajectories)
    gains = read_toml(gains_path) if gains_path else {}
    params = with_gains(spec.params(), gains, gains_path or "gains")
    for c in spec.controllers:  # a plug-in's laws traced once on 2 runs: one line naming what fails
        check_flight(c, params, spec.base_scenario(), spec.sim)
    check_all(spec, params)
    devs = jax.local_devices()[: devices or None]
    if devices and len(devs) < devices:
        raise ConfigError(f"--devices {devices}: only {len(devs)} local device(s)")
    chunk = chunk or default_chunk(spec, len(devs))
    manifest = _prepare(out, spec, gains, config_path, resume, {"chunk": chunk, "executor": executor,
                                                                 "devices": [str(d) for d in devs],
                                                                 "until_ci": until_ci})
    chunk = manifest["chunk"]  # a resumed campaign keeps its chunking and its stopping rule
    if resume and manifest.get("until_ci") != until_ci:
        raise ConfigError(f"{out} was started with --until-ci {manifest.get('until_ci')}; resume it with the same")
    n_chunks = -(-spec.runs // chunk)
    done = verified_chunks(out, manifest, spec, chunk)
    tasks = [(c, k) for k in range(n_chunks) for c in spec.controllers if k not in done[c]]
    bar = RunBar(spec.runs, chunk, spec.controllers, done, progress,
                 f"{spec.name} ({len(devs) if executor == 'local' else 'ray'} workers, chunk {chunk})")
    t0 = time.perf_counter()
    flown = []
    compiled = dict.fromkeys(spec.controllers, 0.0)

    def fly(todo):
        stream = (execute.local(spec, params, chunk, todo, devs) if executor == "local"
                  else execute.ray(spec, gains, chunk, todo, address))
        for (c, k), res in stream:
            compiled[c] += res.pop(execute.COMPILE, 0.0)
            idx = execute.chunk_indices(spec.runs, chunk, k)
            with clock.phase("writing"):
                _save_chunk(out, manifest, c, k, idx, res)
            flown.append(len(idx))
            bar.chunk_done(k, len(idx))

    with clock.phase("flying"):  # a chunk's compile is the clock's too, from jax's spans (tools/clock.py)
        if until_ci is None:
            fly(tasks)
            n_runs = spec.runs
        else:
            n_runs = _fly_until(spec, out, chunk, done, len(devs), fly, until_ci)
        bar.close()
    wall = time.perf_counter() - t0
    spec = dataclasses.replace(spec, runs=n_runs)
    with clock.phase("metrics"):
        table = sample(spec, np.arange(n_runs))
        cols = results.assemble(out, spec, table)
        summary = results.summarise(cols, spec, list(table))
    summary["wall_s_this_session"] = wall
    if executor == "local" and clock.active():  # the compile seconds of each controller's chunks, this session
        summary["compile_s_this_session"] = {c: round(s, 3) for c, s in compiled.items()}
    summary["runs_per_s_this_session"] = sum(flown) / wall if flown and wall > 0 else None
    with clock.phase("writing"):
        results.write_runs_csv(os.path.join(out, "runs.csv"), cols)
        results.write_json(os.path.join(out, "summary.json"), summary)
    clock.report(os.path.join(out, "summary.json"))
    if n_trajectories:
        with clock.phase("flying"):
            save_trajectories(out, spec, params, cols, n_trajectories)
    return summary
