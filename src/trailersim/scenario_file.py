"""Scenario files: TOML in, a validated :class:`~trailersim.Scenario` out, and back.

A scenario file mirrors the fields of :class:`~trailersim.Scenario` (see ``docs/scenarios.md``)::

    vehicle = "active"
    duration = 80.0

    [params]            # the paper's vehicle (Table 3) plus overrides
    preset = "paper"
    d = 0.5

    [path]              # a tagged union on `kind`
    kind = "waypoints"
    csv = "route.csv"   # relative to this file; or points = [[x, y], ...]
    speed = 0.3

    [mpc]               # any field of MPCSettings
    Q = [100, 100, 50, 50]

    [[disturbance]]     # a list of terms, summed; each may have a window and a scale
    kind = "paper"

Reading is in two stages. First the file's structure and types are checked by pydantic models
(``extra="forbid"``: a misspelt key is an error, with a suggestion); the models are generated from
the dataclasses themselves (``dataclasses.fields`` of :class:`~trailersim.MPCSettings`,
:class:`~trailersim.SMCSettings`, :class:`~trailersim.faults.Faults`, the paths and the
disturbances), so a new field of one of them is in the schema without a change here. Then the
dataclasses are built, which check the values (ranges, lengths, consistency). Every problem of
either stage becomes one line of a :class:`ScenarioFileError`::

    route.toml: mpc.Qq: unknown key (got 100; expected one of Np, Nc, T, Q, ...; did you mean 'Q'?)

:func:`scenario_to_dict` is the inverse (a plain dict of TOML types, every field explicit), so
``scenario_from_dict(scenario_to_dict(s)) == s`` and :func:`dump_scenario` writes a file that
reads back as the same scenario, bit for bit.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import functools
import json
import re
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    create_model,
)
from pydantic_core import PydanticCustomError

from trailersim import disturbance as _dist
from trailersim import paths as _paths
from trailersim.control.mpc import MPCSettings
from trailersim.errors import ParameterError, PathError, SettingsError, TrailersimError
from trailersim.params import VehicleParams
from trailersim.simulation import Scenario

__all__ = [
    "ScenarioFileError",
    "load_scenario",
    "load_scenario_dict",
    "scenario_from_dict",
    "scenario_to_dict",
    "dump_scenario",
    "dumps_scenario",
    "canonical_json",
    "scenario_id",
    "read_toml",
    "read_waypoints_csv",
    "PATH_KINDS",
    "DISTURBANCE_KINDS",
]


class ScenarioFileError(TrailersimError, ValueError):
    """A scenario (or study) file that cannot be used; one line per problem.

    Each line reads ``<file>: <dotted.key>: <what is wrong> (got <value>; expected <...>)``.

    Attributes
    ----------
    problems : list of str
        The lines.
    """

    def __init__(self, problems, details=None):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        #: ``(dotted key, kind)`` per problem; kind is "unknown", "missing" or "value"
        self.details = list(details) if details is not None else [
            ("", "value") for _ in self.problems]
        super().__init__("\n".join(self.problems))


_CONFIG = ConfigDict(extra="forbid", frozen=True)
_VALUE_ERROR = "trailersim_value"

# ------------------------------------------------------------------------------------------------
# kinds: the tags of the tagged unions, derived from the modules' public classes

#: Tags that differ from the snake-case class name.
_PATH_TAGS = {"StraightLine": "line"}
_DIST_TAGS = {"PaperDisturbance": "paper", "NoDisturbance": "none"}
#: Disturbances that combine others: expressed by the list (Sum), `window` and `scale`.
_COMBINATORS = ("Disturbance", "Sum", "Window", "Scaled")


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def _public_dataclasses(module, base, skip=()) -> dict[str, type]:
    out = {}
    for name in module.__all__:
        obj = getattr(module, name)
        if (isinstance(obj, type) and dataclasses.is_dataclass(obj) and base in obj.__mro__
                and name not in skip):
            out[name] = obj
    return out


#: ``kind`` of a ``[path]`` table -> path class (every dataclass of :mod:`trailersim.paths`).
PATH_KINDS: dict[str, type] = {
    _PATH_TAGS.get(n, _snake(n)): c for n, c in _public_dataclasses(_paths, _paths.Path).items()
}
#: ``kind`` of a ``[[disturbance]]`` term -> disturbance class.
DISTURBANCE_KINDS: dict[str, type] = {
    _DIST_TAGS.get(n, _snake(n)): c
    for n, c in _public_dataclasses(_dist, _dist.Disturbance, _COMBINATORS).items()
}
_KIND_OF_CLASS = {c: k for k, c in {**PATH_KINDS, **DISTURBANCE_KINDS}.items()}


# ------------------------------------------------------------------------------------------------
# value types: one validator and one "expected" phrase per annotation


def _fail(problem: str, expected: str):
    raise PydanticCustomError(_VALUE_ERROR, "{problem}", {"problem": problem,
                                                          "expected": expected})


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


class _ValueType(typing.NamedTuple):
    check: typing.Callable[[Any], Any]  # returns the normalised value or raises
    expected: str
    options: tuple = ()  # the alternatives of a union


def _v_number(v):
    if _is_number(v):
        return float(v)
    _fail("not a number", "a number")


def _v_int(v):
    if _is_int(v):
        return v
    _fail("not an integer", "an integer")


def _v_bool(v):
    if isinstance(v, bool):
        return v
    _fail("not true or false", "true or false")


def _v_str(v):
    if isinstance(v, str):
        return v
    _fail("not a string", "a string")


def _list_of(item: _ValueType, length: int | None) -> _ValueType:
    n = "" if length is None else f"{length} "
    expected = f"a list of {n}{item.expected.removeprefix('a ').removeprefix('an ')}s"

    def check(v):
        if isinstance(v, np.ndarray):  # from Python callers
            v = v.tolist()
        if not isinstance(v, (list, tuple)) or (length is not None and len(v) != length):
            _fail("not " + expected, expected)
        out = []
        for i, x in enumerate(v):
            try:
                out.append(item.check(x))
            except PydanticCustomError:
                _fail(f"item {i} is not {item.expected}", expected)
        return tuple(out)

    return _ValueType(check, expected)


def _one_of(options: list[_ValueType]) -> _ValueType:
    flat: list[_ValueType] = []
    for o in options:
        for alt in o.options or (o,):
            if alt.expected not in [f.expected for f in flat]:
                flat.append(alt)
    options = flat
    expected = " or ".join(o.expected for o in options)

    def check(v):
        for o in options:
            try:
                return o.check(v)
            except PydanticCustomError:
                pass
        _fail("not " + expected, expected)

    return _ValueType(check, expected, tuple(options))


def _choice(values: tuple) -> _ValueType:
    expected = "one of " + ", ".join(json.dumps(x) for x in values)

    def check(v):
        if v in values and type(v) is type(values[values.index(v)]):
            return v
        _fail("not " + expected, expected)

    return _ValueType(check, expected)


_ANY = _ValueType(lambda v: v, "a value")
_SIMPLE = {float: _ValueType(_v_number, "a number"), int: _ValueType(_v_int, "an integer"),
           bool: _ValueType(_v_bool, "true or false"), str: _ValueType(_v_str, "a string")}


def _strip_optional(tp) -> tuple[Any, bool]:
    """``(X, True)`` for ``X | None``, ``(tp, False)`` otherwise."""
    if typing.get_origin(tp) in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) < len(typing.get_args(tp)):
            return (args[0] if len(args) == 1 else Union[tuple(args)]), True  # noqa: UP007
    return tp, False


def _value_type(tp) -> _ValueType:
    """Validator of a plain (non-section) annotation: numbers, flags, strings, tuples, unions."""
    tp, _ = _strip_optional(tp)
    if tp in _SIMPLE:
        return _SIMPLE[tp]
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            # one number for all (the dataclasses repeat it, or refuse it in their own words)
            item = _value_type(args[0])
            return _one_of([item, _list_of(item, None)])
        if args and all(a == args[0] for a in args):
            return _list_of(_value_type(args[0]), len(args))
    if origin in (Union, types.UnionType):
        return _one_of([_value_type(a) for a in args])
    if origin is Literal:
        return _choice(args)
    return _ANY


#: check function -> expected phrase, for the "missing" messages
_EXPECTED: dict[Any, str] = {}


def _annotated(vt: _ValueType):
    _EXPECTED[vt.check] = vt.expected
    return Annotated[Any, PlainValidator(vt.check)]


# ------------------------------------------------------------------------------------------------
# sections: how each annotation of a dataclass field is represented in the file


def _is_path_type(tp) -> bool:
    return isinstance(tp, type) and _paths.Path in tp.__mro__


def _is_dist_type(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, _dist.Disturbance)


def _role(tp) -> str:
    """What a field of type ``tp`` is in the file: params, path, disturbance, section or value."""
    tp, _ = _strip_optional(tp)
    if tp is VehicleParams:
        return "params"
    if _is_path_type(tp):
        return "path"
    if _is_dist_type(tp):
        return "disturbance"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return "section"
    return "value"


@functools.cache
def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _init_fields(cls) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")]


def _has_default(f: dataclasses.Field) -> bool:
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


#: Value types of particular fields that the annotation alone does not say.
_SPECIAL_VALUES = {
    (Scenario, "duration"): _one_of([_SIMPLE[float], _choice(("path",))]),
    # a file names its QP solver; a callable solver is for Python callers only
    (MPCSettings, "solver"): _SIMPLE[str],
}


def _field_annotation(cls, f: dataclasses.Field):
    tp = _hints(cls)[f.name]
    role = _role(tp)
    if role == "params":
        ann = _params_model()
    elif role == "path":
        ann = _path_union()
    elif role == "disturbance":
        ann = _disturbance_annotation()
    elif role == "section":
        ann = _section_model(_strip_optional(tp)[0])
    else:
        ann = _annotated(_SPECIAL_VALUES.get((cls, f.name)) or _value_type(tp))
    return ann


@functools.cache
def _section_model(cls) -> type[BaseModel]:
    """A pydantic model of dataclass ``cls``: one optional key per field (required if the field
    has no default), sections for nested dataclasses."""
    spec = {}
    for f in _init_fields(cls):
        spec[f.name] = (_field_annotation(cls, f), None if _has_default(f) else ...)
    return create_model(f"{cls.__name__}Section", __config__=_CONFIG, **spec)


@functools.cache
def _params_model() -> type[BaseModel]:
    spec = {"preset": (_annotated(_choice(("paper",))), None)}
    for f in dataclasses.fields(VehicleParams):
        spec[f.name] = (_annotated(_SIMPLE[float]), None)
    return create_model("VehicleParamsSection", __config__=_CONFIG, **spec)


def _kind_models(kinds: dict[str, type], extra: dict, name: str) -> list[type[BaseModel]]:
    models = []
    for kind, cls in kinds.items():
        spec = {"kind": (Literal[kind], ...)}
        if cls is _paths.Waypoints:
            spec.update(
                points=(_annotated(_list_of(_list_of(_SIMPLE[float], 2), None)), None),
                csv=(_annotated(_SIMPLE[str]), None),
                speed=(_annotated(_SIMPLE[float]), ...),
                degree=(_annotated(_SIMPLE[int]), None),
            )
        else:
            for f in _init_fields(cls):
                spec[f.name] = (_field_annotation(cls, f), None if _has_default(f) else ...)
        spec.update(extra)
        models.append(create_model(f"{cls.__name__}{name}", __config__=_CONFIG, **spec))
    return models


@functools.cache
def _path_union():
    models = _kind_models(PATH_KINDS, {}, "Path")
    return Annotated[Union[tuple(models)], Field(discriminator="kind")]  # noqa: UP007


_WINDOW = _ValueType(
    lambda v: _window_check(_list_of(_SIMPLE[float], 2).check(v)),
    "a list of 2 numbers [start, end] (s), start < end",
)


def _window_check(w):
    if not w[0] < w[1]:
        _fail("start is not before end", "[start, end] with start < end")
    return w


@functools.cache
def _term_union():
    extra = {"window": (_annotated(_WINDOW), None), "scale": (_annotated(_SIMPLE[float]), None)}
    models = _kind_models(DISTURBANCE_KINDS, extra, "Term")
    return Annotated[Union[tuple(models)], Field(discriminator="kind")]  # noqa: UP007


@functools.cache
def _disturbance_annotation():
    # a single [disturbance] table is accepted as a list of one term
    def one_or_many(v):
        return [v] if isinstance(v, Mapping) else v

    return Annotated[list[_term_union()], BeforeValidator(one_or_many)]


@functools.cache
def _scenario_model() -> type[BaseModel]:
    return _section_model(Scenario)


# ------------------------------------------------------------------------------------------------
# error messages


def _show(value, limit: int = 70) -> str:
    try:
        text = json.dumps(value, default=repr)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _walk(loc, data):
    """Dotted key of a pydantic location (the union tags dropped), and the model classes met."""
    parts, cur = [], data
    for el in loc:
        if isinstance(cur, Mapping) and cur.get("kind") == el and el not in cur:
            continue  # the tag pydantic inserts for a discriminated union
        parts.append(str(el))
        if isinstance(cur, Mapping):
            cur = cur.get(el)
        elif isinstance(cur, list) and isinstance(el, int) and el < len(cur):
            cur = cur[el]
        else:
            cur = None
    return ".".join(parts)


def _annotation_at(root: type[BaseModel], loc, data):
    """``(model, annotation)`` of the value at pydantic location ``loc`` (union tags skipped):
    the model class that validated it, if any, and the annotation it was validated against."""
    model, ann, cur = root, None, data
    for el in loc:
        if isinstance(el, int):
            cur = cur[el] if isinstance(cur, list) and el < len(cur) else None
            ann = typing.get_args(ann)[0] if typing.get_args(ann) else None
        elif isinstance(cur, Mapping) and cur.get("kind") == el and el not in cur:
            continue
        else:
            if model is None or el not in model.model_fields:
                return None, None
            ann = model.model_fields[el].annotation
            cur = cur.get(el) if isinstance(cur, Mapping) else None
        model = _resolve_model(ann, cur)
    return model, ann


def _model_at(root: type[BaseModel], loc, data) -> type[BaseModel] | None:
    """The model class that validated the mapping at ``loc``."""
    return _annotation_at(root, loc, data)[0]


def _resolve_model(ann, data) -> type[BaseModel] | None:
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    if typing.get_origin(ann) in (Union, types.UnionType):
        for a in typing.get_args(ann):
            m = _resolve_model(a, data)
            if m is not None and isinstance(data, Mapping) and "kind" in m.model_fields:
                if typing.get_args(m.model_fields["kind"].annotation) == (data.get("kind"),):
                    return m
            elif m is not None and not isinstance(data, list):
                return m
    return None


def _expected_of(model: type[BaseModel] | None, key: str) -> str:
    """The expected-value phrase of a field, for "missing" errors."""
    if model is None or key not in model.model_fields:
        return "a value"
    field = model.model_fields[key]
    for meta in field.metadata:
        if getattr(meta, "func", None) in _EXPECTED:
            return _EXPECTED[meta.func]
    sub = _resolve_model(field.annotation, None)
    if sub is not None:
        return "a table"
    return "a value"


def _format_validation_error(exc: ValidationError, data, source: str, root,
                             prefix: str) -> ScenarioFileError:
    lines, details = [], []
    for e in exc.errors(include_url=False):
        loc = e["loc"]
        key = prefix + _walk(loc, data)
        etype, ctx, got = e["type"], e.get("ctx") or {}, e.get("input")
        show_got = True
        if etype == _VALUE_ERROR:
            problem, expected = ctx["problem"], ctx["expected"]
        elif etype == "extra_forbidden":
            parent = _model_at(root, loc[:-1], data)
            allowed = [k for k in (parent.model_fields if parent else ()) if k != "kind"]
            problem = "unknown key"
            expected = "one of " + ", ".join(allowed) if allowed else "no such key"
            close = difflib.get_close_matches(str(loc[-1]), allowed, n=1, cutoff=0.6)
            if close:
                expected += f"; did you mean {close[0]!r}?"
        elif etype == "missing":
            parent = _model_at(root, loc[:-1], data)
            problem, show_got = "missing", False
            expected = _expected_of(parent, str(loc[-1]))
        elif etype in ("union_tag_invalid", "union_tag_not_found"):
            key += ".kind"
            tags = ctx.get("expected_tags") or _tags_at(root, loc, data)
            problem = "unknown kind" if etype == "union_tag_invalid" else "missing"
            got, show_got = (got.get("kind") if isinstance(got, Mapping) else got), (
                etype == "union_tag_invalid")
            expected = f"one of {tags}"
        elif etype in ("model_type", "model_attributes_type", "dict_type"):
            problem, expected = "not a table", "a table of keys"
        elif etype == "list_type":
            problem, expected = "not a list", "a list of tables"
        elif etype == "literal_error":
            problem, expected = "not allowed", ctx.get("expected", "?")
        else:
            problem, expected = e["msg"], "see docs/scenarios.md"
        lines.append(f"{source}: {key}: {problem} (" + (f"got {_show(got)}; " if show_got else "")
                     + f"expected {expected})")
        details.append((key, {"extra_forbidden": "unknown", "missing": "missing",
                              "union_tag_not_found": "missing"}.get(etype, "value")))
    return ScenarioFileError(lines, details)


def _tags_at(root, loc, data) -> str:
    """The ``kind`` tags of the tagged union at ``loc``."""
    _, ann = _annotation_at(root, loc, data)
    while typing.get_origin(ann) is Annotated:
        ann = typing.get_args(ann)[0]
    tags = []
    for member in typing.get_args(ann):
        m = _resolve_model(member, None)
        if m is not None and "kind" in m.model_fields:
            tags += [repr(t) for t in typing.get_args(m.model_fields["kind"].annotation)]
    return ", ".join(tags) or "?"


_FIELD_IN_MESSAGE = re.compile(r"^\s*(?:[A-Za-z_]\w*\.)?([A-Za-z_]\w*)(?:\[(\d+)\])?")


def _object_error(exc: Exception, source: str, key: str, section_keys) -> str:
    """One line for a dataclass's own validation error, keyed to the field it names."""
    msg = str(exc).strip().replace("\n", " ")
    m = _FIELD_IN_MESSAGE.match(msg)
    if m and m.group(1) in section_keys:
        key = (key + "." if key else "") + m.group(1) + (f".{m.group(2)}" if m.group(2) else "")
    return f"{source}: {key or '(scenario)'}: {msg}"


# ------------------------------------------------------------------------------------------------
# reading


def read_toml(path) -> dict:
    """Parse a TOML file; a syntax error names the file and the line.

    Raises
    ------
    ScenarioFileError
    """
    path = FsPath(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioFileError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioFileError(f"{path}: cannot be read: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        where = f"line {m.group(1)}" if m else "end of file"
        raise ScenarioFileError(f"{path}: {where}: invalid TOML: {msg}") from None


def read_waypoints_csv(path, source: str = "", key: str = "path.csv") -> np.ndarray:
    """Read waypoints from a CSV file: columns x, y [m], with or without a header line.

    With a header, the columns named ``x`` and ``y`` (any case) are used and others ignored;
    without one, the first two columns. Blank lines and lines starting with ``#`` are skipped.
    Parsed as numbers (``float``), never evaluated.

    Returns
    -------
    ndarray, shape (N, 2)

    Raises
    ------
    ScenarioFileError
        Naming the scenario file, the key, the CSV file and the line.
    """
    where = f"{source}: {key}" if source else key
    path = FsPath(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ScenarioFileError(
            f"{where}: cannot read the waypoints file (got {str(path)!r}; expected a CSV file "
            f"with columns x, y: {exc.strerror or exc})") from None
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ScenarioFileError(f"{where}: {path}: no waypoints (expected lines 'x, y')")
    cols = (0, 1)
    first = [c.strip().lower() for c in rows[0][1]]
    if not all(_parses(c) for c in first[:2]):
        if "x" not in first or "y" not in first:
            raise ScenarioFileError(
                f"{where}: {path}: line {rows[0][0]}: header {rows[0][1]} has no columns x and y "
                "(expected a header naming x and y, or numbers only)")
        cols = (first.index("x"), first.index("y"))
        rows = rows[1:]
    pts = []
    for lineno, r in rows:
        try:
            pts.append((float(r[cols[0]]), float(r[cols[1]])))
        except (ValueError, IndexError):
            raise ScenarioFileError(
                f"{where}: {path}: line {lineno}: not a point (got {','.join(r)!r}; expected two "
                "numbers x, y [m])") from None
    return np.array(pts, dtype=float).reshape(-1, 2)


def _parses(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _resolve_files(data: dict, base_dir, source: str, prefix: str = "") -> dict:
    """Replace ``path.csv`` by the points it holds (so the dict is self-contained), and a single
    ``[disturbance]`` table by a list of one term."""
    if isinstance(data.get("disturbance"), Mapping):
        data = {**data, "disturbance": [data["disturbance"]]}
    path = data.get("path")
    if isinstance(path, Mapping) and path.get("kind") == "waypoints" and "csv" in path:
        csv_path = path["csv"]
        if isinstance(csv_path, str):
            if "points" in path:
                raise ScenarioFileError(
                    f"{source}: {prefix}path: both points and csv given (expected one of them)")
            full = FsPath(csv_path)
            if not full.is_absolute() and base_dir is not None:
                full = FsPath(base_dir) / full
            pts = read_waypoints_csv(full, source, prefix + "path.csv")
            path = {k: v for k, v in path.items() if k != "csv"}
            path["points"] = pts.tolist()
            data = {**data, "path": path}
    return data


def load_scenario_dict(path) -> dict:
    """The content of a scenario file as a self-contained dict (waypoint CSVs read in), checked.

    Raises
    ------
    ScenarioFileError
    """
    path = FsPath(path)
    data = _resolve_files(read_toml(path), path.parent, str(path))
    scenario_from_dict(data, source=str(path))  # validate
    return data


def load_scenario(path) -> Scenario:
    """Read a scenario file.

    Parameters
    ----------
    path : str or path-like
        A TOML file (format: ``docs/scenarios.md``). A waypoints CSV named in it is read
        relative to the file.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioFileError
        One line per problem, each naming the file, the key, the value and what is expected.
    """
    path = FsPath(path)
    return scenario_from_dict(read_toml(path), source=str(path), base_dir=path.parent)


def scenario_from_dict(mapping: Mapping, source: str = "<dict>", base_dir=None,
                       _prefix: str = "") -> Scenario:
    """Build a :class:`~trailersim.Scenario` from the content of a scenario file.

    Parameters
    ----------
    mapping : Mapping
        As parsed from TOML (or as returned by :func:`scenario_to_dict`).
    source : str
        Named in error messages (the file).
    base_dir : path, optional
        Folder against which a relative waypoints ``csv`` is resolved (default: the current one).

    Raises
    ------
    ScenarioFileError
    """
    if not isinstance(mapping, Mapping):
        raise ScenarioFileError(f"{source}: (scenario): not a table (got {_show(mapping)}; "
                                "expected a table of keys)")
    data = _resolve_files(dict(mapping), base_dir, source, _prefix)
    root = _scenario_model()
    try:
        model = root.model_validate(data)
    except ValidationError as exc:
        raise _format_validation_error(exc, data, source, root, _prefix) from None
    return _build(Scenario, model.model_dump(exclude_unset=True), source, _prefix)


def _build(cls, values: dict, source: str, key: str):
    """Build dataclass ``cls`` from validated ``values``; every problem collected."""
    problems, kwargs = [], {}
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for name, value in values.items():
        sub = f"{key}{name}" if not key or key.endswith(".") else f"{key}.{name}"
        try:
            kwargs[name] = _build_value(hints[name], value, source, sub)
        except ScenarioFileError as exc:
            problems += exc.problems
        except (SettingsError, ParameterError, PathError) as exc:
            section_keys = value.keys() if isinstance(value, Mapping) else ()
            section_keys = set(section_keys) | _field_names_of(hints[name])
            problems.append(_object_error(exc, source, sub, section_keys))
    if problems:
        raise ScenarioFileError(problems)
    if cls is Scenario and kwargs.get("duration") == "path":
        path = kwargs.get("path", Scenario().path)
        if path.duration is None:
            raise ScenarioFileError(
                f"{source}: {key}duration: the path is unbounded (got \"path\"; expected a "
                "number of seconds)")
        kwargs["duration"] = float(path.duration)
    try:
        return cls(**kwargs)
    except (SettingsError, ParameterError, PathError) as exc:
        raise ScenarioFileError(_object_error(exc, source, key.rstrip("."), names)) from None


def _field_names_of(tp) -> set[str]:
    tp, _ = _strip_optional(tp)
    if tp is VehicleParams or (isinstance(tp, type) and dataclasses.is_dataclass(tp)):
        return {f.name for f in dataclasses.fields(tp)}
    return set()


def _build_value(tp, value, source: str, key: str):
    if value is None:
        return None
    role = _role(tp)
    if role == "params":
        overrides = {k: v for k, v in value.items() if k != "preset"}
        return VehicleParams.paper().replace(**overrides)
    if role == "path":
        return _build_path(value, source, key)
    if role == "disturbance":
        return _build_disturbance(value, source, key)
    if role == "section":
        return _build(_strip_optional(tp)[0], value, source, key)
    return value


@functools.lru_cache(maxsize=64)
def _cached_waypoints(points: tuple, speed: float, degree) -> _paths.Waypoints:
    kwargs = {} if degree is None else {"degree": degree}
    return _paths.Waypoints(np.array(points, dtype=float), speed, **kwargs)


def _build_path(value: dict, source: str, key: str):
    kind = value["kind"]
    cls = PATH_KINDS[kind]
    args = {k: v for k, v in value.items() if k != "kind"}
    if cls is _paths.Waypoints:
        if "csv" in args:  # only when not resolved (scenario_from_dict resolves it)
            raise ScenarioFileError(f"{source}: {key}.csv: not read (expected points)")
        if "points" not in args:
            raise ScenarioFileError(
                f"{source}: {key}: no points (expected points = [[x, y], ...] or csv = "
                "\"file.csv\")")
        # the spline fit takes ~0.1 s: reuse it for the runs of a study that share the path
        return _cached_waypoints(tuple(args["points"]), args["speed"], args.get("degree"))
    sub = {}
    hints = _hints(cls)
    for name, v in args.items():
        sub[name] = _build_value(hints[name], v, source, f"{key}.{name}")
    return cls(**sub)


def _build_disturbance(terms: list, source: str, key: str):
    built, problems = [], []
    for i, term in enumerate(terms):
        cls = DISTURBANCE_KINDS[term["kind"]]
        args = {k: v for k, v in term.items() if k not in ("kind", "window", "scale")}
        try:
            d = cls(**args)
            if "scale" in term:
                d = _dist.Scaled(d, term["scale"])
            if "window" in term:
                d = _dist.Window(d, *term["window"])
        except SettingsError as exc:
            problems.append(_object_error(exc, source, f"{key}.{i}",
                                          set(term) | {f.name for f in dataclasses.fields(cls)}))
            continue
        if not isinstance(d, _dist.NoDisturbance):
            built.append(d)
    if problems:
        raise ScenarioFileError(problems)
    if not built:
        return _dist.NoDisturbance()
    return built[0] if len(built) == 1 else _dist.Sum(tuple(built))


# ------------------------------------------------------------------------------------------------
# writing


def scenario_to_dict(scenario: Scenario) -> dict:
    """The scenario as a plain dict of TOML types, every field explicit (None fields omitted).

    ``scenario_from_dict(scenario_to_dict(s)) == s``; the vehicle parameters are written as the
    preset plus the fields that differ from it.

    Raises
    ------
    ScenarioFileError
        For a disturbance that is not a sum of terms with optional window and scale.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario_to_dict needs a Scenario, got {type(scenario).__name__}")
    return _dataclass_to_dict(scenario, "")


def _dataclass_to_dict(obj, key: str) -> dict:
    out = {}
    hints = _hints(type(obj))
    for f in _init_fields(type(obj)):
        value = getattr(obj, f.name)
        if value is None:
            if _has_default(f) and _default_of(f) is not None:
                raise ScenarioFileError(
                    f"<scenario>: {key}{f.name}: None cannot be written in TOML (expected a value)")
            continue
        out[f.name] = _to_plain(hints[f.name], value, f"{key}{f.name}")
    return out


def _default_of(f: dataclasses.Field):
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def _to_plain(tp, value, key: str):
    role = _role(tp)
    if role == "params":
        paper = VehicleParams.paper().to_dict()
        return {"preset": "paper",
                **{k: v for k, v in value.to_dict().items() if v != paper[k]}}
    if role == "path":
        return _path_to_dict(value, key)
    if role == "disturbance":
        return _disturbance_to_list(value, key)
    if role == "section" or dataclasses.is_dataclass(value):
        return _dataclass_to_dict(value, key + ".")
    if callable(value):
        raise ScenarioFileError(
            f"<scenario>: {key}: the Python callable {getattr(value, '__name__', value)!r} cannot "
            "be written to a scenario file (expected a name, e.g. a QP solver's)")
    return _plain(value)


def _plain(value):
    if isinstance(value, (tuple, list, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    return value


def _path_to_dict(path, key: str) -> dict:
    kind = _KIND_OF_CLASS.get(type(path))
    if kind is None:
        raise ScenarioFileError(
            f"<scenario>: {key}: a {type(path).__name__} cannot be written to a scenario file "
            f"(expected one of the paths {', '.join(PATH_KINDS)})")
    out = {"kind": kind}
    if isinstance(path, _paths.Waypoints):
        out.update(points=_plain(path.points), speed=float(path.speed), degree=int(path.degree))
        return out
    out.update(_dataclass_to_dict(path, key + "."))
    return out


def _disturbance_to_list(d, key: str) -> list[dict]:
    if isinstance(d, _dist.NoDisturbance):
        return []
    terms = d.terms if isinstance(d, _dist.Sum) else (d,)
    return [_term_to_dict(t, f"{key}.{i}") for i, t in enumerate(terms)]


def _term_to_dict(t, key: str) -> dict:
    window = scale = None
    if isinstance(t, _dist.Window):
        window, t = [float(t.start), float(t.end)], t.inner
    if isinstance(t, _dist.Scaled):
        scale, t = float(t.factor), t.inner
    if window is None and isinstance(t, _dist.Window):  # Scaled(Window(x)): same function
        window, t = [float(t.start), float(t.end)], t.inner
    kind = _KIND_OF_CLASS.get(type(t))
    if kind is None or isinstance(t, _dist.NoDisturbance) and (window or scale):
        raise ScenarioFileError(
            f"<scenario>: {key}: {t!r} cannot be written as a disturbance term (expected a sum "
            f"of {', '.join(DISTURBANCE_KINDS)} terms, each with an optional window and scale)")
    out = {"kind": kind, **_dataclass_to_dict(t, key + ".")}
    if scale is not None:
        out["scale"] = scale
    if window is not None:
        out["window"] = window
    return out


def canonical_json(obj) -> str:
    """Compact JSON with sorted keys: the same content always gives the same text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)


def scenario_id(scenario: Scenario) -> str:
    """A stable id of a scenario: the first 16 hex digits of the SHA-256 of the canonical JSON
    of :func:`scenario_to_dict` (equal scenarios, equal ids; any change of a field, a new id)."""
    import hashlib

    return hashlib.sha256(canonical_json(scenario_to_dict(scenario)).encode()).hexdigest()[:16]


def dumps_scenario(scenario: Scenario) -> str:
    """The scenario as TOML text (see :func:`scenario_to_dict`)."""
    import tomli_w

    return tomli_w.dumps(scenario_to_dict(scenario))


def dump_scenario(scenario: Scenario, path) -> FsPath:
    """Write the scenario as a TOML file, atomically; it reads back as the same scenario."""
    from trailersim.io import atomic_write_text

    return atomic_write_text(path, dumps_scenario(scenario))
