"""The value-type language of the input files, and the pydantic models generated from it.

Each annotation of a dataclass field (:class:`~trailersim.Scenario`,
:class:`~trailersim.MPCSettings`, :class:`~trailersim.SMCSettings`,
:class:`~trailersim.sim.faults.Faults`, the paths, the disturbances) maps to one *value type*: a
check that normalises a TOML value or fails with one "expected ..." phrase. The models of the file
sections are generated from ``dataclasses.fields`` (``extra="forbid"``: a misspelt key is an error,
with a suggestion), so a new field of one of the dataclasses is in the schema without a change
here. :func:`_format_validation_error` turns a pydantic error into the one-line-per-problem
:class:`~trailersim.errors.ScenarioFileError`::

    route.toml: mpc.Qq: unknown key (got 100; expected one of Np, Nc, T, Q, ...; did you mean 'Q'?)
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import re
import types
import typing
from collections.abc import Mapping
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

from trailersim import paths as _paths
from trailersim.control.mpc import MPCSettings
from trailersim.control.registry import CONTROLLERS, LAYERS, ControllerSpec
from trailersim.errors import ScenarioFileError
from trailersim.geometry import VehicleGeometry
from trailersim.geometry.site import OBSTACLE_KINDS, ON_COLLISION, Site
from trailersim.model.params import VehicleParams
from trailersim.sim import Scenario
from trailersim.sim import disturbance as _dist

__all__ = ["PATH_KINDS", "PATH_DIRECTIONS", "DISTURBANCE_KINDS"]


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


#: ``kind`` of a ``[path]`` table -> path class (every dataclass of :mod:`trailersim.paths`;
#: a path driven in reverse, :class:`~trailersim.paths.Reversed`, is written as its own kind with
#: ``direction = "reverse"``).
PATH_KINDS: dict[str, type] = {
    _PATH_TAGS.get(n, _snake(n)): c
    for n, c in _public_dataclasses(_paths, _paths.Path, ("Reversed",)).items()
}
#: Values of the ``direction`` key of a ``[path]`` table.
PATH_DIRECTIONS = ("forward", "reverse")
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
        try:
            return float(v)
        except OverflowError:  # an integer of more than 308 digits
            _fail("too large for a number", "a number of magnitude below 1.8e308")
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


def _plural(expected: str) -> str:
    """``"a number"`` → ``"numbers"``, ``"a list of 2 numbers"`` → ``"lists of 2 numbers"``."""
    noun = expected.removeprefix("a ").removeprefix("an ")
    if noun.startswith("list of "):
        return "lists of " + noun.removeprefix("list of ")
    if noun == expected:  # no article: "true or false", "one of ..."
        return f"values, each {noun}"
    return noun if noun.endswith("s") else noun + "s"


def _list_of(item: _ValueType, length: int | None) -> _ValueType:
    n = "" if length is None else f"{length} "
    expected = f"a list of {n}{_plural(item.expected)}"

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
    """What a field of type ``tp`` is in the file: params, geometry, site, controller, path,
    disturbance, section or value (once per annotation: a study asks it ~100 times a run)."""
    try:
        return _cached_role(tp)
    except TypeError:  # an annotation that cannot be a key
        return _find_role(tp)


@functools.cache
def _cached_role(tp) -> str:
    return _find_role(tp)


def _find_role(tp) -> str:
    tp, _ = _strip_optional(tp)
    if tp is VehicleParams:
        return "params"
    if tp is VehicleGeometry:
        return "geometry"
    if tp is Site:
        return "site"
    if tp is ControllerSpec:
        return "controller"
    if _is_path_type(tp):
        return "path"
    if _is_dist_type(tp):
        return "disturbance"
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return "section"
    return "value"


@functools.cache
def _hints(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    if cls is Scenario:  # the [mpc] and [smc] tables: the controller's layers, folded into it
        hints.update(LAYERS)
    return hints


def _layer_field(name: str, tp: type) -> dataclasses.Field:
    f = dataclasses.field(default_factory=tp)
    f.name, f.type = name, tp
    return f


#: The scenario's constructor-only arguments that a file writes as tables of their own (after
#: ``initial_velocity``, where the fields were): the settings of the paper's layers, which the
#: scenario folds into ``controller``.
_SCENARIO_LAYERS = tuple(_layer_field(name, tp) for name, tp in LAYERS.items())


@functools.cache
def _init_fields(cls) -> tuple[dataclasses.Field, ...]:
    """The fields a file holds for the dataclass ``cls``, in the file's order (the class's
    fields, once per class)."""
    fields = [f for f in dataclasses.fields(cls) if f.init and not f.name.startswith("_")]
    if cls is Scenario:
        at = [f.name for f in fields].index("initial_velocity") + 1
        fields[at:at] = _SCENARIO_LAYERS
    return tuple(fields)


def _scenario_layer(scenario, name: str):
    """The settings of the layer ``name`` (``"mpc"``, ``"smc"``) a file writes for
    ``scenario``: its controller's, or the paper's defaults when the kind has none."""
    value = getattr(scenario.controller, name)
    return value if value is not None else LAYERS[name]()


def _has_default(f: dataclasses.Field) -> bool:
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


def _vehicle_name() -> _ValueType:
    """A registered vehicle name (:data:`trailersim.model.VEHICLES`, read at each check)."""
    from trailersim.model import VEHICLES

    def check(v):
        if isinstance(v, str) and v in VEHICLES:
            return v
        _fail("not one of " + ", ".join(json.dumps(x) for x in VEHICLES),
              "one of " + ", ".join(json.dumps(x) for x in VEHICLES))

    return _ValueType(check, "one of " + ", ".join(json.dumps(x) for x in VEHICLES))


def _vehicle_table() -> _ValueType:
    """``[vehicle] kind = "active", trailers = N`` or ``[[vehicle.trailers]]`` tables, one per cart
    with fields of :class:`~trailersim.model.TrailerParams` (docs/trains.md); checked here for
    structure and types, the values by the models."""
    from trailersim.model import MAX_TRAILERS, VEHICLES, TrailerParams

    names = [f.name for f in dataclasses.fields(TrailerParams)]
    kinds = [n for n, c in VEHICLES.items() if getattr(c, "train_class", None) is not None
             and c.train_class is not c]
    expected = ('a table {kind = ' + " or ".join(json.dumps(k) for k in kinds)
                + f', trailers = 1..{MAX_TRAILERS} or [[vehicle.trailers]] tables}}')

    def check(v):
        if not isinstance(v, dict):
            _fail("not a table", expected)
        extra = sorted(set(v) - {"kind", "trailers"})
        if extra:
            _fail(f"unknown key {extra[0]!r} (keys: kind, trailers)", expected)
        kind = v.get("kind")
        if kind not in kinds:
            _fail(f"kind = {_show(kind)} is not one of " + ", ".join(map(json.dumps, kinds)),
                  expected)
        tr = v.get("trailers", 1)
        if _is_int(tr):
            if not 1 <= tr <= MAX_TRAILERS:
                _fail(f"trailers = {tr} is outside 1..{MAX_TRAILERS}", expected)
        elif isinstance(tr, list) and 1 <= len(tr) <= MAX_TRAILERS:
            for i, cart in enumerate(tr):
                if not isinstance(cart, dict):
                    _fail(f"trailers[{i}] = {_show(cart)} is not a table", expected)
                for k, x in cart.items():
                    if k not in names:
                        _fail(f"trailers[{i}].{k}: unknown key (fields: {', '.join(names)})",
                              expected)
                    if not _is_number(x):
                        _fail(f"trailers[{i}].{k} = {_show(x)} is not a number", expected)
        else:
            _fail(f"trailers = {_show(tr)} is neither a count nor 1..{MAX_TRAILERS} tables",
                  expected)
        return {"kind": kind, "trailers": tr}

    return _ValueType(check, expected)


def _vehicle_value() -> _ValueType:
    """A registered name, or a ``[vehicle]`` table (each checked with its own message)."""
    name, table = _vehicle_name(), _vehicle_table()

    def check(v):
        return table.check(v) if isinstance(v, dict) else name.check(v)

    return _ValueType(check, f"{name.expected}, or {table.expected}")


#: Value types of particular fields that the annotation alone does not say.
_SPECIAL_VALUES = {
    (Scenario, "duration"): _one_of([_SIMPLE[float], _choice(("path",))]),
    (Scenario, "vehicle"): _vehicle_value(),
    # a file names its QP solver; a callable solver is for Python callers only
    (MPCSettings, "solver"): _SIMPLE[str],
}


def _field_annotation(cls, f: dataclasses.Field):
    tp = _hints(cls)[f.name]
    role = _role(tp)
    if role == "params":
        ann = _params_model()
    elif role == "geometry":
        ann = _geometry_model()
    elif role == "site":
        ann = _site_model()
    elif role == "controller":  # its keys depend on the kind: checked in files.scenario
        ann = _annotated(_CONTROLLER_TABLE)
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


@functools.cache
def _geometry_model() -> type[BaseModel]:
    """``[geometry]``: any field of VehicleGeometry, the others from ``for_params(params)``."""
    spec = {f.name: (_annotated(_SIMPLE[float]), None) for f in dataclasses.fields(VehicleGeometry)}
    return create_model("VehicleGeometrySection", __config__=_CONFIG, **spec)


def _controller_table(v):
    if isinstance(v, Mapping):
        return dict(v)
    _fail("not a table", "a table: kind = one of " + ", ".join(json.dumps(k) for k in CONTROLLERS)
          + ", and the kind's settings")


_CONTROLLER_TABLE = _ValueType(_controller_table, "a table with a kind and its settings")

_POINTS = _list_of(_list_of(_SIMPLE[float], 2), None)


@functools.cache
def _site_model() -> type[BaseModel]:
    """``[site]``: a margin, obstacles inline and/or one CSV or GeoJSON file (docs/scenarios.md)."""
    obstacle = create_model(
        "ObstacleSection", __config__=_CONFIG,
        name=(_annotated(_SIMPLE[str]), ...),
        kind=(_annotated(_choice(OBSTACLE_KINDS)), ...),
        polygon=(_annotated(_POINTS), ...),
        holes=(_annotated(_list_of(_POINTS, None)), None),
    )
    return create_model(
        "SiteSection", __config__=_CONFIG,
        margin=(_annotated(_SIMPLE[float]), None),
        on_collision=(_annotated(_choice(ON_COLLISION)), None),
        obstacles=(list[obstacle], None),
        csv=(_annotated(_SIMPLE[str]), None),
        geojson=(_annotated(_SIMPLE[str]), None),
    )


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
        if kinds is PATH_KINDS and "direction" not in spec:  # the whole path driven in reverse
            spec["direction"] = (_annotated(_choice(PATH_DIRECTIONS)), None)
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
