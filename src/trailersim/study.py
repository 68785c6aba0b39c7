"""Studies: many runs of one scenario with some fields swept — a grid, a random sample, seeds.

A study is a base scenario and a sweep (format: ``docs/scenarios.md``)::

    base = "paper.toml"            # or a [base] table (with an optional file = "...")

    [sweep]
    mode = "grid"                  # or "random" (with samples = N, seed = S)

    [[sweep.axis]]
    field = "mpc.Q"                # any scenario key, dotted
    values = [10, 100, 1000]

    [[sweep.axis]]
    field = "params.d"
    low = 0.3
    high = 0.6
    num = 4                        # grid: linspace (geomspace with log = true)

:func:`expand` turns it into one :class:`RunSpec` per run, in a fixed order, each with a stable
``run_id`` (a hash of the canonical JSON of its scenario and metric settings). :func:`run_one`
runs one spec and returns one table row (inputs, status, message, every metric, compute time); it
never raises — a run that fails is a row saying why. :func:`run_study` runs them all on an engine:

- ``"processes"`` (default): a :class:`concurrent.futures.ProcessPoolExecutor` (spawn), one worker
  per core;
- ``"dask"``: a Dask distributed cluster — ``scheduler="tcp://host:8786"`` (an existing one),
  ``"local"`` or None (a :class:`distributed.LocalCluster` on this machine), or a ``Client``;
- ``"serial"``: in this process, one after the other (debugging).

Every engine gives the same table: the rows are sorted by run index, and each run is a pure
function of its spec (the scenario's seed drives every random draw). Only the wall-time columns
(:data:`TIMING_COLUMNS`) differ. With ``out``, every finished row is appended to
``out/runs.jsonl`` at once (flushed and fsynced); a rerun skips the runs found there, so an
interrupted study resumes where it stopped. At the end ``results.parquet``, ``results.csv`` and
``summary.csv`` are written atomically.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import os
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from pydantic import ValidationError, create_model

from trailersim.errors import PathError, SettingsError, TrailersimError
from trailersim.scenario_file import (
    _CONFIG,
    _SIMPLE,
    ScenarioFileError,
    _annotated,
    _choice,
    _fail,
    _format_validation_error,
    _list_of,
    _one_of,
    _resolve_files,
    _show,
    _ValueType,
    canonical_json,
    read_toml,
    scenario_from_dict,
    scenario_to_dict,
)

__all__ = [
    "Axis",
    "Study",
    "RunSpec",
    "load_study",
    "study_from_dict",
    "expand",
    "run_one",
    "run_study",
    "read_rows",
    "summarize",
    "format_summary",
    "plot_study",
    "benchmark_study",
    "DEFAULT_METRICS",
    "TIMING_COLUMNS",
    "ENGINES",
]

ENGINES = ("processes", "dask", "serial")

#: Headline metrics of the terminal summary and the plots (override with [report] metrics).
DEFAULT_METRICS = (
    "iae.ef",
    "iae.er",
    "iae.em",
    "swept_path_width_m",
    "max_trailer_offset_m",
    "final_window_rms.x2",
    "hitch_error_max_rad",
)

#: Columns that hold wall times: they differ between runs of the same spec, nothing else does.
TIMING_COLUMNS = ("compute_time_s", "qp.median_solve_us", "qp.p99_solve_us")

#: Columns that are not metrics (besides the inputs).
_HEAD = ("run", "run_id")
_STATUS = ("status", "message")
_NOT_METRICS = {*_HEAD, *_STATUS, "compute_time_s", "duration_s", "transient_s"}

#: Statuses a run can end with: simulate's, plus the three of a run that could not simulate.
STATUSES = ("ok", "diverged", "nan", "solver_failed", "invalid", "refused", "error")

RUNS_FILE = "runs.jsonl"


class StudyError(TrailersimError, ValueError):
    """A study that cannot be run as asked (an engine or scheduler problem)."""


# ------------------------------------------------------------------------------------------------
# the study


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept dimension.

    Attributes
    ----------
    fields : tuple of str
        Dotted scenario keys (``"mpc.Q"``, ``"params.d"``, ``"seed"``, ``"path.radius"``,
        ``"disturbance.0.seed"``). Several fields are swept together: each value is then a list
        with one entry per field.
    values : tuple or None
        The values (any TOML value: numbers, lists, tables — a whole ``path`` for instance).
    low, high : float or None
        A range instead of values: a grid takes ``num`` points (or every integer with
        ``integer``), a random study draws uniformly (log-uniformly with ``log``).
    num : int or None
        Grid points of a range.
    log : bool
        Geometric grid / log-uniform draws (``low > 0``).
    integer : bool
        Integers only (rounded grid points; draws from ``low`` … ``high`` inclusive).
    labels : tuple of str or None
        Names of the values, shown in the table's input column instead of the values.
    """

    fields: tuple[str, ...]
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    num: int | None = None
    log: bool = False
    integer: bool = False
    labels: tuple[str, ...] | None = None

    @property
    def name(self) -> str:
        """The input column of the axis (its fields, joined by commas)."""
        return ",".join(self.fields)

    def grid_values(self) -> list:
        """The values of the axis in a grid study."""
        if self.values is not None:
            return list(self.values)
        if self.integer and self.num is None:
            return list(range(int(math.ceil(self.low)), int(math.floor(self.high)) + 1))
        pts = (np.geomspace if self.log else np.linspace)(self.low, self.high, self.num)
        return [int(round(x)) for x in pts] if self.integer else [float(x) for x in pts]

    def draw(self, rng: np.random.Generator, n: int) -> list:
        """``n`` random values (random study)."""
        if self.values is not None:
            idx = rng.integers(0, len(self.values), n)
            return [self.values[i] for i in idx]
        if self.integer:
            return [int(x) for x in rng.integers(int(math.ceil(self.low)),
                                                 int(math.floor(self.high)) + 1, n)]
        if self.log:
            return [float(x) for x in np.exp(rng.uniform(math.log(self.low),
                                                         math.log(self.high), n))]
        return [float(x) for x in rng.uniform(self.low, self.high, n)]

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"field": self.fields[0] if len(self.fields) == 1
                               else list(self.fields)}
        for name in ("values", "low", "high", "num", "labels"):
            v = getattr(self, name)
            if v is not None:
                out[name] = _jsonable(v)
        if self.log:
            out["log"] = True
        if self.integer:
            out["integer"] = True
        return out


@dataclasses.dataclass(frozen=True, eq=True)
class Study:
    """A base scenario and the fields to sweep over it.

    Attributes
    ----------
    base : dict
        The base scenario, as the content of a scenario file (self-contained: waypoint CSVs are
        read in when the study is loaded).
    axes : tuple of Axis
        The swept dimensions.
    mode : {"grid", "random"}
        Every combination of the axes' values, or ``samples`` independent random draws.
    samples : int or None
        Runs of a random study.
    seed : int
        Seed of the random draws of a random study (the scenarios' own seeds are separate).
    name : str
        Shown in the summary and the plots.
    metrics : tuple of str
        Headline metrics (terminal summary, plots); the table holds every metric.
    transient, final_window : float
        Passed to :func:`trailersim.metrics.compute_metrics` [s].
    source : str
        Where the study came from (error messages).
    """

    base: dict
    axes: tuple[Axis, ...]
    mode: str = "grid"
    samples: int | None = None
    seed: int = 0
    name: str = "study"
    metrics: tuple[str, ...] = DEFAULT_METRICS
    transient: float = 20.0
    final_window: float = 10.0
    source: str = "<study>"

    __hash__ = None  # the base is a dict

    def replace(self, **changes) -> Study:
        """A modified copy, checked like a loaded study."""
        return study_from_dict(
            dataclasses.replace(self, **changes).to_dict(), source=self.source)

    def with_base(self, changes: Mapping[str, Any]) -> Study:
        """A copy whose base has the dotted keys of ``changes`` set, e.g.
        ``study.with_base({"duration": 5.0, "mpc.Np": 10})``."""
        base = copy.deepcopy(self.base)
        for key, value in changes.items():
            _set_dotted(base, key, value, self.source, "base")
        return self.replace(base=base)

    @property
    def axis_names(self) -> list[str]:
        return [a.name for a in self.axes]

    def to_dict(self) -> dict:
        """The study as the content of a study file (base inline)."""
        out = {
            "name": self.name,
            "base": _jsonable(self.base),
            "sweep": {"mode": self.mode, "seed": self.seed,
                      "axis": [a.to_dict() for a in self.axes]},
            "report": {"metrics": list(self.metrics), "transient": self.transient,
                       "final_window": self.final_window},
        }
        if self.samples is not None:
            out["sweep"]["samples"] = self.samples
        return out


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a study: everything :func:`run_one` needs, picklable and self-contained.

    Attributes
    ----------
    index : int
        Position in the study (the table's ``run`` column).
    run_id : str
        Stable id: hash of the canonical JSON of ``scenario`` and ``metric_options``.
    scenario : dict
        The scenario, as the content of a scenario file.
    inputs : dict
        The swept values of this run, ``{axis name: value}`` (the table's input columns).
    metric_options : dict
        Keyword arguments of :meth:`SimulationResult.metrics`.
    """

    index: int
    run_id: str
    scenario: dict
    inputs: dict
    metric_options: dict = dataclasses.field(default_factory=dict)

    __hash__ = None


# ------------------------------------------------------------------------------------------------
# the study file


def _number_or_none():
    return (_annotated(_SIMPLE[float]), None)


def _as_list(v):
    if isinstance(v, (list, tuple)) and len(v) > 0:
        return list(v)
    _fail("not a non-empty list", "a non-empty list of values")


_FIELD = _one_of([_SIMPLE[str], _list_of(_SIMPLE[str], None)])
_AxisModel = create_model(
    "AxisSection", __config__=_CONFIG,
    field=(_annotated(_FIELD), ...),
    values=(_annotated(_ValueType(_as_list, "a non-empty list of values")), None),
    low=_number_or_none(), high=_number_or_none(),
    num=(_annotated(_SIMPLE[int]), None),
    log=(_annotated(_SIMPLE[bool]), None),
    integer=(_annotated(_SIMPLE[bool]), None),
    labels=(_annotated(_list_of(_SIMPLE[str], None)), None),
)


_SweepModel = create_model(
    "SweepSection", __config__=_CONFIG,
    mode=(_annotated(_choice(("grid", "random"))), None),
    samples=(_annotated(_SIMPLE[int]), None),
    seed=(_annotated(_SIMPLE[int]), None),
    axis=(list[_AxisModel], ...),
)
_ReportModel = create_model(
    "ReportSection", __config__=_CONFIG,
    metrics=(_annotated(_list_of(_SIMPLE[str], None)), None),
    transient=_number_or_none(),
    final_window=_number_or_none(),
)
_StudyModel = create_model(
    "StudyFile", __config__=_CONFIG,
    name=(_annotated(_SIMPLE[str]), None),
    base=(Any, None),
    sweep=(_SweepModel, ...),
    report=(_ReportModel, None),
)


def load_study(path) -> Study:
    """Read a study file (format: ``docs/scenarios.md``).

    Raises
    ------
    ScenarioFileError
        One line per problem, naming the file (the study's or the base scenario's), the key and
        what is expected.
    """
    path = FsPath(path)
    data = read_toml(path)
    data.setdefault("name", path.stem)
    return study_from_dict(data, source=str(path), base_dir=path.parent)


def study_from_dict(mapping: Mapping, source: str = "<study>", base_dir=None) -> Study:
    """Build a :class:`Study` from the content of a study file (see :func:`load_study`)."""
    if not isinstance(mapping, Mapping):
        raise ScenarioFileError(f"{source}: (study): not a table (got {_show(mapping)})")
    data = dict(mapping)
    try:
        model = _StudyModel.model_validate(data)
    except ValidationError as exc:
        raise _format_validation_error(exc, data, source, _StudyModel, "") from None
    base = _load_base(data.get("base"), source, base_dir)
    sweep = model.sweep
    report = model.report
    mode = sweep.mode or "grid"
    problems: list[str] = []
    if not sweep.axis:
        problems.append(f"{source}: sweep.axis: empty (expected at least one [[sweep.axis]])")
    if mode == "random" and (sweep.samples is None or sweep.samples < 1):
        problems.append(f"{source}: sweep.samples: "
                        + ("missing" if sweep.samples is None else f"got {sweep.samples}")
                        + " (expected the number of runs of a random study, >= 1)")
    if mode == "grid" and sweep.samples is not None:
        problems.append(f"{source}: sweep.samples: only for mode = \"random\" (got "
                        f"{sweep.samples}; expected no samples in a grid)")
    axes = []
    for i, ax in enumerate(sweep.axis):
        axis, errs = _make_axis(ax, mode, f"{source}: sweep.axis.{i}")
        problems += errs
        if axis is not None:
            axes.append(axis)
    names = [a for ax in axes for a in ax.fields]
    for name in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"{source}: sweep.axis: field {name!r} is swept twice (expected each "
                        "field in one axis; sweep fields together with field = [..])")
    if problems:
        raise ScenarioFileError(problems)
    for i, axis in enumerate(axes):
        _check_axis_fields(base, axis, source, i)
    metrics = tuple(report.metrics) if report and report.metrics else DEFAULT_METRICS
    study = Study(
        base=base,
        axes=tuple(axes),
        mode=mode,
        samples=sweep.samples,
        seed=sweep.seed if sweep.seed is not None else 0,
        name=model.name or "study",
        metrics=metrics,
        transient=report.transient if report and report.transient is not None else 20.0,
        final_window=(report.final_window if report and report.final_window is not None
                      else 10.0),
        source=source,
    )
    return study


def _make_axis(ax, mode: str, where: str):
    fields = (ax.field,) if isinstance(ax.field, str) else tuple(ax.field)
    problems = []
    if not fields:
        problems.append(f"{where}.field: empty (expected a dotted scenario key)")
    has_values = ax.values is not None
    has_range = ax.low is not None or ax.high is not None
    if has_values == has_range:
        problems.append(f"{where}: {'both' if has_values else 'neither'} values and low/high "
                        "given (expected values = [...] or low = .., high = ..)")
    if has_range:
        if ax.low is None or ax.high is None:
            problems.append(f"{where}: {'high' if ax.low is not None else 'low'}: missing "
                            "(expected both low and high)")
        elif not ax.low < ax.high:
            problems.append(f"{where}.high: not above low (got low = {ax.low}, high = "
                            f"{ax.high}; expected low < high)")
        elif ax.log and ax.low <= 0:
            problems.append(f"{where}.low: not > 0 with log = true (got {ax.low}; expected a "
                            "positive range)")
        if len(fields) > 1:
            problems.append(f"{where}: a range sweeps one field (got field = {list(fields)}; "
                            "expected values = [[...], ...] for several fields)")
        if mode == "grid" and ax.num is None and not ax.integer:
            problems.append(f"{where}.num: missing (expected the number of grid points of "
                            "low .. high, or integer = true for every integer)")
        if ax.num is not None and ax.num < 1:
            problems.append(f"{where}.num: got {ax.num} (expected an integer >= 1)")
    if has_values and len(fields) > 1:
        for j, v in enumerate(ax.values):
            if not isinstance(v, list) or len(v) != len(fields):
                problems.append(f"{where}.values.{j}: got {_show(v)} (expected a list of "
                                f"{len(fields)} values, one per field {list(fields)})")
    if ax.labels is not None:
        n = len(ax.values) if has_values else None
        if n is None:
            problems.append(f"{where}.labels: only with values (expected no labels with a "
                            "range)")
        elif len(ax.labels) != n:
            problems.append(f"{where}.labels: {len(ax.labels)} labels for {n} values (expected "
                            "one label per value)")
    if problems:
        return None, problems
    return Axis(
        fields=fields,
        values=tuple(ax.values) if has_values else None,
        low=ax.low, high=ax.high, num=ax.num,
        log=bool(ax.log), integer=bool(ax.integer),
        labels=tuple(ax.labels) if ax.labels is not None else None,
    ), []


def _load_base(base, source: str, base_dir) -> dict:
    """The base scenario: a file name, or a table (optionally ``file = "..."`` plus overrides)."""
    if base is None:
        base = {}
    if isinstance(base, str):
        base = {"file": base}
    if not isinstance(base, Mapping):
        raise ScenarioFileError(f"{source}: base: not a file name or a table (got {_show(base)}; "
                                "expected base = \"scenario.toml\" or a [base] table)")
    base = dict(base)
    out: dict = {}
    if "file" in base:
        name = base.pop("file")
        if not isinstance(name, str):
            raise ScenarioFileError(f"{source}: base.file: not a string (got {_show(name)}; "
                                    "expected a scenario file name)")
        full = FsPath(name)
        if not full.is_absolute() and base_dir is not None:
            full = FsPath(base_dir) / full
        from trailersim.scenario_file import load_scenario_dict

        out = load_scenario_dict(full)
    out = _merge(out, _resolve_files(base, base_dir, source, "base."))
    scenario = scenario_from_dict(out, source=source, base_dir=base_dir, _prefix="base.")
    # every field explicit, so that an axis sets a key of the actual path, disturbance term, ...
    canonical = scenario_to_dict(scenario)
    if out.get("duration") == "path":
        canonical["duration"] = "path"  # follows a swept path
    return canonical


def _merge(base: dict, over: Mapping) -> dict:
    """``over`` on top of ``base``: tables merged key by key (a table of another ``kind``
    replaces the old one), anything else replaced."""
    out = dict(base)
    for k, v in over.items():
        old = out.get(k)
        if (isinstance(v, Mapping) and isinstance(old, Mapping)
                and v.get("kind", old.get("kind")) == old.get("kind")):
            out[k] = _merge(old, v)
        else:
            out[k] = copy.deepcopy(v)
    return out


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


def _check_axis_fields(base: dict, axis: Axis, source: str, i: int) -> None:
    """Refuse an axis whose field is not a key of the scenario (a misspelling)."""
    first = axis.values[0] if axis.values is not None else axis.low
    trial = copy.deepcopy(base)
    values = first if len(axis.fields) > 1 else [first]
    for f, v in zip(axis.fields, values):
        _set_dotted(trial, f, v, source, f"sweep.axis.{i}.field")
    try:
        scenario_from_dict(trial, source=source, _prefix="")
    except ScenarioFileError as exc:
        for key, kind in exc.details:
            for f in axis.fields:
                if kind in ("unknown", "missing") and (key == f or key.startswith(f + ".")
                                                        or f.startswith(key + ".")):
                    why = exc.problems[exc.details.index((key, kind))].split(": ", 1)[1]
                    raise ScenarioFileError(
                        f"{source}: sweep.axis.{i}.field: {f!r} is not a field of the base "
                        f"scenario ({why})") from None


# ------------------------------------------------------------------------------------------------
# expansion


def _jsonable(obj):
    """Lists for tuples, plain numbers for numpy scalars (recursively)."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _column_value(v):
    """An input value as a table cell: scalars as they are, lists and tables as JSON text."""
    if isinstance(v, (bool, int, float, str)):
        return v
    return json.dumps(_jsonable(v), sort_keys=True)


def _assignments(study: Study) -> list[list[tuple[str, Any, Any]]]:
    """Per run: ``[(axis name, column value, [(field, value), ...]), ...]``."""
    if study.mode == "random":
        rng = np.random.default_rng(study.seed)
        combos = list(zip(*[ax.draw(rng, study.samples) for ax in study.axes]))
    else:
        combos = list(itertools.product(*[ax.grid_values() for ax in study.axes]))
    runs = []
    for combo in combos:
        items = []
        for ax, value in zip(study.axes, combo):
            pairs = list(zip(ax.fields, value)) if len(ax.fields) > 1 else [(ax.fields[0], value)]
            if ax.labels is not None:
                cell = ax.labels[list(ax.values).index(value)]
            else:
                cell = _column_value(value)
            items.append((ax.name, cell, pairs))
        runs.append(items)
    return runs


def expand(study: Study) -> list[RunSpec]:
    """The runs of a study, in order (grid: first axis slowest; random: draw order).

    Each scenario is built once here, so its canonical dict (every field explicit) is what the
    run id hashes: ``Q = 100`` and ``Q = [100, 100, 100, 100]`` are the same run. A run whose
    values are invalid keeps its raw dict and fails in :func:`run_one` as status "invalid".
    """
    options = {"transient": float(study.transient), "final_window": float(study.final_window)}
    specs = []
    for index, items in enumerate(_assignments(study)):
        data = copy.deepcopy(study.base)
        for _, _, pairs in items:
            for field, value in pairs:
                _set_dotted(data, field, _jsonable(value), study.source, "sweep")
        try:
            canonical = scenario_to_dict(scenario_from_dict(data, source=f"run {index}"))
        except TrailersimError:
            canonical = _jsonable(data)
        run_id = hashlib.sha256(
            canonical_json({"scenario": canonical, "metrics": options}).encode()
        ).hexdigest()[:16]
        inputs = {name: cell for name, cell, _ in items}
        specs.append(RunSpec(index, run_id, canonical, inputs, dict(options)))
    return specs


# ------------------------------------------------------------------------------------------------
# one run


def _flatten(d: Mapping, prefix: str = "") -> Iterator[tuple[str, Any]]:
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            yield from _flatten(v, key + ".")
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                yield f"{key}.{i}", x
        else:
            yield key, v


def _row(spec: RunSpec, status: str, message: str, metrics: Mapping | None, t0: float) -> dict:
    row: dict[str, Any] = {"run": spec.index, "run_id": spec.run_id, **spec.inputs,
                           "status": status, "message": message}
    if metrics:
        for k, v in _flatten(metrics):
            if k != "status":
                row[k] = v
    row["compute_time_s"] = time.perf_counter() - t0
    return _jsonable(row)


def run_one(spec: RunSpec) -> dict:
    """Run one spec; never raises on a bad scenario or a failed simulation.

    Returns
    -------
    dict
        One table row: ``run``, ``run_id``, the inputs, ``status`` (simulate's — "ok",
        "diverged", "nan", "solver_failed", "interrupted" — or "invalid" for a scenario that cannot
        be built, "refused" for a path the reference planner refuses, "error" for anything else),
        ``message``, every metric flattened (``iae.er``, ``qp.failures``, ``peak_torque_Nm.2``),
        and ``compute_time_s`` (wall time of the whole run).
    """
    from trailersim.sim import simulate

    t0 = time.perf_counter()
    try:
        scenario = scenario_from_dict(spec.scenario, source=f"run {spec.index}")
    except TrailersimError as exc:
        return _row(spec, "invalid", str(exc).replace("\n", "; "), None, t0)
    try:
        result = simulate(scenario)
    except PathError as exc:
        return _row(spec, "refused", str(exc), None, t0)
    except Exception as exc:  # a failed run is a row, whatever failed
        return _row(spec, "error", f"{type(exc).__name__}: {exc}", None, t0)
    try:
        metrics = result.metrics(**spec.metric_options)
    except Exception as exc:
        return _row(spec, result.status if not result.ok else "error",
                    f"{result.message}; the metrics failed: {type(exc).__name__}: {exc}", None, t0)
    return _row(spec, result.status, result.message, metrics, t0)


def _failed(spec: RunSpec, status: str, message: str) -> dict:
    return _row(spec, status, message, None, time.perf_counter())


# ------------------------------------------------------------------------------------------------
# engines


def _serial(todo: list[RunSpec], workers) -> Iterator[dict]:
    for spec in todo:
        yield run_one(spec)


def _ignore_sigint() -> None:  # pragma: no cover - runs in the worker processes
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _processes(todo: list[RunSpec], workers, func=None) -> Iterator[dict]:
    """A spawn process pool running ``func`` (default :func:`run_one`) on each spec.

    When a worker dies (segfault, out-of-memory kill) the pool is broken and every pending run
    with it: those runs are retried in a new pool, then each alone in its own, and only a run
    that kills its worker alone becomes a row with status "error"."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    func = func or run_one
    ctx = multiprocessing.get_context("spawn")
    queue, attempt = list(todo), 0
    while queue:
        alone = attempt >= 2
        batches = [[s] for s in queue] if alone else [queue]
        broken = []
        for batch in batches:
            n = 1 if alone else max(1, min(workers, len(batch)))
            ex = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_ignore_sigint)
            try:
                if not alone:
                    _probe(ex)
                futures = {ex.submit(func, s): s for s in batch}
                for fut in as_completed(futures):
                    spec = futures[fut]
                    try:
                        yield fut.result()
                    except BrokenProcessPool:
                        if alone:
                            yield _failed(spec, "error", "the worker process died running "
                                          "this run (crash or out of memory)")
                        else:
                            broken.append(spec)
                    except Exception as exc:
                        yield _failed(spec, "error", f"{type(exc).__name__}: {exc}")
            finally:
                ex.shutdown(wait=True, cancel_futures=True)
        queue, attempt = sorted(broken, key=lambda s: s.index), attempt + 1


def _probe(ex) -> None:
    """Wait for the pool's workers to start; a pool that cannot start is a StudyError."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        ex.submit(_worker_version).result()
    except BrokenProcessPool:
        raise StudyError(
            "the worker processes could not start; a script that runs a study must do so under "
            "`if __name__ == \"__main__\":` (the workers are spawned and import the script)"
        ) from None


def _worker_version() -> str:  # runs in the workers
    import trailersim

    return trailersim.__version__


def _dask_client(scheduler, workers):
    """``(client, things to close)`` for a scheduler address, "local"/None, or a Client."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise StudyError("engine 'dask' needs the distributed package: pip install "
                         "'dask[distributed]'") from None
    if isinstance(scheduler, Client):
        return scheduler, []
    if scheduler is None or scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
        return client, [client, cluster]
    if isinstance(scheduler, str):
        try:
            client = Client(scheduler)  # timeout: dask config distributed.comm.timeouts.connect
        except (OSError, TimeoutError) as exc:
            raise StudyError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                             f"({type(exc).__name__}: {exc}); start one with `dask scheduler` "
                             "and workers with `dask worker ADDRESS`") from None
        return client, [client]
    client = Client(scheduler)  # a cluster object
    return client, [client]


def _check_workers(client) -> None:
    from trailersim import __version__

    try:
        versions = client.run(_worker_version)
    except Exception as exc:
        raise StudyError(
            f"the Dask workers cannot import trailersim ({type(exc).__name__}: {exc}); install "
            f"trailersim {__version__} on every worker") from None
    if not versions:
        raise StudyError("the Dask cluster has no workers; start some with `dask worker "
                         "ADDRESS`")
    other = {w: v for w, v in versions.items() if v != __version__}
    if other:
        w, v = next(iter(other.items()))
        raise StudyError(f"Dask worker {w} has trailersim {v}, this machine {__version__}: "
                         "install the same version on every worker (results would differ)")


def _dask(todo: list[RunSpec], workers, scheduler=None) -> Iterator[dict]:
    from distributed import as_completed

    client, own = _dask_client(scheduler, workers)
    futures = []
    try:
        _check_workers(client)
        futures = client.map(run_one, todo, pure=False)
        specs = {f.key: s for f, s in zip(futures, todo)}
        for fut in as_completed(futures):
            spec = specs[fut.key]
            try:
                yield fut.result()
            except Exception as exc:  # e.g. KilledWorker: the run is a row, the study goes on
                yield _failed(spec, "error", f"{type(exc).__name__}: {exc}")
            fut.release()
    finally:
        if futures:
            client.cancel([f for f in futures if not f.done()])
        for thing in own:
            thing.close()


# ------------------------------------------------------------------------------------------------
# the output folder


def read_rows(out) -> dict[str, dict]:
    """The finished rows recorded in ``out/runs.jsonl``, by run id (a torn last line, left by a
    crash in the middle of a write, is ignored)."""
    path = FsPath(out) / RUNS_FILE
    rows: dict[str, dict] = {}
    if not path.is_file():
        return rows
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict) and "run_id" in row:
                rows[row["run_id"]] = row
    return rows


class _Recorder:
    """Appends each finished row to runs.jsonl, flushed and fsynced at once."""

    def __init__(self, out):
        self.path = None if out is None else FsPath(out) / RUNS_FILE
        self.fh = None

    def __enter__(self):
        if self.path is not None:
            torn = self.path.is_file() and self.path.stat().st_size > 0 and (
                self.path.read_bytes()[-1:] != b"\n")
            self.fh = open(self.path, "a", encoding="utf-8")
            if torn:
                self.fh.write("\n")
        return self

    def write(self, row: dict, input_names) -> None:
        if self.fh is None:
            return
        self.fh.write(json.dumps({**row, "_inputs": list(input_names)}, allow_nan=True) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def __exit__(self, *exc):
        if self.fh is not None:
            self.fh.close()


def _prepare_out(out: FsPath, study: Study, resume: bool, force: bool) -> dict[str, dict]:
    import tomli_w

    from trailersim.io import atomic_write_text
    from trailersim.report import OutputExistsError

    record = out / "study.toml"
    current = study.to_dict()
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"--out {out}: exists and is not a folder; choose another path")
    if out.is_dir() and not force:
        if record.is_file():
            try:
                import tomllib

                old = tomllib.loads(record.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = None
            if old != current:
                raise OutputExistsError(
                    f"--out {out}: holds the results of a different study ({record}); pass "
                    "--force to replace its tables (finished runs with the same inputs are "
                    "still reused), or choose another folder")
        elif any(not p.name.startswith(".") for p in out.iterdir()):
            raise OutputExistsError(f"--out {out}: is not empty and holds no trailersim study; "
                                    "pass --force or choose another folder")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(record, tomli_w.dumps(current))
    if not resume:
        atomic_write_text(out / RUNS_FILE, "")
    return read_rows(out)


def _table(specs: list[RunSpec], rows: dict[str, dict]):
    import pandas as pd

    records, inputs, rest = [], [], []
    for spec in specs:
        stored = rows.get(spec.run_id)
        if stored is None:
            continue
        old_inputs = set(stored.get("_inputs", ()))
        rec = {"run": spec.index, "run_id": spec.run_id, **spec.inputs}
        for k, v in stored.items():
            if k not in rec and k not in old_inputs and k != "_inputs":
                rec[k] = v
        records.append(rec)
        for k in spec.inputs:
            if k not in inputs:
                inputs.append(k)
        for k in rec:
            if k not in rest and k not in spec.inputs and k not in _HEAD and k not in _STATUS:
                rest.append(k)
    rest = [k for k in rest if k != "compute_time_s"] + ["compute_time_s"]
    columns = [*_HEAD, *inputs, *_STATUS, *rest] if records else [*_HEAD, *_STATUS]
    df = pd.DataFrame.from_records(records, columns=columns)
    return df


def _write_tables(out: FsPath, df, summary) -> list[FsPath]:
    import io

    from trailersim.io import atomic_write_bytes, atomic_write_text

    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return [
        atomic_write_bytes(out / "results.parquet", buf.getvalue()),
        atomic_write_text(out / "results.csv", df.to_csv(index=False)),
        atomic_write_text(out / "summary.csv", summary.to_csv()),
    ]


# ------------------------------------------------------------------------------------------------
# running a study


def run_study(study: Study, engine: str | None = None, scheduler=None, out=None,
              resume: bool = True, progress: bool = True, workers: int | None = None,
              force: bool = False, plots: bool = True):
    """Run every run of ``study`` and return the table.

    Parameters
    ----------
    study : Study
        From :func:`load_study` (or built in Python).
    engine : {"processes", "dask", "serial"}, optional
        Default "dask" when ``scheduler`` is given, else "processes".
    scheduler : str, distributed.Client or None
        Dask only: ``"tcp://host:8786"`` (an existing scheduler), ``"local"`` or None (a
        LocalCluster of ``workers`` processes on this machine), or a Client.
    out : path, optional
        Folder for ``runs.jsonl`` (each finished row, at once), ``results.parquet``,
        ``results.csv``, ``summary.csv``, ``study.toml`` and the plots.
    resume : bool
        Reuse the finished rows found in ``out/runs.jsonl`` (same run id = same inputs).
    progress : bool
        A progress bar on stderr.
    workers : int, optional
        Worker processes (default: all cores); ignored for an existing Dask cluster.
    force : bool
        Replace the tables of a different study in ``out``.
    plots : bool
        Write the plots into ``out``.

    Returns
    -------
    pandas.DataFrame
        One row per run, sorted by ``run``: ``run``, ``run_id``, the inputs, ``status``,
        ``message``, every metric, ``compute_time_s``. ``df.attrs["timing"]`` holds the engine,
        the workers, the runs computed and reused, the wall time and runs per second.

    Raises
    ------
    StudyError
        When the engine cannot start (no scheduler at the address, trailersim missing on the
        workers). A run that fails is a row, never an exception.
    KeyboardInterrupt
        Interrupted: the rows finished so far are in ``out/runs.jsonl``; rerun to resume.
    """
    if engine is None:
        engine = "dask" if scheduler is not None else "processes"
    if engine not in ENGINES:
        raise SettingsError(f"engine = {engine!r} is invalid: choose one of {ENGINES}")
    if scheduler is not None and engine != "dask":
        raise SettingsError(f"scheduler = {scheduler!r} needs engine = 'dask' (got {engine!r})")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise SettingsError(f"workers = {workers!r} is invalid: must be an integer >= 1")
    workers = workers or os.cpu_count() or 1
    specs = expand(study)
    unique: dict[str, RunSpec] = {}
    for s in specs:
        unique.setdefault(s.run_id, s)
    out = FsPath(out) if out is not None else None
    rows = _prepare_out(out, study, resume, force) if out is not None else {}
    todo = [s for rid, s in unique.items() if rid not in rows]
    reused = len(unique) - len(todo)
    t0 = time.perf_counter()
    computed = 0
    if todo:
        runner = {"serial": _serial, "processes": _processes,
                  "dask": lambda t, w: _dask(t, w, scheduler)}[engine]
        bar = _progress(len(unique), reused, progress, study.name)
        gen = runner(todo, workers)
        try:
            with _Recorder(out) as rec:
                for row in gen:
                    if row.get("status") == "interrupted":
                        # Ctrl-C reached a simulation (in this process, or a worker): stop the
                        # study; the run is not finished, a resume reruns it
                        raise KeyboardInterrupt
                    row = json.loads(json.dumps(row, allow_nan=True))  # as read back on resume
                    rows[row["run_id"]] = row
                    rec.write(row, unique[row["run_id"]].inputs)
                    computed += 1
                    if bar is not None:
                        bar.update(1)
        finally:
            gen.close()
            if bar is not None:
                bar.close()
    wall = time.perf_counter() - t0
    df = _table(specs, rows)
    df.attrs["timing"] = {
        "engine": engine,
        "workers": workers if not (engine == "dask" and isinstance(scheduler, str)
                                   and scheduler != "local") else None,
        "runs": len(specs),
        "computed": computed,
        "reused": reused,
        "wall_s": wall,
        "runs_per_s": computed / wall if computed and wall > 0 else None,
    }
    if out is not None:
        summary = summarize(df)
        _write_tables(out, df, summary)
        if plots and (df["status"] == "ok").any():
            plot_study(df, study, out=out)
    return df


def _progress(total: int, done: int, enabled: bool, name: str):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, initial=done, desc=name, unit="run", dynamic_ncols=True,
                smoothing=0.1)


def benchmark_study(study: Study, engine: str | None = None, **kwargs) -> dict:
    """Run ``study`` without output or progress bar and return its timing: ``{"engine",
    "workers", "runs", "computed", "reused", "wall_s", "runs_per_s"}`` (wall time from the first
    submission to the last row, the engine's start-up included)."""
    t0 = time.perf_counter()
    df = run_study(study, engine=engine, progress=False, **kwargs)
    timing = dict(df.attrs["timing"])
    timing["total_s"] = time.perf_counter() - t0
    timing["ok"] = int((df["status"] == "ok").sum())
    return timing


# ------------------------------------------------------------------------------------------------
# summary and plots


def _metric_columns(df, study: Study | None = None) -> list[str]:
    import pandas as pd

    inputs = set(study.axis_names) if study is not None else set()
    return [c for c in df.columns if c not in _NOT_METRICS and c not in inputs
            and c not in TIMING_COLUMNS and pd.api.types.is_numeric_dtype(df[c])
            and not (inputs == set() and c in _input_columns(df))]


def _input_columns(df) -> list[str]:
    cols = list(df.columns)
    try:
        return cols[cols.index("run_id") + 1: cols.index("status")]
    except ValueError:
        return []


def summarize(df, metrics: Iterable[str] | None = None):
    """Statistics of each metric over the runs that completed (status "ok").

    Returns
    -------
    pandas.DataFrame
        Indexed by metric: ``n``, ``mean``, ``std``, ``min``, ``p50``, ``p95``, ``max`` and
        ``worst_run`` (the run with the largest value: every metric here is an error, a size or
        a count, larger is worse).
    """
    import pandas as pd

    ok = df[df["status"] == "ok"] if "status" in df else df
    names = list(metrics) if metrics is not None else _metric_columns(df)
    rows = []
    for name in names:
        x = pd.to_numeric(ok[name], errors="coerce").dropna() if name in ok else pd.Series([],
                                                                                          float)
        n = len(x)
        rows.append({
            "metric": name,
            "n": n,
            "mean": x.mean() if n else math.nan,
            "std": x.std(ddof=1) if n > 1 else math.nan,
            "min": x.min() if n else math.nan,
            "p50": x.median() if n else math.nan,
            "p95": x.quantile(0.95) if n else math.nan,
            "max": x.max() if n else math.nan,
            "worst_run": int(ok.loc[x.idxmax(), "run"]) if n else -1,
        })
    columns = ["metric", "n", "mean", "std", "min", "p50", "p95", "max", "worst_run"]
    return pd.DataFrame(rows, columns=columns).set_index("metric")


def format_summary(df, study: Study | None = None, metrics: Iterable[str] | None = None) -> str:
    """The terminal summary: run counts by status, the failures, and per headline metric the
    mean, spread and worst case (with the worst run's inputs)."""
    metrics = list(metrics if metrics is not None else
                   (study.metrics if study is not None else DEFAULT_METRICS))
    metrics = [m for m in metrics if m in df.columns]
    counts = df["status"].value_counts()
    lines = [f"{len(df)} runs: " + ", ".join(f"{n} {s}" for s, n in counts.items())]
    failed = df[df["status"] != "ok"]
    for status, group in failed.groupby("status", sort=False):
        first = group.iloc[0]
        lines.append(f"  {status}: runs {_ranges(group['run'].tolist())}; e.g. run "
                     f"{first['run']}: {first['message']}")
    if not metrics or not (df["status"] == "ok").any():
        return "\n".join(lines)
    summary = summarize(df, metrics)
    inputs = _input_columns(df)
    width = max(len(m) for m in metrics)
    lines.append("")
    lines.append(f"{'metric':<{width}}  {'mean':>10}  {'std':>10}  {'min':>10}  {'max':>10}"
                 "  worst run")
    by_run = df.set_index("run")
    for m, s in summary.iterrows():
        worst = int(s["worst_run"])
        where = ", ".join(f"{c}={by_run.at[worst, c]}" for c in inputs) if worst >= 0 else ""
        lines.append(f"{m:<{width}}  {_fmt(s['mean'])}  {_fmt(s['std'])}  {_fmt(s['min'])}  "
                     f"{_fmt(s['max'])}  {worst} ({where})")
    return "\n".join(lines)


def _fmt(x) -> str:
    return f"{x:>10.4g}" if isinstance(x, (int, float)) and math.isfinite(x) else f"{'-':>10}"


def _ranges(runs: list[int]) -> str:
    runs = sorted(runs)
    parts, start = [], None
    for i, r in enumerate(runs):
        if start is None:
            start = r
        if i + 1 == len(runs) or runs[i + 1] != r + 1:
            parts.append(f"{start}" if start == r else f"{start}-{r}")
            start = None
    text = ", ".join(parts)
    return text if len(text) < 60 else text[:57] + "..."


def plot_study(df, study: Study | None = None, metrics: Iterable[str] | None = None, out=None,
               dpi: int = 110):
    """Figures of a study: each headline metric against each numeric swept parameter (one line
    per value of a second axis, when there is one), and histograms over the seeds (an axis on
    ``seed``, or a random study).

    Only runs with status "ok" are drawn. matplotlib is imported here, not with the module.

    Returns
    -------
    list
        The figures; with ``out``, the PNG paths written (atomically) instead.
    """
    import pandas as pd

    from trailersim.plotting import _plt, _save

    plt = _plt()
    metrics = [m for m in (metrics if metrics is not None else
                           (study.metrics if study is not None else DEFAULT_METRICS))
               if m in df.columns][:6]
    ok = df[df["status"] == "ok"]
    inputs = _input_columns(df)
    title = study.name if study is not None else "study"
    figures: list[tuple[str, Any]] = []
    if not metrics or ok.empty:
        return []
    numeric = [c for c in inputs if pd.api.types.is_numeric_dtype(df[c])
               and df[c].nunique() > 1]
    seed_axes = [c for c in numeric if c.split(".")[-1] == "seed"]
    random_study = study is not None and study.mode == "random"
    ncols = min(3, len(metrics))
    nrows = math.ceil(len(metrics) / ncols)

    def grid():
        fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows),
                                 squeeze=False, layout="constrained")
        for ax in axes.ravel()[len(metrics):]:
            ax.set_visible(False)
        return fig, axes.ravel()

    if seed_axes or random_study or not numeric:
        fig, axes = grid()
        for ax, m in zip(axes, metrics):
            x = pd.to_numeric(ok[m], errors="coerce").dropna()
            ax.hist(x, bins=min(30, max(5, int(math.sqrt(len(x))) + 1)), color="tab:blue",
                    alpha=0.8)
            ax.axvline(x.mean(), color="k", lw=1, label=f"mean {x.mean():.4g}")
            ax.set_xlabel(m)
            ax.set_ylabel("runs")
            ax.legend(fontsize=8)
        fig.suptitle(f"{title}: distribution over {len(ok)} runs"
                     + (f" ({', '.join(seed_axes)})" if seed_axes else ""))
        figures.append(("hist", fig))
    for axis in (c for c in numeric if c not in seed_axes):
        others = [c for c in inputs if c != axis and c not in seed_axes and df[c].nunique() > 1]
        group = others[0] if others and df[others[0]].nunique() <= 8 else None
        fig, axes = grid()
        for ax, m in zip(axes, metrics):
            if group is None:
                if random_study or len(others) > 0 or seed_axes:
                    ax.plot(ok[axis], ok[m], ".", color="tab:blue", alpha=0.6)
                mean = ok.groupby(axis)[m].mean()
                if not random_study:
                    ax.plot(mean.index, mean.values, "o-", color="tab:red", lw=1.2)
            else:
                for value, g in ok.groupby(group, sort=True):
                    g = g.groupby(axis)[m].mean()
                    ax.plot(g.index, g.values, "o-", lw=1.2, label=f"{group} = {value}")
                ax.legend(fontsize=8)
            lo, hi = ok[axis].min(), ok[axis].max()
            if lo > 0 and hi / lo >= 50:  # values over decades (weights, gains)
                ax.set_xscale("log")
            ax.set_xlabel(axis)
            ax.set_ylabel(m)
            ax.grid(alpha=0.3)
        fig.suptitle(f"{title}: metrics against {axis}")
        figures.append((f"vs_{axis}", fig))
    if out is None:
        return [f for _, f in figures]
    out = FsPath(out)
    return [_save(fig, out / f"plot_{_safe(name)}.png", dpi) for name, fig in figures]


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in name)
