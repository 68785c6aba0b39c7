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

Reading is in two stages. First the file's structure and types are checked by the pydantic models
of :mod:`trailersim.files.schema` (``extra="forbid"``: a misspelt key is an error, with a
suggestion); the models are generated from the dataclasses themselves (``dataclasses.fields``
of :class:`~trailersim.MPCSettings`, :class:`~trailersim.SMCSettings`,
:class:`~trailersim.sim.faults.Faults`, the paths and the disturbances), so a new field of one of
them is in the schema without a change here. Then the dataclasses are built, which check the values
(ranges, lengths, consistency). Every problem of either stage becomes one line of a
:class:`ScenarioFileError`::

    route.toml: mpc.Qq: unknown key (got 100; expected one of Np, Nc, T, Q, ...; did you mean 'Q'?)

:func:`scenario_to_dict` is the inverse (a plain dict of TOML types, every field explicit), so
``scenario_from_dict(scenario_to_dict(s)) == s`` and :func:`dump_scenario` writes a file that
reads back as the same scenario, bit for bit.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from pydantic import ValidationError

from trailersim import paths as _paths
from trailersim.control.registry import LAYERS
from trailersim.errors import ParameterError, PathError, ScenarioFileError, SettingsError
from trailersim.files.inputs import loads_toml, read_site_file, read_toml, read_waypoints_csv
from trailersim.files.schema import (
    _KIND_OF_CLASS,
    DISTURBANCE_KINDS,
    PATH_KINDS,
    _format_validation_error,
    _has_default,
    _hints,
    _init_fields,
    _object_error,
    _role,
    _scenario_layer,
    _scenario_model,
    _show,
    _strip_optional,
    _value_type,
)
from trailersim.geometry import VehicleGeometry
from trailersim.geometry.site import Site
from trailersim.model.params import VehicleParams
from trailersim.sim import Scenario
from trailersim.sim import disturbance as _dist

__all__ = [
    "load_scenario",
    "load_scenario_dict",
    "loads_scenario_dict",
    "check_self_contained",
    "FILE_KEYS",
    "scenario_from_dict",
    "scenario_to_dict",
    "dump_scenario",
    "dumps_scenario",
    "dumps_site_geojson",
    "site_file_for",
    "INLINE_SITE_VERTICES",
    "canonical_json",
    "scenario_id",
]


# ------------------------------------------------------------------------------------------------
# reading


def _resolve_files(data: dict, base_dir, source: str, prefix: str = "") -> dict:
    """Replace ``path.csv`` by the points it holds and ``site.csv`` / ``site.geojson`` by the
    obstacles they hold (so the dict is self-contained), and a single ``[disturbance]`` table by
    a list of one term."""
    if isinstance(data.get("disturbance"), Mapping):
        data = {**data, "disturbance": [data["disturbance"]]}
    site = data.get("site")
    if isinstance(site, Mapping) and ("csv" in site or "geojson" in site):
        site = dict(site)
        read = []
        for key in ("csv", "geojson"):
            name = site.pop(key, None)
            if isinstance(name, str):
                full = FsPath(name)
                if not full.is_absolute() and base_dir is not None:
                    full = FsPath(base_dir) / full
                read += read_site_file(full, source, f"{prefix}site.{key}")
            elif name is not None:
                site[key] = name  # not a string: the schema says so
        inline = site.get("obstacles", [])
        if isinstance(inline, list):  # else the schema reports it
            site["obstacles"] = read + inline
        data = {**data, "site": site}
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


#: The keys of a scenario file that name other files (read relative to the file).
FILE_KEYS = (("path", "csv"), ("site", "csv"), ("site", "geojson"))


def check_self_contained(data, source: str) -> None:
    """Refuse (:class:`ScenarioFileError`) content that names other files (:data:`FILE_KEYS`):
    content without a folder (an upload, a page's edit) has none to read them from, and reading a
    file it names would read the server's files."""
    if not isinstance(data, Mapping):
        return  # scenario_from_dict says what is wrong with it
    for table, key in FILE_KEYS:
        section = data.get(table)
        if isinstance(section, Mapping) and key in section:
            inline = "points = [[x, y], ...]" if table == "path" else "[[site.obstacles]] tables"
            raise ScenarioFileError(
                f"{source}: {table}.{key}: names a file (got {_show(section[key])}); a scenario "
                f"given without its folder reads no other file (expected {inline} inline, or "
                "the file given on the command line)")


def loads_scenario_dict(data: bytes, source: str) -> dict:
    """The content of a scenario file given as bytes (an upload), read with the limits of a file
    (:func:`~trailersim.files.inputs.loads_toml`) and checked as a file is, as
    :func:`load_scenario_dict` gives it; it may name no other file (:func:`check_self_contained`).
    Raises :class:`ScenarioFileError`."""
    doc = loads_toml(data, source)
    check_self_contained(doc, source)
    doc = _resolve_files(doc, None, source)  # a single [disturbance] table as a list
    scenario_from_dict(doc, source=source)  # validate
    return doc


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
    if "plan" in mapping and not _prefix:  # a plan file (trailersim.files.plan)
        raise ScenarioFileError(f"{source}: plan: a [plan] table asks for a route to be planned, "
                                f"not run: plan it with `trailersim plan {source}` and run the "
                                "planned.toml it writes")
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
    names = {f.name for f in _init_fields(cls)}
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
    if cls is Scenario and isinstance(kwargs.get("geometry"), _GeometryOverrides):
        try:
            base = VehicleGeometry.for_params(kwargs.get("params") or VehicleParams.paper())
            kwargs["geometry"] = base.replace(**kwargs["geometry"])
        except (SettingsError, ParameterError) as exc:
            raise ScenarioFileError(_object_error(
                exc, source, f"{key}geometry", {f.name for f in dataclasses.fields(
                    VehicleGeometry)})) from None
    if cls is Scenario and isinstance(kwargs.get("vehicle"), Mapping):  # [vehicle] kind, trailers
        kwargs["vehicle"] = _build_train(kwargs["vehicle"], kwargs.pop("params", None), source,
                                         f"{key}vehicle")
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


def _build_train(spec: Mapping, params, source: str, key: str):
    """The model of a ``[vehicle]`` table: its kind towing its trailers (each table's unset
    fields the trailer of ``[params]``)."""
    from trailersim.model import TrailerParams, with_trailers

    params = params if params is not None else VehicleParams.paper()
    trailers = spec["trailers"]
    try:
        if isinstance(trailers, list):
            own = TrailerParams.from_vehicle(params)
            trailers = tuple(own.replace(**cart) for cart in trailers)
        return with_trailers(spec["kind"], trailers, params)
    except (SettingsError, ParameterError) as exc:
        raise ScenarioFileError(f"{source}: {key}: {exc}") from None


class _GeometryOverrides(dict):
    """The fields of a ``[geometry]`` table, before the parameters that complete them are built."""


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
    if role == "geometry":  # completed from the parameters in _build
        return _GeometryOverrides(value)
    if role == "site":
        return Site(obstacles=value.get("obstacles") or (), margin=value.get("margin", 0.0),
                    on_collision=value.get("on_collision") or "stop")
    if role == "path":
        return _build_path(value, source, key)
    if role == "disturbance":
        return _build_disturbance(value, source, key)
    if role == "controller":
        return _build_controller(value, source, key)
    if role == "section":
        return _build(_strip_optional(tp)[0], value, source, key)
    return value


def _build_controller(value: dict, source: str, key: str):
    """``[controller]``: ``kind`` (default "paper") and the kind's settings, each key checked
    against the settings dataclass (type first, then the dataclass's own range checks)."""
    import difflib

    from pydantic_core import PydanticCustomError

    from trailersim.control.registry import CONTROLLERS, ControllerSpec

    kind = value.get("kind", "paper")
    if not isinstance(kind, str) or kind not in CONTROLLERS:
        raise ScenarioFileError(
            f"{source}: {key}.kind: unknown kind (got {_show(kind)}; expected one of "
            + ", ".join(repr(k) for k in CONTROLLERS) + ")")
    cls = CONTROLLERS[kind].settings
    fields = [f.name for f in _init_fields(cls)] if cls is not None else []
    problems, args = [], {}
    for name, v in value.items():
        if name == "kind":
            continue
        if name not in fields:
            if not fields:
                expected = (f"no other key: the controller {kind!r} takes no settings (its MPC "
                            "and SMC are the [mpc] and [smc] tables)")
            else:
                expected = "one of kind, " + ", ".join(fields)
                close = difflib.get_close_matches(name, fields, n=1, cutoff=0.6)
                if close:
                    expected += f"; did you mean {close[0]!r}?"
            problems.append(f"{source}: {key}.{name}: unknown key (got {_show(v)}; expected "
                            f"{expected})")
            continue
        try:
            args[name] = _value_type(_hints(cls)[name]).check(v)
        except PydanticCustomError as exc:
            problems.append(f"{source}: {key}.{name}: {exc.context['problem']} (got {_show(v)}; "
                            f"expected {exc.context['expected']})")
    if problems:
        raise ScenarioFileError(problems)
    try:
        return ControllerSpec(kind, cls(**args) if cls is not None else None)
    except SettingsError as exc:
        raise ScenarioFileError(_object_error(exc, source, key, set(fields))) from None


@functools.lru_cache(maxsize=64)
def _cached_waypoints(points: tuple, speed: float, degree) -> _paths.Waypoints:
    kwargs = {} if degree is None else {"degree": degree}
    return _paths.Waypoints(np.array(points, dtype=float), speed, **kwargs)


def _build_path(value: dict, source: str, key: str):
    kind = value["kind"]
    cls = PATH_KINDS[kind]
    if "direction" in value and "direction" not in {f.name for f in dataclasses.fields(cls)}:
        # `direction = "reverse"`: the whole path driven in reverse gear (path.backwards())
        args = {k: v for k, v in value.items() if k != "direction"}
        path = _build_path(args, source, key)
        return path.backwards() if value["direction"] == "reverse" else path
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
        if isinstance(obj, Scenario) and f.name in LAYERS:
            value = _scenario_layer(obj, f.name)
        else:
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
    from trailersim.model import VEHICLES, TrailerParams, VehicleModel, train_spec

    if isinstance(value, VehicleModel) and train_spec(value) is not None:  # [vehicle] table
        kind, trailers = train_spec(value)
        if not isinstance(trailers, int):
            own = TrailerParams.from_vehicle(value.params)
            trailers = [{f: getattr(c, f) for f in ("d", "a", "m2", "J2", "m4", "Itw")
                         if getattr(c, f) != getattr(own, f)} for c in trailers]
        return {"kind": kind, "trailers": trailers}
    if isinstance(value, VehicleModel):  # a file names a registered vehicle
        if VEHICLES.get(value.name) is type(value):
            return value.name
        raise ScenarioFileError(
            f"<scenario>: {key}: the model {type(value).__name__} is not registered, so a file "
            "cannot name it (expected a registered vehicle: trailersim.model.register_vehicle)")
    role = _role(tp)
    if role == "params":
        paper = VehicleParams.paper().to_dict()
        return {"preset": "paper",
                **{k: v for k, v in value.to_dict().items() if v != paper[k]}}
    if role == "geometry":  # every field: the file does not depend on the defaults
        return {f.name: float(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if role == "site":
        stop = {} if value.on_collision == "stop" else {"on_collision": value.on_collision}
        return {"margin": float(value.margin), **stop, "obstacles": [
            {"name": o.name, "kind": o.kind, "polygon": _plain(o.polygon),
             **({"holes": _plain(o.holes)} if o.holes else {})} for o in value.obstacles]}
    if role == "controller":
        settings = {} if value.settings is None else _dataclass_to_dict(value.settings, key + ".")
        return {"kind": value.kind, **settings}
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
    if isinstance(path, _paths.Reversed):
        return {**_path_to_dict(path.path, key), "direction": "reverse"}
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


#: Scenario fields added after trailersim 0.1, left out of :func:`scenario_id` while they hold
#: their defaults, so that the ids of earlier scenarios (and the resume stores of studies keyed
#: by them) stay valid.
_ID_NEW_FIELDS = ("jackknife_angle", "controller")


def scenario_id(scenario: Scenario) -> str:
    """A stable id of a scenario: the first 16 hex digits of the SHA-256 of the canonical JSON
    of :func:`scenario_to_dict` (equal scenarios, equal ids; any change of a field, a new id;
    fields added after 0.1 count only when they differ from their defaults)."""
    import hashlib

    data = scenario_to_dict(scenario)
    defaults = {f.name: _default_of(f) for f in dataclasses.fields(Scenario)
                if f.name in _ID_NEW_FIELDS}
    for name, default in defaults.items():
        if data.get(name) == _to_plain(_hints(Scenario)[name], default, name):
            data.pop(name, None)
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()[:16]


#: The most vertices of a site :func:`dump_scenario` writes inline (``[[site.obstacles]]``); a
#: larger site goes into a GeoJSON file beside the scenario file: TOML holds a point in about
#: 70 bytes, so 1,000,000 vertices inline would pass the 64 MiB cap on scenario files.
INLINE_SITE_VERTICES = 10_000


def site_file_for(path) -> FsPath:
    """Where :func:`dump_scenario` writes the site of a scenario file ``path`` that has more than
    :data:`INLINE_SITE_VERTICES` vertices: ``<stem>.site.geojson`` beside it."""
    path = FsPath(path)
    return path.with_name(path.stem + ".site.geojson")


def dumps_site_geojson(site: Site) -> str:
    """The obstacles of ``site`` as a GeoJSON FeatureCollection (compact; rings closed; every
    coordinate as Python writes a float, so it reads back bit for bit); the margin and
    ``on_collision`` stay in the scenario file's ``[site]`` table."""
    def ring(points):
        return [list(p) for p in (*points, points[0])]

    features = [{"type": "Feature", "properties": {"name": o.name, "kind": o.kind},
                 "geometry": {"type": "Polygon",
                              "coordinates": [ring(o.polygon), *(ring(h) for h in o.holes)]}}
                for o in site.obstacles]
    return json.dumps({"type": "FeatureCollection", "features": features},
                      ensure_ascii=False, separators=(",", ":"), allow_nan=False) + "\n"


def dumps_scenario(scenario: Scenario, site_file: str | None = None) -> str:
    """The scenario as TOML text (see :func:`scenario_to_dict`); with ``site_file``, its site's
    obstacles are not written inline but named as ``[site] geojson = site_file`` (a file
    :func:`dumps_site_geojson` writes)."""
    import tomli_w

    data = scenario_to_dict(scenario)
    if site_file is not None and "site" in data:
        data["site"] = {**{k: v for k, v in data["site"].items() if k != "obstacles"},
                        "geojson": str(site_file)}
    return tomli_w.dumps(data)


def dump_scenario(scenario: Scenario, path, header: str = "") -> FsPath:
    """Write the scenario as a TOML file, atomically; it reads back as the same scenario.

    A site of more than :data:`INLINE_SITE_VERTICES` vertices is written first beside it, as
    :func:`site_file_for` (``<stem>.site.geojson``), and named in ``[site]``: every site within
    the site's limits so reads back within the input caps. ``header``: comment lines put first.
    """
    from trailersim._atomic import atomic_write_text

    path = FsPath(path)
    site = getattr(scenario, "site", None)
    site_file = None
    if site is not None and site.vertex_count > INLINE_SITE_VERTICES:
        site_file = atomic_write_text(site_file_for(path), dumps_site_geojson(site)).name
    return atomic_write_text(path, header + dumps_scenario(scenario, site_file=site_file))


# ------------------------------------------------------------------------------------------------
# scenario dicts


def _set_dotted(data: dict, key: str, value, source: str, where: str) -> None:
    """Set ``data[a][b]...`` for ``key = "a.b..."`` (list items by index), creating tables."""
    parts = key.split(".")
    if not all(parts):
        raise ScenarioFileError(f"{source}: {where}: {key!r} is not a dotted key (expected e.g. "
                                "\"mpc.Q\")")
    cur: Any = data
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(cur, list):
            if not p.isdigit() or int(p) >= len(cur):
                raise ScenarioFileError(
                    f"{source}: {where}: {key!r}: {'.'.join(parts[:i]) or key} has "
                    f"{len(cur)} entries (got index {p!r}; expected 0 .. {len(cur) - 1})")
            if last:
                cur[int(p)] = copy.deepcopy(value)
            else:
                cur = cur[int(p)]
            continue
        if not isinstance(cur, dict):
            raise ScenarioFileError(
                f"{source}: {where}: {key!r}: {'.'.join(parts[:i])} is not a table (got "
                f"{_show(cur)})")
        if last:
            cur[p] = copy.deepcopy(value)
        else:
            if p == "disturbance" and not isinstance(cur.get(p), list):
                raise ScenarioFileError(
                    f"{source}: {where}: {key!r}: the base has no list of disturbance terms "
                    "(expected [[base.disturbance]] terms to sweep a field of)")
            if not isinstance(cur.get(p), (dict, list)):
                cur[p] = {}
            cur = cur[p]

