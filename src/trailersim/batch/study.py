"""Studies: many runs of one scenario with some fields swept — a grid, a random sample, seeds.

A study is a base scenario and a sweep over some of its fields (the file format is in
:mod:`trailersim.batch.study_file` and ``docs/scenarios.md``).

:func:`expand` turns it into one :class:`RunSpec` per run, in a fixed order, each with a stable
``run_id`` (a hash of the canonical JSON of its scenario and metric settings). Study files are read
by :mod:`trailersim.batch.study_file`; the runs are computed by :mod:`trailersim.batch.engines`.

This module is the data model, and a :class:`Study` checks itself when it is made (built from a
file, in Python, or by :meth:`Study.replace`); it imports the file layer inside the functions
that check and expand one, so that importing it stays cheap.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from trailersim.errors import ScenarioFileError, TrailersimError, TrailersimWarning

__all__ = ["Axis", "Study", "RunSpec", "expand", "DEFAULT_METRICS", "METRIC_NAMES", "MAX_RUNS",
           "MAX_INTEGER"]

#: Most runs of one study: a larger one (``samples = 1000000000``, an integer axis over 1e9
#: values, two axes of 1e5 values) is refused before anything is built; split it into studies.
MAX_RUNS = 1_000_000
#: Largest magnitude of the bounds of an integer range (exact as a float, drawn as int64).
MAX_INTEGER = 2**53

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


def _metric_names() -> frozenset[str]:
    """Every metric column of a study's table (the flattened keys of
    :func:`trailersim.analysis.metrics.compute_metrics`, active and passive)."""
    from trailersim.analysis.metrics import ERROR_KEYS

    indices = (*ERROR_KEYS, "ef", "er", "em")
    names = {f"{a}.{k}" for a in ("signed_area", "iae") for k in indices}
    names |= {f"{a}.{k}" for a in ("rms", "max_abs", "final_window_rms") for k in ERROR_KEYS}
    names |= {"em_smc.signed_area", "em_smc.iae", "hitch_error_rms_rad", "hitch_error_max_rad",
              "swept_path_width_m", "max_trailer_offset_m", "max_tractor_offset_m",
              "duration_s", "transient_s", "compute_time_s", "after_transient_from_s",
              "notes.0"}
    names |= {f"{a}.{i}" for a in ("max_abs_ubar", "max_abs_dubar", "peak_torque_Nm")
              for i in range(3)}
    names |= {f"qp.{k}" for k in ("solves", "failures", "fallbacks", "median_solve_us",
                                  "p99_solve_us", "max_iterations", "max_slack")}
    names |= {f"natural.{a}.{k}" for a in ("signed_area", "iae") for k in ("x2", "y2", "theta",
                                                                             "er")}
    names.add("natural.final_window_rms_theta")
    names |= _swept_names()
    return frozenset(names)


def _swept_names() -> set[str]:
    """The ``swept.*`` and ``site.*`` columns (docs/swept_path.md §4), for both layouts of the
    trailer's wheels (two pairs, or one pair on the axle)."""
    from trailersim.geometry import OUTLINE_NAMES

    outlines = (*OUTLINE_NAMES, "trailer_wheel_left", "trailer_wheel_right")
    names = {f"swept.{k}" for k in (
        "from_s", "samples", "sampling_step_m", "sampling_error_m", "sampling_error_outside_m",
        "margin_m", "area_m2", "body_area_m2", "clearance_area_m2")}
    names |= {f"swept.{o}_area_m2" for o in outlines}
    names |= {f"swept.{p}max_width_{k}" for p in ("", "body_") for k in (
        "m", "t_s", "x_m", "y_m", "after_transient_m", "after_transient_t_s")}
    names |= {f"swept.offtracking_{o}_m" for o in outlines if "wheel" in o}
    names |= {f"site.{k}" for k in (
        "obstacles", "margin_m", "min_clearance_m", "min_clearance_t_s", "min_clearance_x_m",
        "min_clearance_y_m", "min_clearance_outline", "min_clearance_obstacle", "conflict_count",
        "conflict_time_s")}
    return names


#: Names a study's ``[report] metrics`` may use: every metric column of the table.
METRIC_NAMES = _metric_names()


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

    @property
    def size(self) -> int | None:
        """Values of the axis in a grid (counted, not built); None for a range without ``num``
        that is not ``integer`` (random studies only)."""
        if self.values is not None:
            return len(self.values)
        if self.num is not None:
            return self.num
        if self.integer:
            return max(0, math.floor(self.high) - math.ceil(self.low) + 1)
        return None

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
        Passed to :func:`trailersim.analysis.metrics.compute_metrics` [s].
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

    def __post_init__(self) -> None:
        """Check the study as a study file is checked (one line per problem, naming
        ``source`` and the key), and make every field of the base explicit."""
        object.__setattr__(self, "base", _canonical_base(self.base, self.source))
        problems = _study_problems(self)
        if problems:
            raise ScenarioFileError(problems)
        if self.run_count > MAX_RUNS:
            what = ("sweep.samples" if self.mode == "random" else "sweep.axis: "
                    + " x ".join(count_text(a.size) for a in self.axes) + " values")
            raise ScenarioFileError(
                f"{self.source}: {what}: {count_text(self.run_count)} runs, more than the limit "
                f"of {MAX_RUNS:,} (expected fewer values or samples; split a larger study into "
                "several)")
        for i, axis in enumerate(self.axes):
            _check_axis_fields(self.base, axis, self.source, i)
            if self.mode == "grid" and axis.integer and axis.num is not None:
                distinct = len(set(axis.grid_values()))
                if distinct < axis.num:
                    warnings.warn(
                        f"{self.source}: sweep.axis.{i}: num = {axis.num} points of "
                        f"{axis.low:g} .. {axis.high:g} rounded to integers are {distinct} "
                        "distinct values: runs repeat (give num <= the integers in the range, "
                        "or no num for every one)", TrailersimWarning, stacklevel=3)

    def replace(self, **changes) -> Study:
        """A modified copy, checked like a loaded study."""
        return dataclasses.replace(self, **changes)

    def with_base(self, changes: Mapping[str, Any]) -> Study:
        """A copy whose base has the dotted keys of ``changes`` set, e.g.
        ``study.with_base({"duration": 5.0, "mpc.Np": 10})``."""
        from trailersim.files.scenario import _set_dotted

        base = copy.deepcopy(self.base)
        for key, value in changes.items():
            _set_dotted(base, key, value, self.source, "base")
        return self.replace(base=base)

    @property
    def run_count(self) -> int:
        """Runs of the study (counted, not built): ``samples``, or the product of the axes'
        sizes."""
        if self.mode == "random":
            return int(self.samples or 0)
        return math.prod(a.size or 0 for a in self.axes)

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


def _canonical_base(base, source: str) -> dict:
    """The base scenario with every field explicit, so that an axis sets a key of the actual
    path, disturbance term, ... (a base that is no scenario is refused, keys prefixed
    ``base.``)."""
    from trailersim.files.scenario import scenario_from_dict, scenario_to_dict

    if not isinstance(base, Mapping):
        raise ScenarioFileError(f"{source}: base: not a table (got {type(base).__name__}; "
                                "expected the content of a scenario file)")
    canonical = scenario_to_dict(scenario_from_dict(base, source=source, _prefix="base."))
    if base.get("duration") == "path":
        canonical["duration"] = "path"  # follows a swept path
    return canonical


def _study_problems(study: Study) -> list[str]:
    """What is wrong with the sweep and the report of ``study``, one line each."""
    source = study.source
    problems: list[str] = []
    if study.mode not in ("grid", "random"):
        problems.append(f"{source}: sweep.mode: got {study.mode!r} (expected \"grid\" or "
                        "\"random\")")
    if not study.axes:
        problems.append(f"{source}: sweep.axis: empty (expected at least one [[sweep.axis]])")
    if study.mode == "random" and (study.samples is None or study.samples < 1):
        problems.append(f"{source}: sweep.samples: "
                        + ("missing" if study.samples is None else f"got {study.samples}")
                        + " (expected the number of runs of a random study, >= 1)")
    if study.mode == "grid" and study.samples is not None:
        problems.append(f"{source}: sweep.samples: only for mode = \"random\" (got "
                        f"{study.samples}; expected no samples in a grid)")
    if study.seed < 0:
        problems.append(f"{source}: sweep.seed: negative (got {study.seed}; expected an integer "
                        ">= 0)")
    for j, name in enumerate(study.metrics):
        if name not in METRIC_NAMES:
            close = difflib.get_close_matches(name, sorted(METRIC_NAMES), n=1, cutoff=0.6)
            problems.append(
                f"{source}: report.metrics.{j}: unknown metric (got {name!r}; expected a column "
                "of the table such as 'iae.er', 'swept_path_width_m', 'qp.failures'"
                + (f"; did you mean {close[0]!r}?)" if close else "; see docs/scenarios.md)"))
    for key in ("transient", "final_window"):
        value = getattr(study, key)
        if not (math.isfinite(value) and value >= 0):
            problems.append(f"{source}: report.{key}: not a finite time >= 0 (got {value}; "
                            "expected seconds, e.g. 10.0)")
    valid = []
    for i, axis in enumerate(study.axes):
        errs = _axis_problems(axis, study.mode, f"{source}: sweep.axis.{i}")
        problems += errs
        if not errs:
            valid.append(axis)
    names = [a for ax in valid for a in ax.fields]
    for name in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"{source}: sweep.axis: field {name!r} is swept twice (expected each "
                        "field in one axis; sweep fields together with field = [..])")
    return problems


def _axis_problems(ax: Axis, mode: str, where: str) -> list[str]:
    from trailersim.files.schema import _show

    fields = ax.fields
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
            if not isinstance(v, (list, tuple)) or len(v) != len(fields):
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
    return problems


def _check_axis_fields(base: dict, axis: Axis, source: str, i: int) -> None:
    """Refuse an axis whose field is not a key of the scenario (a misspelling)."""
    from trailersim.files.scenario import _set_dotted, scenario_from_dict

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
    controller : object or None
        The controller of the run (:func:`trailersim.simulate`'s ``controller``; None: the
        paper's); picklable for the process and Dask engines.
    """

    index: int
    run_id: str
    scenario: dict
    inputs: dict
    metric_options: dict = dataclasses.field(default_factory=dict)
    controller: object = None

    __hash__ = None


def controller_id(controller) -> str:
    """A stable description of a controller for run ids and tables: its class and, unless the
    class defines its own ``__repr__``, its attributes (sorted, as JSON)."""
    cls = type(controller)
    name = f"{cls.__module__}.{cls.__qualname__}"
    if cls.__repr__ is not object.__repr__:
        return f"{name}: {controller!r}"
    state = {k: v for k, v in sorted(vars(controller).items()) if not k.startswith("_")}
    return f"{name}: {json.dumps(state, sort_keys=True, default=repr)}"


def with_controller(specs: list[RunSpec], controller) -> list[RunSpec]:
    """The runs of ``specs`` with ``controller``: a ``controller`` input column, and run ids
    that differ from the default controller's (so a resumed study never mixes them)."""
    cid = controller_id(controller)
    out = []
    for s in specs:
        rid = hashlib.sha256(f"{s.run_id}|{cid}".encode()).hexdigest()[:16]
        out.append(dataclasses.replace(s, run_id=rid, inputs={**s.inputs, "controller": cid},
                                       controller=controller))
    return out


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


def count_text(n: int) -> str:
    """A run count for a message (a 400-digit count as "more than 10^15")."""
    return f"{n:,}" if n < 10**15 else "more than 10^15"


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
    from trailersim.files.scenario import (
        _set_dotted,
        canonical_json,
        scenario_from_dict,
        scenario_to_dict,
    )

    options = {"transient": float(study.transient), "final_window": float(study.final_window)}
    # the swept-path analysis (~0.3 s a run, docs/swept_path.md) for the studies that report a
    # swept.* or site.* metric or whose runs have a site; the others keep their run ids
    wants_swept = any(str(m).split(".")[0] in ("swept", "site") for m in study.metrics)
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
        swept = wants_swept or (isinstance(canonical, dict) and "site" in canonical)
        hashed = {**options, "swept": True} if swept else options
        run_id = hashlib.sha256(
            canonical_json({"scenario": canonical, "metrics": hashed}).encode()
        ).hexdigest()[:16]
        inputs = {name: cell for name, cell, _ in items}
        specs.append(RunSpec(index, run_id, canonical, inputs, {**options, "swept": swept}))
    return specs

