"""The README's Python API example runs as written (shortened horizon)."""

import re
from pathlib import Path

import jax
import numpy as np

COMPILE = "/jax/core/compile/backend_compile_duration"


def test_readme_api_example_runs():
    """Run in three pieces, in order, in one namespace: its jitted ``qf.rollout`` compiles one program of
    its own (``simulate``'s has other compiler options, single_run.py, as the README says) that flies the
    same run. 1 s logged every 10 ms: the program of test_cli.py's simulate run (the session's compilation
    cache)."""
    text = Path(__file__).resolve().parents[1].joinpath("README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.DOTALL).group(1)
    code = code.replace("horizon=10.0", "horizon=1.0").replace("print(", "(")
    a, b = code.index("# the pure jitted rollout"), code.index("# B runs at once")
    ns: dict = {}
    names: list = []
    listen = lambda event, duration, fun_name="", **kw: names.append(fun_name) if event == COMPILE else None
    for piece, start, end in ((0, 0, a), (1, a, b), (2, b, len(code))):
        src = "\n" * code[:start].count("\n") + code[start:end]  # README line numbers in tracebacks
        if piece == 1:
            jax.monitoring.register_event_duration_secs_listener(listen)
        try:
            exec(compile(src, "README.md", "exec"), ns)  # noqa: S102 (runs our own README example)
        finally:
            if piece == 1:
                jax.monitoring.unregister_event_duration_listener(listen)
    assert [n for n in names if "rollout" in n] in (["jit(rollout)"], []), names  # its own, or the disk cache's
    assert ns["rec"].t.shape == (100,) and ns["recs"].t.shape == (100,)
    np.testing.assert_allclose(ns["xdot"], 0.0, atol=1e-6)  # hover at m g
    np.testing.assert_allclose(ns["recs"].pos, ns["rec"].pos, atol=1e-6)
    assert ns["recsB"].pos.shape == (ns["B"], 100, 3) and bool(np.all(ns["recsB"].alive))  # the batched call
