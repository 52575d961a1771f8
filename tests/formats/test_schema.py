"""The file formats' models (formats.schema): unknown keys refused at every table level with the dotted field
named, one line per error, JSON schemas that list every key the shipped configs use, and every key an error
message names is a key of some format."""

import glob
import re
import tomllib
import types
import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

import quadftc_jax
from quadftc_jax.formats.limits import ConfigError
from quadftc_jax.formats.schema import FORMATS
from quadftc_jax.formats.schema.common import dotted, read

PKG = Path(quadftc_jax.__file__).parent
SAMPLE = {"channel": "x", "t0": 1.0, "dist": "fixed", "value": 1.0}  # values of required fields


def _members(tp):
    """The model types a field's annotation holds, each with whether the field is a list of them."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        return _members(args[0])
    if origin in (typing.Union, types.UnionType):
        return [m for a in args for m in _members(a)]
    if origin is list:
        return [(m, True) for m, _ in _members(args[0])]
    return [(tp, False)] if isinstance(tp, type) and issubclass(tp, BaseModel) else []


def _tables(model, loc=()):
    """(loc, model) of every table under ``model``, itself included."""
    yield loc, model
    for name, info in model.model_fields.items():
        for sub, listed in _members(info.annotation):
            yield from _tables(sub, (*loc, name, 0) if listed else (*loc, name))


def _data(model, loc, leaf):
    """A table of ``model`` holding ``leaf`` (a table) at ``loc``, its required fields filled."""
    base = {k: SAMPLE[k] for k, f in model.model_fields.items() if f.is_required()}
    if not loc:
        return {**base, **leaf}
    name, rest = loc[0], loc[1:]
    listed = bool(rest) and isinstance(rest[0], int)
    sub = next(m for m, _ in _members(model.model_fields[name].annotation)
               if _reaches(m, rest[1:] if listed else rest, leaf))
    inner = _data(sub, rest[1:] if listed else rest, leaf)
    return {**base, name: [inner] if listed else inner}


def _reaches(model, loc, leaf):
    if not loc:
        return ("dist" in model.model_fields) == ("dist" in leaf)
    name = loc[0]
    if name not in model.model_fields:
        return False
    rest = loc[1:]
    listed = bool(rest) and isinstance(rest[0], int)
    subs = _members(model.model_fields[name].annotation)
    return any(_reaches(m, rest[1:] if listed else rest, leaf) for m, _ in subs)


CASES = [(fmt, loc, model) for fmt, root in FORMATS.items() for loc, model in _tables(root)]


@pytest.mark.parametrize("fmt, loc, model", CASES, ids=[f"{f}:{dotted(loc) or '-'}" for f, loc, _ in CASES])
def test_every_table_refuses_an_unknown_key_naming_it(fmt, loc, model):
    leaf = {**({"dist": "fixed", "value": "x" if loc[-1:] == ("channel",) else 1.0} if "dist" in model.model_fields
               else {k: SAMPLE[k] for k, f in model.model_fields.items() if f.is_required()}), "bogus": 1}
    root = FORMATS[fmt]
    with pytest.raises(ConfigError) as e:
        read(root, _data(root, loc, leaf))
    msg = str(e.value)
    assert "\n" not in msg and "unknown" in msg, msg
    if loc or fmt != "tune":  # the tune file names an unknown section
        assert f"unknown key(s) {dotted((*loc, 'bogus'))};" in msg, msg
    else:
        assert "'bogus'" in msg


@pytest.mark.parametrize("fmt, data, field", [
    ("run", {"sim": {"dt": 0.1}}, "sim.dt = 0.1; must be a finite number in (0, 0.005]"),
    ("run", {"sim": {"sign": "smooth"}}, "sim.sign = 'smooth'; expected"),
    ("run", {"fault": [{"channel": "x", "severity": "a", "t0": 1.0}]}, "fault[0].severity = 'a'"),
    ("run", {"seed": 2**32}, "seed = 4294967296; must be an integer in [0, 4294967295]"),
    ("gains", {"nftsm": {"k1": "a"}}, "nftsm.k1 = 'a'"),
    ("gains", {"se3": {"k_x": [1.0, 2.0]}}, "se3.k_x = [1.0, 2.0]; has shape (2,)"),
    ("campaign", {"campaign": {"seed": -1}}, "campaign.seed = -1; must be an integer"),
    ("campaign", {"vary": {"load": {"rho0": {"dist": "uniform", "low": 0, "high": "x"}}}}, "vary.load.rho0.high"),
    ("campaign", {"vary": {"noise": {"dist": "poisson"}}}, "vary.noise.dist = 'poisson'; expected"),
    ("campaign", {"vary": {"gains": {"nftsm": {"k1": {"z": -1.0}}}}}, "vary.gains.nftsm.k1.z ranges over"),
    ("tune", {"gradient_free": {"methods": ["nelder"]}}, "gradient_free.methods[0] = 'nelder'; expected"),
    ("tune", {"train": {"n": 0}}, "train.n = 0; must be an integer in [1, 10000]"),
    ("tune", {"objective": {"weights": {"pos": -1}}}, "objective.weights.pos = -1; must be a finite number >= 0"),
    ("falsify", {"falsify": {"budget": 0}}, "falsify.budget = 0; must be an integer in [1, 1000000]"),
    ("falsify", {"falsify": {"verify": 1}}, "falsify.verify = 1 must be true or false"),
    ("requirements", {"tilt": {"max_deg": 0}}, "tilt.max_deg = 0; must be a finite number > 0"),
])
def test_a_bad_value_is_one_line_naming_the_dotted_field(fmt, data, field):
    with pytest.raises(ConfigError) as e:
        read(FORMATS[fmt], data)
    assert "\n" not in str(e.value) and field in str(e.value), str(e.value)


def _resolve(s, defs):
    while "$ref" in s:
        s = defs[s["$ref"].rsplit("/", 1)[1]]
    return s


def _options(s, defs):
    s = _resolve(s, defs)
    return [s] + [o for sub in s.get("anyOf", []) for o in _options(sub, defs)]


def _missing(schema, defs, value, where=""):
    """Dotted keys of the parsed TOML ``value`` that ``schema`` does not list."""
    out = []
    if isinstance(value, list):
        items = [o["items"] for o in _options(schema, defs) if "items" in o]
        return [m for i, v in enumerate(value) if isinstance(v, dict) for m in _missing(items[0], defs, v, where)]
    if not isinstance(value, dict):
        return out
    for k, v in value.items():
        props = [o["properties"][k] for o in _options(schema, defs) if k in o.get("properties", {})]
        free = [o["additionalProperties"] for o in _options(schema, defs) if o.get("additionalProperties")]
        if props:
            out += _missing(props[0], defs, v, f"{where}{k}.")
        elif free:
            out += _missing(free[0], defs, v, f"{where}{k}.") if isinstance(free[0], dict) else []
        else:
            out.append(where + k)
    return out


def _format(d: dict) -> str:
    from quadftc_jax import configs

    if d and set(d) <= configs.GAINS_GROUPS:
        return "gains"
    if {"train", "optimizer", "gradient_free", "objective"} & set(d):
        return "tune"
    if "falsify" in d:
        return "falsify"
    return "campaign" if {"campaign", "vary"} & set(d) else "run"


SHIPPED = sorted(glob.glob(str(PKG / "configs" / "*.toml")) + glob.glob("sweeps/*.toml")
                 + [str(PKG / "campaign" / "default.toml")])


def test_shipped_configs_exist():
    assert len(SHIPPED) >= 5


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: Path(p).name)
def test_the_json_schema_lists_every_key_of_the_shipped_configs(path):
    with open(path, "rb") as f:
        d = tomllib.load(f)
    fmt = _format(d)
    schema = FORMATS[fmt].model_json_schema()
    assert _missing(schema, schema.get("$defs", {}), d) == [], (fmt, path)
    read(FORMATS[fmt], d)  # and its model reads it


def test_every_format_has_a_json_schema_with_descriptions():
    for fmt, model in FORMATS.items():
        schema = model.model_json_schema()
        assert schema["type"] == "object" and schema["additionalProperties"] is False, fmt
        for name, sub in schema.get("$defs", {}).items():
            for key, prop in sub.get("properties", {}).items():
                assert "description" in prop or "$ref" in prop or "anyOf" in prop and any(
                    "$ref" in o for o in prop["anyOf"]), (fmt, name, key)


# every dotted key a reader's message names, e.g. "set sim.actuators" or "gradient_free.methods"
SECTIONS = ("sim", "vary", "campaign", "train", "validation", "heldout", "objective", "optimizer", "gradient_free",
            "gains", "ppf", "requirements", "falsify")
KEY = re.compile(r"(?<![\w.])(" + "|".join(SECTIONS) + r")((?:\.[A-Za-z_]\w*|\[\{?\w*\}?\])+)(?!\w*\()")
SOURCES = ["formats/**/*.py", "campaign/spec.py", "tune/*.py", "falsify/*.py", "verdicts/requirements.py",
           "model/params.py", "tools/cli.py"]


def _named_keys():
    for pattern in SOURCES:
        for path in glob.glob(str(PKG / pattern), recursive=True):
            text = Path(path).read_text(encoding="utf-8")
            for m in re.finditer(r"(f?)(\"[^\"\n]*\"|'[^'\n]*')", text):
                for k in KEY.finditer(m.group(2)):
                    if not k.group(2).endswith(".toml"):  # a file name, not a key
                        yield Path(path).relative_to(PKG).as_posix(), k.group(1) + k.group(2)


def _exists(key: str) -> bool:
    parts = [p for p in re.split(r"\.|\[[^\]]*\]", key) if p]
    for model in FORMATS.values():
        schema = model.model_json_schema()
        defs, node = schema.get("$defs", {}), schema
        for p in parts:
            props = [o["properties"][p] for o in _options(node, defs) if p in o.get("properties", {})]
            items = [o["items"] for o in _options(node, defs) if "items" in o]
            props = props or [o["properties"][p] for i in items for o in _options(i, defs)
                              if p in o.get("properties", {})]
            if not props:
                break
            node = props[0]
        else:
            return True
    return False


def test_every_key_an_error_message_names_exists():
    keys = set(_named_keys())
    assert len(keys) > 30
    assert sorted((f, k) for f, k in keys if not _exists(k)) == []
