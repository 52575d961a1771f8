"""Where a command's time went: the ``quadftc`` CLI runs each command under a ``Clock`` that splits its wall time
into ``PHASES``; the long commands (campaign, tune, falsify, reproduce) name their report (``report``: summary.json,
report.json, metrics.json), which gets them as ``time_s`` (seconds, with ``wall``), and print them in one line at
the end (``finish``; not with ``--quiet``).

The rules, in wall time (the phases partition it, so they sum to ``wall``):

- wall: from the process's start (Linux, /proc/self/stat; elsewhere, or for a ``main(argv)`` called in a running
  process, from the clock's start) to the end of the command.
- compile: while any thread traces, lowers or compiles a program, or loads one from the persistent cache: the
  spans jax's monitoring reports (events ``/jax/core/compile/...``), merged. Nothing is compiled ahead of time for
  it: a campaign's first chunks compile inside their flight, and their compile spans are taken out of it.
- flying, metrics, writing, plots: the rest of the command's thread's time in the innermost phase the code marks
  (``phase``): flights (a campaign chunk's metrics and margins are part of its compiled program, so they fly);
  metrics and verdicts computed after the flights; files written; figures drawn.
- startup: before the first marked phase: the interpreter, the imports, reading and checking the inputs.
- other: after that, in no marked phase (e.g. printing the tables).

Outside the CLI no clock runs and ``phase`` does nothing.
"""

from __future__ import annotations

import bisect
import contextlib
import json
import os
import threading
import time

PHASES = ("startup", "compile", "flying", "metrics", "writing", "plots", "other")
COMPILE_EVENTS = "/jax/core/compile/"  # jax's trace, lowering and backend-compile spans
_IMPORTED = time.time()


def process_start() -> float:
    """The process's start as a ``time.time()`` value: from /proc on Linux (10 ms resolution), else the import
    of this module (the ``quadftc`` entry point imports it before jax)."""
    try:
        with open("/proc/self/stat") as f:
            ticks = int(f.read().rsplit(")", 1)[1].split()[19])  # field 22, starttime: ticks after boot
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return _IMPORTED
    return time.time() - (uptime - ticks / os.sysconf("SC_CLK_TCK"))


class Clock:
    """Phases of one command (see the module's rules); ``phase`` from the command's thread, compile spans from any."""

    def __init__(self, origin: float | None = None):
        self.origin = time.time() if origin is None else origin
        self.report_path: str | None = None
        self._lock = threading.Lock()
        self._spans: list[tuple[float, float]] = []  # compile spans
        self._segments: list[tuple[float, float, str]] = []  # the command's thread: (start, end, phase)
        self._stack = ["startup"]
        self._since = self.origin

    def _cut(self) -> None:
        now = time.time()
        self._segments.append((self._since, now, self._stack[-1]))
        self._since = now

    @contextlib.contextmanager
    def phase(self, name: str):
        """Time the block as phase ``name`` (compile is not marked: it comes from jax's spans)."""
        if name not in PHASES or name in ("startup", "compile"):
            raise ValueError(f"clock phase {name!r}; expected one of {PHASES[2:]}")
        self._cut()
        self._stack[0] = "other"  # startup ends at the first phase
        self._stack.append(name)
        try:
            yield
        finally:
            self._cut()
            self._stack.pop()

    def compile_span(self, start: float, end: float) -> None:
        with self._lock:
            self._spans.append((start, end))

    def split(self) -> dict[str, float]:
        """{phase: seconds} for ``PHASES`` and ``wall``, up to now."""
        now = time.time()
        with self._lock:
            merged = _union(self._spans, self.origin, now)
        starts = [a for a, _ in merged]
        before = [0.0]  # compile seconds before merged span i
        for a, b in merged:
            before.append(before[-1] + b - a)

        def covered(t: float) -> float:  # compile seconds before time t
            i = bisect.bisect_right(starts, t)
            return before[i - 1] + min(t, merged[i - 1][1]) - merged[i - 1][0] if i else 0.0

        out = dict.fromkeys(PHASES, 0.0)
        out["compile"] = before[-1]
        for a, b, name in [*self._segments, (self._since, now, self._stack[-1])]:
            out[name] += (b - a) - (covered(b) - covered(a))
        out["wall"] = now - self.origin
        return {k: round(max(v, 0.0), 3) for k, v in out.items()}


_active: Clock | None = None
_listening = False
_thread = threading.local()  # this thread's compile spans (a campaign's chunk is flown by one thread)


def _on_span(event: str, start_time: float, end_time: float, **kwargs) -> None:
    if _active is not None and event.startswith(COMPILE_EVENTS):
        _active.compile_span(start_time, end_time)
        _thread.__dict__.setdefault("spans", []).append((start_time, end_time))


def _union(spans, lo: float, hi: float) -> list[list[float]]:
    """The spans [(start, end)] clipped to [lo, hi] and merged where they overlap, in time order."""
    merged: list[list[float]] = []
    for a, b in sorted((max(a, lo), min(b, hi)) for a, b in spans):
        if b <= a:
            continue
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return merged


def thread_compile_s(since: float) -> float:
    """Seconds this thread spent compiling (its merged compile spans, as ``split`` counts them) from ``since``
    (a ``time.time()`` value) to now; 0 outside the CLI's clock."""
    return sum(b - a for a, b in _union(getattr(_thread, "spans", []), since, time.time()))


def start(from_process_start: bool) -> Clock:
    """Start the command's clock (from the process's start, or now) and listen to jax's compile spans."""
    global _active, _listening
    import jax.monitoring

    if not _listening:  # once per process: it forwards to the running clock
        jax.monitoring.register_event_time_span_listener(_on_span)
        _listening = True
    _active = Clock(process_start() if from_process_start else None)
    return _active


def active() -> bool:
    """Whether a command's clock runs (the CLI)."""
    return _active is not None


def stop() -> None:
    global _active
    _active = None


def phase(name: str):
    """``Clock.phase`` of the running command's clock; outside the CLI, nothing."""
    return _active.phase(name) if _active is not None else contextlib.nullcontext()


def report(path: str) -> None:
    """The JSON report that ``finish`` writes ``time_s`` into (the last one named: a tune's report.json, not
    its held-out campaigns' summaries)."""
    if _active is not None:
        _active.report_path = path


def line(t: dict) -> str:
    """``time_s`` in one line: wall, then each phase."""
    return f"time: {t['wall']:.1f} s = " + " + ".join(f"{k} {t[k]:.1f}" for k in PHASES)


def finish(quiet: bool) -> None:
    """Write ``time_s`` into the command's report and print it in one line (unless ``quiet``); nothing where the
    command named no report."""
    if _active is None or _active.report_path is None:
        return
    with _active.phase("writing"):
        path = _active.report_path
        with open(path) as f:
            rep = json.load(f)
    rep["time_s"] = t = _active.split()  # the rewrite below is the last bit of writing, left out
    with open(path + ".tmp", "w") as f:
        json.dump(rep, f, indent=2)
    os.replace(path + ".tmp", path)
    if not quiet:
        print(line(t), flush=True)
