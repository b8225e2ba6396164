"""A property-based fuzzer of case files: whatever a file holds, ``load_config`` then
``build_case`` give a valid :class:`~robustmbs.study.Case` or one clear
:class:`~robustmbs.errors.InputError`, never another exception (issue 12: "every bad input a
clear error").

The documents are the embedded reference study (``default_config().model_dump()``) and the
quarter-car case of ``test_cases.quarter_case`` with random mutations of every real key and
value (wrong types, out-of-range, NaN and infinities, huge and negative numbers, unknown keys,
empty lists, deep nesting, unicode names and shell patterns), random documents from scratch,
and random bytes (non-UTF-8, truncated, spliced). Each document is written as a TOML file by
the small writer below (it writes NaN, infinities and integers beyond 64 bits, which the
standard library reads). Nothing is run: validation and building only. ``derandomize`` makes
the examples the same on every run (reproducible in CI).
"""

from __future__ import annotations

import copy
import inspect
import math
import re
import tomllib
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robustmbs import models
from robustmbs.errors import InputError
from robustmbs.study import Case, build_case, default_config, load_config

from .test_cases import quarter_case

FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# -- a TOML writer that can write what the fuzzer draws -----------------------------------------
def _key(k: str) -> str:
    return _string(k)


def _string(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v if x is not None) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items() if x is not None) + "}"
    raise TypeError(f"no TOML for {type(v).__name__}")


def to_toml(doc: dict[str, Any]) -> str:
    """A TOML document: plain keys first, then one ``[table]`` per table and one
    ``[[array]]`` entry per table of an array of tables (None, TOML's missing value, omitted)."""
    lines, tables = [], []
    for k, v in doc.items():
        if v is None:
            continue
        if isinstance(v, dict) and v:
            tables.append(f"[{_key(k)}]")
            tables += [f"{_key(kk)} = {_value(vv)}" for kk, vv in v.items() if vv is not None]
        elif isinstance(v, list | tuple) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                tables.append(f"[[{_key(k)}]]")
                tables += [f"{_key(kk)} = {_value(vv)}" for kk, vv in x.items() if vv is not None]
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    return "\n".join(lines + tables) + "\n"


def _plain(v: Any) -> Any:
    """A model_dump as TOML's data: tuples as lists."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return v


def test_the_writer_round_trips_the_reference_study(tmp_path):
    # the writer is part of the fuzzer: a document it writes must read back as itself
    p = tmp_path / "case.toml"
    p.write_text(to_toml(_plain(default_config().model_dump())), "utf-8")
    assert load_config(p) == default_config()
    p.write_text(to_toml({"a": [float("nan"), -math.inf, 2**70, "\x00\"\\é"], "t": {"k": {"x": []}}}), "utf-8")
    got = tomllib.loads(p.read_text("utf-8"))
    assert math.isnan(got["a"][0]) and got["a"][1:] == [-math.inf, 2**70, "\x00\"\\é"] and got["t"] == {"k": {"x": []}}


# -- what the fuzzer draws ----------------------------------------------------------------------
BASES = {"reference": _plain(default_config().model_dump()), "quarter car": _plain(quarter_case())}


def _keys_of(v: Any, out: set[str]) -> set[str]:
    if isinstance(v, dict):
        for k, x in v.items():
            out.add(k)
            _keys_of(x, out)
    elif isinstance(v, list):
        for x in v:
            _keys_of(x, out)
    return out


#: every key of the format (put in the wrong place, they are unknown keys that look right)
REAL_KEYS = sorted(set().union(*(_keys_of(b, set()) for b in BASES.values())))
#: the models' names, patterns that match several or none, and the format's own words
NAMES = ["sprung", "unsprung", "road", "suspension", "tyre", "guide_road", "road_drive", "body", "seat_fl",
         "seat_rl", "wheel_fl", "road_fl", "road_rr", "suspension_fl", "tyre_*", "seat_*", "cushion_*",
         "suspension_*", "road_drive_*", "*", "?", "**", "[", "[!a-z]", "tyre_[", "[]", "", " ", "\x00", "é",
         "名前", "🚗", "G1", "G2", "d3", "d5", "comfort", "damping", "stiffness", "mass", "point_x", "rest_length",
         "acceleration", "element_force", "relative_displacement", "Wk", "Wd", "none", "iso8608", "psd",
         "calibrate", "auto", "nested", "Nelder-Mead", "rk4", "rk4-numba", "serial", "process", "dask",
         "tcp://127.0.0.1:1", "D", "H", "Z"]
#: factories that are safe to import: the built-ins, a module of the package, modules that do
#: not exist, a module that is not a factory (the fuzzer must never import an arbitrary module)
FACTORIES = ["reference_vehicle", "quarter_car", "robustmbs.models:quarter_car", "robustmbs.models:quarter_car_frf",
             "robustmbs.models:no_such_factory", "zz_fuzz_absent:build", "zz_fuzz_absent.sub:build", "json:dumps",
             "math:pi", "quarter_car:", ":build", "a b:c", "reference_vehicle()"]
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e-300, 1e-12, 0.5, 0.999999, 1.0, 1.5,
                  1e12, 1e300, -1e300, 1.7976931348623157e308, -1.0, 2.0**64]
SPECIAL_INTS = [0, 1, -1, 2, 3, 2**31, 2**53 + 1, 2**63 - 1, 2**63, 2**64 + 1, -(2**63) - 1, 10**30, -(10**30)]

scalars = st.one_of(
    st.booleans(),
    st.sampled_from(SPECIAL_INTS),
    st.integers(-(2**80), 2**80),
    st.sampled_from(SPECIAL_FLOATS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(NAMES),
    st.text(max_size=12),
)
keys = st.one_of(st.sampled_from(REAL_KEYS), st.text(min_size=0, max_size=10))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=4),
                      max_leaves=8)


def _nested(depth: int, table: bool) -> Any:
    v: Any = 1.0
    for _ in range(depth):
        v = {"x": v} if table else [v]
    return v


# nested values in a document (the writer recurses: a few hundred levels at most); deeper
# nesting, the parser's limit, is drawn as raw text in damaged_bytes
deep = st.builds(_nested, st.sampled_from([2, 20, 150]), st.booleans())


def _paths(v: Any, here: tuple = ()) -> list[tuple]:
    out = [here] if here else []
    if len(here) > 12:  # inside a deep value drawn before: mutate it as a whole
        return out
    if isinstance(v, dict):
        for k, x in v.items():
            out += _paths(x, (*here, k))
    elif isinstance(v, list):
        for i, x in enumerate(v):
            out += _paths(x, (*here, i))
    return out


def _near(draw: Any, old: Any) -> Any:
    """A value of the old one's type near the edge of what it means: another sign, scale or
    length; the names of other things."""
    if isinstance(old, bool):
        return not old
    if isinstance(old, int | float):
        return draw(st.sampled_from([-old, old * 1e300 if isinstance(old, float) else old * 10**20, old + 1, old - 1,
                                     0 * old, old / 3 if old else 1e-300, float(old), int(old) if math.isfinite(old)
                                     else 0, math.nan, math.inf]))
    if isinstance(old, str):
        return draw(st.sampled_from(NAMES) | st.text(max_size=8) | st.just(old + draw(st.sampled_from(NAMES))))
    if isinstance(old, list):
        choice = draw(st.sampled_from(["empty", "drop", "repeat", "extend", "nest"]))
        if choice == "empty" or not old:
            return []
        if choice == "drop":
            return old[:-1]
        if choice == "repeat":
            return old + old
        if choice == "extend":
            return [*old, draw(values)]
        return [old]
    if isinstance(old, dict):
        return {} if draw(st.booleans()) else {**old, draw(keys): draw(values)}
    return draw(values)


def _set(doc: Any, path: tuple, value: Any) -> None:
    # path: keys and indices from the document's top (one key: a top-level entry)
    for p in path[:-1]:
        doc = doc[p]
    doc[path[-1]] = value


def _delete(doc: Any, path: tuple) -> None:
    for p in path[:-1]:
        doc = doc[p]
    del doc[path[-1]]


def _safe_factory(doc: Any) -> Any:
    # a factory spec the fuzzer made up must never name a real module to import
    model = doc.get("model") if isinstance(doc, dict) else None
    if isinstance(model, dict) and isinstance(model.get("factory"), str) and model["factory"] not in FACTORIES:
        model["factory"] = "zz_fuzz_absent_" + re.sub(r"\W", "_", model["factory"]) + ":f"
    return doc


@st.composite
def mutated_documents(draw: Any, *, arguments: bool = False) -> dict[str, Any]:
    """A base document with 1-4 mutations of its keys and values (``arguments``: of the
    factory's keywords, ``[model.arguments]``, instead)."""
    base = draw(st.sampled_from(sorted(BASES)))
    doc = copy.deepcopy(BASES[base])
    if arguments:
        factory = "reference_vehicle" if base == "reference" else "quarter_car"
        params = list(inspect.signature(getattr(models, factory)).parameters)
        # mostly the factory's own keywords (an unknown one is a TypeError, already handled)
        real = st.sampled_from(params)
        triples = st.lists(st.sampled_from(SPECIAL_FLOATS) | st.floats(), min_size=2, max_size=4)
        args = draw(st.dictionaries(st.one_of(real, real, real, keys),
                                    st.one_of(values, deep, st.sampled_from(SPECIAL_FLOATS), triples),
                                    min_size=1, max_size=3))
        doc["model"] = {"factory": factory, "arguments": args}
        return doc
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(doc) if isinstance(doc, dict) else []
        op = draw(st.sampled_from(["near", "value", "deep", "delete", "unknown", "factory"]))
        if op == "factory":
            if isinstance(doc.get("model"), dict):
                doc["model"]["factory"] = draw(st.sampled_from(FACTORIES))
            continue
        if op == "unknown" or not paths:
            tables = [p for p in paths if isinstance(_get(doc, p), dict)]
            where = draw(st.sampled_from([(), *tables]))
            _set(doc, (*where, draw(keys)), draw(values | deep if where else values))
            continue
        path = draw(st.sampled_from(paths))
        if op == "delete":
            _delete(doc, path)
        elif op == "near":
            _set(doc, path, _near(draw, _get(doc, path)))
        elif op == "deep":
            _set(doc, path, draw(deep))
        else:
            _set(doc, path, draw(values))
    return _safe_factory(doc)


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


random_documents = st.dictionaries(keys, values | deep, max_size=6).map(_safe_factory)


# -- the property -------------------------------------------------------------------------------
def _case_or_input_error(path: Path) -> Case | InputError:
    """Load and build; an InputError is an outcome, every other exception (a warning
    included: they are errors here) fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning from NaN arithmetic is a silently wrong number
        try:
            cfg = load_config(path)
            case = build_case(cfg)
        except InputError as err:
            message = str(err)
            assert message.strip(), "an InputError without a message"
            assert "Traceback" not in message
            return err
    assert isinstance(case, Case)
    # a valid case is a usable one: its box, start and targets are numbers of the right shape
    assert case.n_d == len(cfg.design.variables) >= 1 and case.n_g == len(cfg.performance) >= 1
    assert np.all(np.isfinite(case.lower)) and np.all(np.isfinite(case.upper)) and np.all(case.lower < case.upper)
    assert np.all((case.lower <= case.d_init) & (case.d_init <= case.upper))
    assert np.all(np.isfinite(case.target)) and case.target.shape == (case.n_g,)
    return case


def _write(tmp_path: Path, data: bytes) -> Path:
    p = tmp_path / "fuzz.toml"
    p.write_bytes(data)
    return p


@FUZZ
@given(doc=mutated_documents())
def test_mutated_case_files_give_a_case_or_an_input_error(doc, tmp_path):
    _case_or_input_error(_write(tmp_path, to_toml(doc).encode("utf-8")))


@FUZZ
@given(doc=mutated_documents(arguments=True))
def test_the_factorys_arguments_give_a_case_or_an_input_error(doc, tmp_path):
    _case_or_input_error(_write(tmp_path, to_toml(doc).encode("utf-8")))


@st.composite
def damaged_bytes(draw: Any) -> bytes:
    """A document's bytes damaged: random bytes spliced in or replacing a slice, cut short,
    another encoding, a byte-order mark; or random bytes and random documents outright."""
    kind = draw(st.sampled_from(["splice", "replace", "truncate", "utf16", "bom", "binary", "random", "deep"]))
    if kind == "random":
        return to_toml(draw(random_documents)).encode("utf-8")
    if kind == "binary":
        return draw(st.binary(max_size=200))
    if kind == "deep":
        depth = draw(st.sampled_from([50, 500, 5000, 50000]))
        opener, closer = draw(st.sampled_from([("[", "]"), ("{a=", "}")]))
        return f"x = {opener * depth}1{closer * depth}\n".encode()
    text = to_toml(copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])).encode("utf-8")
    at = draw(st.integers(0, len(text)))
    if kind == "splice":
        return text[:at] + draw(st.binary(min_size=1, max_size=16)) + text[at:]
    if kind == "replace":
        return text[:at] + draw(st.binary(max_size=16)) + text[at + draw(st.integers(1, 64)):]
    if kind == "truncate":
        return text[:at]
    if kind == "utf16":
        return text.decode("utf-8").encode("utf-16")
    return b"\xef\xbb\xbf" + text


@FUZZ
@given(data=damaged_bytes())
def test_damaged_and_random_bytes_give_a_case_or_an_input_error(data, tmp_path):
    _case_or_input_error(_write(tmp_path, data))
