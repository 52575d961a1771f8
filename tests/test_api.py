"""The README's Python API example runs as written (shortened horizon)."""

import re
from pathlib import Path

import numpy as np


def test_readme_api_example_runs():
    text = Path(__file__).resolve().parents[1].joinpath("README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.DOTALL).group(1)
    code = code.replace("horizon=10.0", "horizon=0.5").replace("print(", "(")
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)  # noqa: S102 (runs our own README example)
    assert ns["rec"].t.shape == (100,) and ns["recs"].t.shape == (100,)
    np.testing.assert_allclose(ns["xdot"], 0.0, atol=1e-6)  # hover at m g
    np.testing.assert_allclose(ns["recs"].pos, ns["rec"].pos, atol=1e-6)
    assert ns["recsB"].pos.shape == (ns["B"], 100, 3) and bool(np.all(ns["recsB"].alive))  # the batched call
