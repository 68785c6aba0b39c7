"""Study files: TOML in, a checked :class:`~trailersim.batch.Study` out.

A study is a base scenario and a sweep (format: ``docs/scenarios.md``)::

    base = "paper.toml"            # or a [base] table (with an optional file = "...")

    [sweep]
    mode = "grid"                  # or "random" (with samples = N, seed = S)

    [[sweep.axis]]
    field = "mpc.Q"                # any scenario key, dotted
    values = [10, 100, 1000]

The sections are pydantic models built from the value types of :mod:`trailersim.files.schema`;
every axis field is tried on the base scenario, so a misspelt key is refused when the study is
loaded, not in every run.
"""

from __future__ import annotations

import copy
import difflib
import math
import warnings
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Any

from pydantic import ValidationError, create_model

from trailersim.batch.study import (
    DEFAULT_METRICS,
    MAX_INTEGER,
    MAX_RUNS,
    METRIC_NAMES,
    Axis,
    Study,
    count_text,
)
from trailersim.errors import ScenarioFileError, TrailersimWarning
from trailersim.files.inputs import read_toml
from trailersim.files.scenario import (
    _resolve_files,
    _set_dotted,
    load_scenario_dict,
    scenario_from_dict,
    scenario_to_dict,
)
from trailersim.files.schema import (
    _CONFIG,
    _SIMPLE,
    _annotated,
    _choice,
    _fail,
    _format_validation_error,
    _list_of,
    _one_of,
    _show,
    _ValueType,
)

__all__ = ["load_study", "study_from_dict"]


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
    if sweep.seed is not None and sweep.seed < 0:
        problems.append(f"{source}: sweep.seed: negative (got {sweep.seed}; expected an integer "
                        ">= 0)")
    problems += _report_problems(report, source)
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
    count = math.prod(a.size or 0 for a in axes) if mode == "grid" else sweep.samples
    if count > MAX_RUNS:
        what = ("sweep.samples" if mode == "random" else
                "sweep.axis: " + " x ".join(count_text(a.size) for a in axes) + " values")
        raise ScenarioFileError(
            f"{source}: {what}: {count_text(count)} runs, more than the limit of {MAX_RUNS:,} "
            "(expected fewer values or samples; split a larger study into several)")
    for i, axis in enumerate(axes):
        _check_axis_fields(base, axis, source, i)
        if mode == "grid" and axis.integer and axis.num is not None:
            distinct = len(set(axis.grid_values()))
            if distinct < axis.num:
                warnings.warn(
                    f"{source}: sweep.axis.{i}: num = {axis.num} points of {axis.low:g} .. "
                    f"{axis.high:g} rounded to integers are {distinct} distinct values: runs "
                    "repeat (give num <= the integers in the range, or no num for every one)",
                    TrailersimWarning, stacklevel=2)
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


def _report_problems(report, source: str) -> list[str]:
    """Unknown metric names, and windows that are not finite times >= 0."""
    problems = []
    if report is None:
        return problems
    for j, name in enumerate(report.metrics or ()):
        if name not in METRIC_NAMES:
            close = difflib.get_close_matches(name, sorted(METRIC_NAMES), n=1, cutoff=0.6)
            problems.append(
                f"{source}: report.metrics.{j}: unknown metric (got {name!r}; expected a column "
                "of the table such as 'iae.er', 'swept_path_width_m', 'qp.failures'"
                + (f"; did you mean {close[0]!r}?)" if close else "; see docs/scenarios.md)"))
    for key in ("transient", "final_window"):
        value = getattr(report, key)
        if value is not None and not (math.isfinite(value) and value >= 0):
            problems.append(f"{source}: report.{key}: not a finite time >= 0 (got {value}; "
                            "expected seconds, e.g. 10.0)")
    return problems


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
        elif not (math.isfinite(ax.low) and math.isfinite(ax.high)):
            bad = "low" if not math.isfinite(ax.low) else "high"
            problems.append(f"{where}.{bad}: not a finite number (got {getattr(ax, bad)}; "
                            "expected a finite bound of the range)")
        elif not ax.low < ax.high:
            problems.append(f"{where}.high: not above low (got low = {ax.low}, high = "
                            f"{ax.high}; expected low < high)")
        elif ax.log and ax.low <= 0:
            problems.append(f"{where}.low: not > 0 with log = true (got {ax.low}; expected a "
                            "positive range)")
        elif ax.integer and max(abs(ax.low), abs(ax.high)) > MAX_INTEGER:
            problems.append(f"{where}: integer range beyond 2^53 (got low = {ax.low:g}, high = "
                            f"{ax.high:g}; expected integer bounds within +-{MAX_INTEGER})")
        elif ax.integer and math.floor(ax.high) < math.ceil(ax.low):
            problems.append(f"{where}: no integer from low to high (got low = {ax.low}, high = "
                            f"{ax.high}; expected a range holding at least one integer)")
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

