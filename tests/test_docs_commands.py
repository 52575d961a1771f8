"""Every `quadftc ...` command line quoted in the README's and the docs' code blocks parses with the real
parser (commands, flags and choices exist) and names shipped configs and repository files that exist; every
TOML snippet parses and is accepted by the reader of the file it belongs to (a campaign's tables by the
campaign reader, a run file's by the run reader; the rest of the file at its defaults)."""

import argparse
import pathlib
import re
import shlex
import tomllib

import pytest

from quadftc_jax import configs
from quadftc_jax.campaign import spec as cspec
from quadftc_jax.formats import config
from quadftc_jax.formats.limits import ConfigError
from quadftc_jax.formats.schema.campaign import CampaignFile
from quadftc_jax.formats.schema.run import RunFile
from quadftc_jax.tools.cli import build_parser

ROOT = pathlib.Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.DOTALL | re.MULTILINE)
PLACEHOLDER = re.compile(r"^(\./|mypkg|my_|results/|RUN_DIR|DIR|GAINS|HEAD|benchmarks/out/)")


def blocks(lang_ok):
    for page in PAGES:
        for m in FENCE.finditer(page.read_text(encoding="utf-8")):
            if lang_ok(m.group(1)):
                yield page, m.group(2)


def command_lines():
    out = []
    for page, body in blocks(lambda lang: lang in ("", "bash", "console", "sh", "shell")):
        for line in body.splitlines():
            line = line.strip().removeprefix("$ ")
            if line.startswith("quadftc "):
                line = re.split(r"\s#\s|\s>\s", line)[0].strip()  # a trailing comment, a redirection
                out.append((page.relative_to(ROOT).as_posix(), line))
    return sorted(set(out))


COMMANDS = command_lines()


def test_the_docs_quote_commands():
    assert len(COMMANDS) > 50 and {c.split()[1] for _, c in COMMANDS} >= {"simulate", "campaign", "tune", "falsify",
                                                                         "bench", "reproduce", "configs"}


class _Refused(Exception):
    pass


@pytest.mark.parametrize("page, line", COMMANDS)
def test_a_quoted_command_parses_and_names_what_exists(page, line):
    parser = build_parser()

    def refuse(message):
        raise _Refused(message)

    for p in [parser, *(a for act in parser._actions if isinstance(act, argparse._SubParsersAction)
                        for a in act.choices.values())]:
        p.error = refuse
    try:
        args = parser.parse_args(shlex.split(line)[1:])
    except _Refused as e:
        pytest.fail(f"{page}: `{line}`: {e}")
    named = [getattr(args, k, None) for k in ("config", "gains", "controller", "dir")]
    ctrls = getattr(args, "controllers", None) or []
    named += ctrls.split(",") if isinstance(ctrls, str) else list(ctrls)
    for v in named:
        if not isinstance(v, str) or PLACEHOLDER.match(v) or v.isupper():
            continue
        path = v.rsplit(":", 1)[0] if ":" in v else v
        if "/" in path or path.endswith((".toml", ".py")):
            assert (ROOT / path).exists(), f"{page}: `{line}` names {path}, which is not in the repository"
        elif v == getattr(args, "config", None) or v == getattr(args, "gains", None):
            assert v in configs.names(), f"{page}: `{line}`: {v!r} is no shipped config"


@pytest.mark.parametrize("page, body", [(p.relative_to(ROOT).as_posix(), b) for p, b in blocks(lambda x: x == "toml")])
def test_a_toml_snippet_parses(page, body):
    try:
        d = tomllib.loads(body)
    except tomllib.TOMLDecodeError as e:
        pytest.fail(f"{page}: a TOML snippet does not parse: {e}")
    assert d, f"{page}: an empty TOML snippet"
    if set(d) <= set(CampaignFile.model_fields) and not set(d) <= {"vehicle", "reference", "wind"}:
        read = lambda: cspec.from_dict(d, root=str(ROOT))
    elif set(d) <= set(RunFile.model_fields):
        read = lambda: config.from_dict(d, str(ROOT))
    else:
        return  # not a quadftc file (e.g. a pyproject.toml table)
    try:
        read()
    except ConfigError as e:
        if "cannot read" not in str(e):  # a file the snippet names as an example (e.g. mission.csv)
            pytest.fail(f"{page}: a TOML snippet is refused: {e}")
