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
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Any

from pydantic import ValidationError, create_model

from trailersim.batch.study import DEFAULT_METRICS, Axis, Study
from trailersim.errors import ScenarioFileError
from trailersim.files.inputs import read_toml
from trailersim.files.scenario import _resolve_files, load_scenario_dict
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
    metrics = tuple(report.metrics) if report and report.metrics else DEFAULT_METRICS
    return Study(  # checks itself
        base=base,
        axes=tuple(_make_axis(ax) for ax in sweep.axis),
        mode=sweep.mode or "grid",
        samples=sweep.samples,
        seed=sweep.seed if sweep.seed is not None else 0,
        name=model.name or "study",
        metrics=metrics,
        transient=report.transient if report and report.transient is not None else 20.0,
        final_window=(report.final_window if report and report.final_window is not None
                      else 10.0),
        source=source,
    )


def _make_axis(ax) -> Axis:
    """The axis as written (checked by the :class:`Study` it goes into)."""
    fields = (ax.field,) if isinstance(ax.field, str) else tuple(ax.field)
    return Axis(
        fields=fields,
        values=tuple(ax.values) if ax.values is not None else None,
        low=ax.low, high=ax.high, num=ax.num,
        log=bool(ax.log), integer=bool(ax.integer),
        labels=tuple(ax.labels) if ax.labels is not None else None,
    )


def _load_base(base, source: str, base_dir) -> dict:
    """The base scenario: a file name, or a table (optionally ``file = "..."`` plus overrides),
    its files read in (the :class:`Study` checks it and makes every field explicit)."""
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
    return _merge(out, _resolve_files(base, base_dir, source, "base."))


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
