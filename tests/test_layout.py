"""The package's layout: no import circles between its modules (imports inside functions count too), and
the former top-level module paths still import, as the same module objects, with a DeprecationWarning."""

import ast
import importlib
import warnings
from pathlib import Path

import pytest

import quadftc_jax

PKG = Path(quadftc_jax.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = ["quadftc_jax", *p.relative_to(PKG).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules ``name`` imports anywhere in its file (absolute or relative)."""
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    return {m for m in found if m in known and m != name}


def _graph():
    mods = _modules()
    known = set(mods)
    graph = {n: _imports(n, p, known) for n, p in mods.items()}
    # importing a.b.c runs the __init__ of a and a.b first: that edge is implied, not a dependency of the code
    return {n: {m for m in deps if not n.startswith(m + ".")} for n, deps in graph.items()}


def _cycles(graph):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_one():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_root_holds_only_the_foundations():
    roots = sorted(p.stem for p in PKG.glob("*.py"))
    assert roots == ["__init__", "__main__", "interface", "numerics", "pytree", "registry"]


@pytest.mark.parametrize("old", sorted(quadftc_jax.MOVED))
def test_former_paths_import_the_same_module(old):
    new = importlib.import_module(f"quadftc_jax.{quadftc_jax.MOVED[old]}.{old}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        mod = importlib.import_module(f"quadftc_jax.{old}")
    assert mod is new and mod.__spec__.name == new.__name__
    assert getattr(quadftc_jax, old) is new


def test_the_first_import_of_a_former_path_warns(tmp_path):
    import subprocess
    import sys

    code = "import warnings; warnings.simplefilter('error'); import quadftc_jax.params"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert p.returncode != 0 and "DeprecationWarning: quadftc_jax.params moved to quadftc_jax.model.params" in p.stderr


def test_lines_within_the_configured_limit():
    """Every Python line of the package, tests and benchmarks fits pyproject's [tool.ruff] line-length."""
    import tomllib

    root = PKG.parent
    limit = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["ruff"]["line-length"]
    files = [p for d in ("quadftc_jax", "tests", "benchmarks") for p in sorted((root / d).rglob("*.py"))]
    long = [f"{p.relative_to(root)}:{i}" for p in files
            for i, line in enumerate(p.read_text().splitlines(), 1) if len(line) > limit]
    assert not long, f"{len(long)} lines over {limit} characters: {long[:10]}"
