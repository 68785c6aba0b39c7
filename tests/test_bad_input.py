"""Bad input everywhere a user can reach is refused with the documented error, never a crash.

Property-based (Hypothesis) tests that throw malformed values at every layer -- vehicle
parameters, paths, the reference planner, controller / fault / disturbance / scenario settings
and the ``trailersim paper`` command line -- and check:

- **invalid -> refused**: the documented type (:class:`~trailersim.errors.ParameterError`,
  :class:`~trailersim.errors.PathError` or :class:`~trailersim.errors.SettingsError`, all
  :class:`ValueError`), with a message naming the field and the value;
- **valid -> accepted** (so that the refusals are not vacuous), normalised to floats;
- **anything -> accepted or refused**: for values that may or may not be in range (1e308,
  1e-300, random objects) no other exception escapes; the same tests also draw known-valid
  values, which must be accepted (a layer that refused everything would fail them).
  ``RuntimeWarning`` is an error in this module, so numpy overflow inside validation counts as
  a crash too;
- **numerical trouble mid-run** ends the run with ``status != "ok"`` and finite partial data;
- the CLI exits with status 2 and one or two lines of error, no traceback;
- a scenario file (TOML) with any value replaced by a random one, or random bytes, is refused
  with :class:`~trailersim.errors.ScenarioFileError` or read, never a crash.

Everything is derandomised (``derandomize=True``, no example database) so that CI is
deterministic. Values that once escaped as another exception are pinned in ``REGRESSIONS``.
The command line as a whole is fuzzed in ``tests/test_fuzz_cli.py``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import string
import types
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import trailersim
from _helpers import leaf_paths
from trailersim import paths
from trailersim._validate import MAX_ENTRIES
from trailersim.cli import main
from trailersim.control.qp import solver_choices
from trailersim.errors import ParameterError, PathError, SettingsError, TrailersimError
from trailersim.model.params import VehicleParams
from trailersim.sim import disturbance as dist
from trailersim.sim.faults import Faults

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def fast(n: int = 40):
    """Deterministic Hypothesis settings with ``n`` examples."""
    return settings(derandomize=True, max_examples=n, deadline=None, database=None)


# --------------------------------------------------------------------------------------------
# value strategies

NAN_INF = st.sampled_from(
    [math.nan, math.inf, -math.inf, np.float64("nan"), np.float32("inf"), -np.float64("inf")]
)
HUGE_INT = st.sampled_from([10**400, -(10**400)])
NOT_A_NUMBER = st.one_of(
    st.none(),
    st.booleans(),
    st.sampled_from([np.bool_(True), np.bool_(False)]),
    st.text(max_size=6),
    st.sampled_from(["1.5", "nan", "inf", "0", "1e3"]),
    st.binary(max_size=3),
    st.complex_numbers(max_magnitude=10, allow_nan=False, allow_infinity=False),
    st.lists(st.floats(-10, 10), max_size=4),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.builds(object),
    st.sampled_from([np.array([1.0, 2.0]), np.zeros((2, 2)), np.array(1.0), np.array([])]),
)
#: invalid for any real-number field
BAD_REAL = st.one_of(NOT_A_NUMBER, NAN_INF, HUGE_INT)
BAD_POSITIVE = st.one_of(BAD_REAL, st.floats(max_value=0.0), st.integers(max_value=0))
BAD_NONNEG = st.one_of(BAD_REAL, st.floats(max_value=-1e-300), st.integers(max_value=-1))

#: valid numbers, of the types a user might pass
POSITIVE = st.one_of(
    st.floats(1e-3, 1e3),
    st.integers(1, 1000),
    st.floats(1e-3, 1e3).map(np.float64),
    st.integers(1, 1000).map(np.int64),
)
NONNEG = st.one_of(st.just(0), st.just(0.0), POSITIVE)
REAL = st.one_of(
    st.floats(-1e3, 1e3), st.integers(-1000, 1000), st.floats(-1e3, 1e3).map(np.float64)
)
#: numbers that may or may not be in range: the code must refuse or accept, not crash
EXTREME = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 1e-300, -1e-300, 5e-324, 1e154, 1e200, 2**63, 2**64 + 1]),
    st.integers(),
)
ANYTHING = st.one_of(EXTREME, NOT_A_NUMBER, HUGE_INT)

BAD_BOOL = st.one_of(
    st.none(),
    st.integers(0, 1),
    st.floats(0, 1),
    st.sampled_from(["yes", "no", "true", "False", "", [True], (False,)]),
)


def bad_vector(n: int, per_entry: bool = False) -> st.SearchStrategy:
    """Not one-or-n finite real numbers. ``per_entry``: a per-coordinate setting, which also
    takes n to MAX_ENTRIES numbers (one per coordinate of a train, docs/model.md §13.6)."""
    finite = st.floats(-10, 10)
    if per_entry:
        wrong = st.one_of(
            st.lists(finite, min_size=2, max_size=n - 1) if n > 2 else st.nothing(),
            st.lists(finite, min_size=MAX_ENTRIES + 1, max_size=MAX_ENTRIES + 3))
        too_long = (MAX_ENTRIES + 1,)
    else:
        wrong = st.lists(finite, min_size=2, max_size=6).filter(lambda v: len(v) not in (1, n))
        too_long = (n + 1,)
    return st.one_of(
        st.none(),
        st.text(max_size=4),
        st.sampled_from(["1", "1.5", b"12"]),
        st.booleans(),
        NAN_INF,
        HUGE_INT,
        st.complex_numbers(max_magnitude=5, allow_nan=False, allow_infinity=False),
        st.builds(object),
        st.dictionaries(st.text(max_size=2), finite, min_size=1, max_size=3),
        # wrong length
        wrong,
        st.just([]),
        # a bad entry among good ones
        st.lists(finite, min_size=n, max_size=n).flatmap(
            lambda v: st.tuples(
                st.integers(0, n - 1),
                st.sampled_from([math.nan, math.inf, True, "x", None, 1j, 10**400, [1.0]]),
            ).map(lambda iv: [*v[: iv[0]], iv[1], *v[iv[0] + 1 :]])
        ),
        # nested / 2-D
        st.lists(st.lists(finite, min_size=n, max_size=n), min_size=2, max_size=3),
        hnp.arrays(np.float64, st.sampled_from([(n, 2), (2, n), (1, n, 1), too_long])),
        st.sampled_from([np.array(["a"] * n), np.ones(n, dtype=complex), np.ones(n, dtype=bool)]),
    )


def vector(n: int, elements: st.SearchStrategy) -> st.SearchStrategy:
    """One or n valid numbers, as a number, list, tuple or array."""
    return st.one_of(
        elements,
        st.lists(elements, min_size=n, max_size=n),
        st.lists(elements, min_size=n, max_size=n).map(tuple),
        st.lists(elements, min_size=n, max_size=n).map(lambda v: np.array(v, dtype=float)),
    )


# --------------------------------------------------------------------------------------------
# assertions


def _mentions(message: str, value: object) -> bool:
    """True if ``message`` shows ``value`` (its repr or str, or a normalised form)."""
    candidates = {repr(value), str(value)}
    if len(repr(value)) > 40:  # long values may be shown shortened ("1000000...")
        candidates.add(repr(value)[:30])
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        with contextlib.suppress(OverflowError):
            candidates |= {repr(float(value)), f"{float(value):g}"}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (complex -> float)
            arr = np.asarray(value, dtype=float)
        candidates |= {str(arr.shape), repr(tuple(arr.reshape(-1).tolist()))}
        candidates |= {repr(float(x)) for x in arr.reshape(-1) if math.isfinite(x)}
    except (TypeError, ValueError, OverflowError):
        pass
    if isinstance(value, np.ndarray):
        candidates.add(str(value.shape))
    if isinstance(value, (list, tuple)):
        candidates |= {repr(x) for x in value}
    return any(c and c in message for c in candidates)


def refused(exc_type, fn, names, value: object, *, value_shown: bool = True) -> str:
    """``fn()`` raises ``exc_type`` (a ValueError) whose message contains ``names`` (a string or
    a tuple of strings: the owner and the field) and shows ``value``; returns the message."""
    with pytest.raises(exc_type) as info:
        fn()
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, TrailersimError)
    msg = str(err)
    for name in (names,) if isinstance(names, str) else names:
        assert name in msg, f"the message does not name {name!r}: {msg}"
    if value_shown:
        assert _mentions(msg, value), f"the message does not show {value!r}: {msg}"
    return msg


def accepted_or_refused(exc_type, fn, valid: bool = False):
    """``fn()`` either returns or raises ``exc_type``; nothing else (no TypeError, ...). With
    ``valid`` (the input is known to be valid) it must return: a never-crash test that refused
    everything would otherwise pass."""
    try:
        return fn()
    except exc_type as err:
        assert isinstance(err, ValueError) and str(err)
        assert not valid, f"a valid input was refused: {err}"
        return None


def anything_or(valid: st.SearchStrategy) -> st.SearchStrategy:
    """``(value, known_valid)``: ANYTHING (in range or not: must not crash), or a value drawn
    from ``valid`` (must be accepted)."""
    return st.one_of(ANYTHING.map(lambda v: (v, False)), valid.map(lambda v: (v, True)))


def field_and(table: dict, which: int) -> st.SearchStrategy:
    """(field, value) with the value drawn from ``table[field][which]``."""
    return st.sampled_from(sorted(table)).flatmap(lambda f: st.tuples(st.just(f), table[f][which]))


# --------------------------------------------------------------------------------------------
# 1. vehicle parameters

PAPER = VehicleParams.paper()
STRICT = ("b", "d", "r", "m1", "m2", "J1", "J2")
ZERO_OK = ("a", "l", "m3", "m4", "Iw", "Itw")
#: field -> (invalid values, valid values for .replace on the paper's vehicle)
VP_FIELDS = {f: (BAD_POSITIVE, POSITIVE) for f in STRICT} | {
    f: (BAD_NONNEG, NONNEG) for f in ZERO_OK
}
VP_FIELDS["a"] = (st.one_of(BAD_NONNEG, st.floats(0.4, 1e3)), st.floats(0.0, 0.39))
VP_FIELDS["d"] = (BAD_POSITIVE, st.floats(1e-3, 1e3))  # a = 0: any d > 0


@st.composite
def valid_params(draw) -> dict:
    fields = {f: draw(st.floats(1e-3, 1e3)) for f in STRICT}
    fields |= {f: draw(st.one_of(st.just(0.0), st.floats(1e-3, 1e3))) for f in ZERO_OK}
    fields["a"] = draw(st.floats(0.0, 0.99)) * fields["d"]
    return fields


@fast(80)
@given(field_and(VP_FIELDS, 0))
def test_params_replace_refuses_invalid(fv):
    field, value = fv
    refused(
        ParameterError, lambda: PAPER.replace(**{field: value}), f"VehicleParams.{field}", value
    )


@fast(60)
@given(field_and(VP_FIELDS, 1))
def test_params_replace_accepts_valid(fv):
    field, value = fv
    p = PAPER.replace(**{field: value})
    assert type(getattr(p, field)) is float and getattr(p, field) == float(value)


@fast(40)
@given(valid_params(), st.sampled_from(sorted(VP_FIELDS)), st.data())
def test_params_constructor_and_from_dict(fields, bad_field, data):
    p = VehicleParams(**fields)
    assert VehicleParams.from_dict(p.to_dict()) == p
    value = data.draw(VP_FIELDS[bad_field][0] if bad_field != "a" else BAD_NONNEG)
    broken = {**fields, bad_field: value}
    name = f"VehicleParams.{bad_field}"
    refused(ParameterError, lambda: VehicleParams(**broken), name, value)
    refused(ParameterError, lambda: VehicleParams.from_dict(broken), name, value)


@fast(40)
@given(st.text(min_size=1, max_size=8).filter(lambda k: k not in VP_FIELDS), REAL)
def test_params_unknown_field_is_named(key, value):
    refused(
        ParameterError, lambda: PAPER.replace(**{key: value}), repr(key), value, value_shown=False
    )
    mapping = {**PAPER.to_dict(), key: value}
    refused(
        ParameterError,
        lambda: VehicleParams.from_dict(mapping),
        repr(key),
        value,
        value_shown=False,
    )


@fast(30)
@given(st.sets(st.sampled_from(sorted(VP_FIELDS)), min_size=1, max_size=5))
def test_params_from_dict_names_missing_fields(missing):
    partial = {k: v for k, v in PAPER.to_dict().items() if k not in missing}
    msg = refused(
        ParameterError, lambda: VehicleParams.from_dict(partial), "missing", None, value_shown=False
    )
    assert all(f in msg for f in missing)


@fast(30)
@given(st.one_of(st.none(), st.text(max_size=4), st.lists(st.integers(), max_size=3), REAL))
def test_params_from_dict_refuses_non_mappings(value):
    refused(
        ParameterError,
        lambda: VehicleParams.from_dict(value),
        "from_dict",
        value,
        value_shown=False,
    )


@fast(80)
@given(st.sampled_from(sorted(VP_FIELDS)).flatmap(
    lambda f: st.tuples(st.just(f), anything_or(VP_FIELDS[f][1]))))
def test_params_never_crash(fv):
    field, (value, valid) = fv
    p = accepted_or_refused(ParameterError, lambda: PAPER.replace(**{field: value}), valid)
    if p is not None:  # accepted: the derived quantities are finite
        assert all(math.isfinite(x) for x in (p.m0, p.A, p.I_phi, p.I_theta))


# --------------------------------------------------------------------------------------------
# 2. paths

BAD_POINT = st.one_of(
    st.none(),
    st.text(max_size=3),
    st.booleans(),
    REAL,
    NAN_INF,
    st.lists(st.floats(-10, 10), min_size=0, max_size=5).filter(lambda v: len(v) != 2),
    st.tuples(st.sampled_from([math.nan, math.inf, True, "1", None, 1j, 10**400]), REAL),
    st.tuples(REAL, st.sampled_from([math.nan, -math.inf, False, "0", [0.0]])),
    st.just([[0.0, 0.0]]),
    st.sampled_from([np.zeros(3), np.zeros((1, 2)), np.array([True, False]), {"x": 0, "y": 0}]),
)
POINT = st.one_of(
    st.tuples(REAL, REAL),
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2),
    hnp.arrays(np.float64, (2,), elements=st.floats(-1e3, 1e3)),
)

#: class -> (required arguments, {field: (invalid, valid)})
PATHS = {
    paths.Lotus: (
        {},
        {
            "scale": (BAD_POSITIVE, POSITIVE),
            "base": (BAD_REAL, REAL),
            "petal_rate": (BAD_REAL, REAL),
            "turn_rate": (BAD_REAL, REAL),
            "duration": (BAD_POSITIVE, POSITIVE),
        },
    ),
    paths.Circle: (
        {"radius": 1.0, "speed": 0.1},
        {
            "radius": (BAD_POSITIVE, POSITIVE),
            "speed": (BAD_POSITIVE, POSITIVE),
            "center": (BAD_POINT, POINT),
            "phase": (BAD_REAL, REAL),
            "clockwise": (BAD_BOOL, st.one_of(st.booleans(), st.sampled_from([np.bool_(True)]))),
        },
    ),
    paths.StraightLine: (
        {"speed": 0.1},
        {
            "speed": (BAD_POSITIVE, POSITIVE),
            "heading": (BAD_REAL, REAL),
            "start": (BAD_POINT, POINT),
        },
    ),
    paths.FigureEight: (
        {"size": 2.0, "period": 30.0},
        {
            "size": (BAD_POSITIVE, POSITIVE),
            "period": (BAD_POSITIVE, POSITIVE),
            "center": (BAD_POINT, POINT),
        },
    ),
    paths.LaneChange: (
        {"speed": 0.2, "offset": 0.5, "length": 2.0},
        {
            "speed": (BAD_POSITIVE, POSITIVE),
            "offset": (BAD_REAL, REAL),
            "length": (BAD_POSITIVE, POSITIVE),
            "start_x": (BAD_NONNEG, NONNEG),
        },
    ),
    paths.Waypoints: (
        {"points": [[0.0, 0.0], [1.0, 0.2], [2.0, -0.1]], "speed": 0.2},
        {
            "speed": (BAD_POSITIVE, POSITIVE),
            "degree": (
                st.one_of(
                    BAD_REAL,
                    st.integers(-3, 12).filter(lambda k: k not in (5, 7)),
                    st.sampled_from([6.0, np.array([5, 7])]),
                ),
                st.sampled_from([5, 7, 5.0, np.int64(7)]),
            ),
        },
    ),
    paths.Route: (
        # no stop (the planners of today refuse v = 0), corners at radius >= 0.5 m > d/2
        {"points": [[0.0, 0.0], [2.0, 0.0], [3.0, 1.0]], "speed": 0.2, "min_radius": 0.5,
         "stop_at_ends": False},
        {
            "speed": (BAD_POSITIVE, POSITIVE),
            "accel_limit": (BAD_POSITIVE, POSITIVE),
            "transition_length": (BAD_NONNEG, st.one_of(st.just(0.0), st.floats(1e-6, 0.5))),
        },
    ),
}
PATH_CASES = st.sampled_from([(cls, f) for cls, (_, table) in PATHS.items() for f in sorted(table)])


@fast(120)
@given(PATH_CASES, st.data())
def test_paths_refuse_invalid(case, data):
    cls, field = case
    required, table = PATHS[cls]
    value = data.draw(table[field][0], label=f"{cls.__name__}.{field}")
    refused(PathError, lambda: cls(**{**required, field: value}), f"{cls.__name__}.{field}", value)


@fast(80)
@given(PATH_CASES, st.data())
def test_paths_accept_valid(case, data):
    cls, field = case
    required, table = PATHS[cls]
    value = data.draw(table[field][1], label=f"{cls.__name__}.{field}")
    path = cls(**{**required, field: value})
    stored = getattr(path, field)
    if field in ("center", "start"):
        assert stored == (float(value[0]), float(value[1]))
    elif field == "clockwise":
        assert stored is bool(value)
    else:
        assert stored == float(value) and type(stored) in (float, int)
    assert path.evaluate(np.array([0.0, 0.5])).shape == (2, 5, 2)


@fast(80)
@given(PATH_CASES.flatmap(
    lambda c: st.tuples(st.just(c), anything_or(PATHS[c[0]][1][c[1]][1]))))
def test_paths_never_crash(case_value):
    (cls, field), (value, valid) = case_value
    required, _ = PATHS[cls]
    accepted_or_refused(PathError, lambda: cls(**{**required, field: value}), valid)


@st.composite
def gentle_points(draw, n_min: int = 2, n_max: int = 8) -> np.ndarray:
    """Points a quintic spline passes through without stopping: x steps of 0.5..2 m, slopes
    of at most 1/2."""
    n = draw(st.integers(n_min, n_max))
    dx = np.array(draw(st.lists(st.floats(0.5, 2.0), min_size=n - 1, max_size=n - 1)))
    slope = np.array(draw(st.lists(st.floats(-0.5, 0.5), min_size=n - 1, max_size=n - 1)))
    origin = np.array(draw(st.tuples(st.floats(-100, 100), st.floats(-100, 100))))
    steps = np.column_stack([dx, slope * dx])
    return origin + np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])


@fast(25)
@given(gentle_points(), st.floats(0.05, 2.0), st.sampled_from([5, 7]))
def test_waypoints_accept_valid_points_and_pass_through_them(points, speed, degree):
    wp = paths.Waypoints(points, speed, degree=degree)
    assert wp.points.shape == points.shape and not wp.points.flags.writeable
    np.testing.assert_allclose(wp.position(wp.waypoint_times), points, atol=1e-9)


@fast(60)
@given(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=0, max_dims=3, max_side=4),
        elements=st.floats(-10, 10),
    ).filter(lambda a: not (a.ndim == 2 and a.shape[1] == 2))
)
def test_waypoints_refuse_wrong_shapes(points):
    msg = refused(PathError, lambda: paths.Waypoints(points, 0.2), "Waypoints.points", points)
    assert "(N, 2)" in msg


@fast(20)
@given(st.integers(0, 1), st.sampled_from([list, np.array]))
def test_waypoints_refuse_too_few_points(n, kind):
    points = kind([[0.0, 0.0]] * n) if n else kind(np.zeros((0, 2)))
    refused(PathError, lambda: paths.Waypoints(points, 0.2), "Waypoints.points", n)


@fast(40)
@given(gentle_points(n_min=3), st.data())
def test_waypoints_refuse_non_finite_points_naming_the_index(points, data):
    i = data.draw(st.integers(0, len(points) - 1), label="index")
    points = points.copy()
    points[i, data.draw(st.integers(0, 1))] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    refused(
        PathError, lambda: paths.Waypoints(points, 0.2), f"points[{i}]", None, value_shown=False
    )


@fast(40)
@given(gentle_points(n_min=3), st.data())
def test_waypoints_refuse_repeated_points_naming_both(points, data):
    i = data.draw(st.integers(0, len(points) - 2), label="index")
    points = points.copy()
    points[i + 1] = points[i]
    msg = refused(
        PathError, lambda: paths.Waypoints(points, 0.2), f"points[{i}]", None, value_shown=False
    )
    assert f"points[{i + 1}]" in msg


@fast(40)
@given(gentle_points(n_min=2, n_max=4), st.data())
def test_waypoints_refuse_malformed_entries(points, data):
    rows = points.tolist()
    i, j = data.draw(st.integers(0, len(rows) - 1)), data.draw(st.integers(0, 1))
    rows[i][j] = data.draw(
        st.sampled_from([None, "1.0", "x", True, np.bool_(False), 1j, [1.0, 2.0], 10**400, {}])
    )
    refused(
        PathError, lambda: paths.Waypoints(rows, 0.2), "Waypoints.points", None, value_shown=False
    )


@fast(30)
@given(gentle_points(n_min=2, n_max=4), st.floats(1e9, 1e308).map(lambda x: x * 1.0001), st.data())
def test_waypoints_refuse_coordinates_out_of_range(points, big, data):
    i = data.draw(st.integers(0, len(points) - 1))
    points = points.copy()
    points[i, data.draw(st.integers(0, 1))] = data.draw(st.sampled_from([big, -big]))
    refused(
        PathError, lambda: paths.Waypoints(points, 0.2), f"points[{i}]", None, value_shown=False
    )


# --------------------------------------------------------------------------------------------
# 3. the reference planner

D = PAPER.d  # 0.4 m


@fast(40)
@given(
    st.one_of(
        st.text(max_size=8),
        st.sampled_from(["Paper", "EXACT", " paper", "eq14"]),
        NOT_A_NUMBER,
        REAL,
    ).filter(lambda p: not (isinstance(p, str) and p in ("paper", "exact")))
)
def test_reference_refuses_bad_planner(planner):
    refused(
        SettingsError,
        lambda: trailersim.ReferenceTrajectory(paths.Lotus(), PAPER, planner=planner),
        "planner",
        planner,
    )


@fast(40)
@given(st.one_of(BAD_POSITIVE.filter(lambda v: v is not None), st.floats(4.1e4, 1e308)))
def test_reference_refuses_bad_duration(duration):
    # (beyond 4e4 s the 0.01 s grid would exceed its 4e6 points: refused before allocating)
    refused(
        PathError,
        lambda: trailersim.ReferenceTrajectory(paths.Lotus(), PAPER, duration=duration),
        "duration",
        duration,
    )


@fast(30)
@given(BAD_POSITIVE)
def test_reference_refuses_bad_grid_step(step):
    refused(
        SettingsError,
        lambda: trailersim.ReferenceTrajectory(paths.Lotus(), PAPER, grid_step=step),
        "grid_step",
        step,
    )


@fast(30)
@given(BAD_POSITIVE)
def test_reference_refuses_bad_d(d):
    params = types.SimpleNamespace(d=d)
    refused(
        ParameterError, lambda: trailersim.ReferenceTrajectory(paths.Lotus(), params), "params.d", d
    )
    refused(
        ParameterError,
        lambda: trailersim.ReferenceTrajectory(paths.Lotus(), object()),
        "params.d",
        None,
    )


@fast(25)
@given(st.floats(0.01, 0.99 * D / 2), st.floats(0.05, 1.0), st.sampled_from(["paper", "exact"]))
def test_reference_refuses_circles_tighter_than_half_d(radius, speed, planner):
    """Turning radius below d/2: no trailer reference exists (eq. 14); the error says when and
    where."""
    circle = paths.Circle(radius=radius, speed=speed)
    msg = refused(
        PathError,
        lambda: trailersim.ReferenceTrajectory(circle, PAPER, planner=planner),
        "t=",
        None,
        value_shown=False,
    )
    assert "x=" in msg and "y=" in msg and f"{D / 2:g}" in msg


@fast(15)
@given(st.floats(0.6 * D, 5.0), st.floats(0.05, 1.0))
def test_reference_accepts_circles_wider_than_half_d(radius, speed):
    ref = trailersim.ReferenceTrajectory(paths.Circle(radius=radius, speed=speed), PAPER)
    r = ref.at(0.3 * ref.duration)
    assert math.isclose(r.phi - r.theta, math.asin(D / (2 * radius)), abs_tol=1e-9)  # eq. 14


MAGNITUDES = st.one_of(
    st.sampled_from([1e308, -1e308, 1e-300, -1e-300, 5e-324, 1e154, 1e200, 1e-100, 2**64]),
    st.floats(1e30, 1e308),
    st.floats(-1e308, -1e30),
)


def _default_value(case):
    """The value of ``field`` on the path built from its required arguments (a path both
    planners follow)."""
    cls, field = case
    return getattr(cls(**PATHS[cls][0]), field)


@fast(40)
@given(PATH_CASES.flatmap(lambda c: st.tuples(st.just(c), st.one_of(
    MAGNITUDES.map(lambda v: (v, False)), st.just((_default_value(c), True))))),
    st.sampled_from(["paper", "exact"]))
def test_reference_of_extreme_paths_never_crashes(case_value, planner):
    """Paths with huge speeds, rates or sizes are accepted by the path, then refused (or
    followed) by the planner -- never an OverflowError, MemoryError or RuntimeWarning; the
    default value of the same field is planned."""
    (cls, field), (value, valid) = case_value
    required, _ = PATHS[cls]
    path = accepted_or_refused(PathError, lambda: cls(**{**required, field: value}), valid)
    assume(path is not None)
    duration = None if path.duration is not None and path.duration < 200 else 10.0
    accepted_or_refused(
        TrailersimError,
        lambda: trailersim.ReferenceTrajectory(path, PAPER, planner=planner, duration=duration),
        valid,
    )


# --------------------------------------------------------------------------------------------
# 4. settings: MPC, SMC, faults, disturbances, scenario

BAD_INT = st.one_of(
    NOT_A_NUMBER,
    NAN_INF,
    st.integers(max_value=0),
    st.floats(-5, 50),
    st.sampled_from([10**400, 2**40, np.float64(3.0)]),
)
MPC_FIELDS = {
    "Np": (st.one_of(BAD_INT, st.integers(10_001, 10**30)), st.integers(5, 40)),
    "Nc": (st.one_of(BAD_INT, st.integers(16, 10**30)), st.integers(1, 15)),
    "max_iterations": (
        st.one_of(BAD_INT, st.integers(2**31, 2**80)),
        st.one_of(st.integers(1, 2**31 - 1), st.integers(1, 10**6).map(np.int64)),
    ),
    "T": (BAD_POSITIVE, POSITIVE),
    "rho": (BAD_POSITIVE, POSITIVE),
    "Q": (st.one_of(bad_vector(4, per_entry=True), st.floats(-1e3, -1e-3)), vector(4, NONNEG)),
    "R": (st.one_of(bad_vector(3, per_entry=True), st.floats(-1e3, 0.0)), vector(3, POSITIVE)),
    "ubar_min": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(1e-3, 0.99)),
        vector(3, st.floats(-10, 0)).map(lambda v: -np.abs(v) - 0.5),
    ),
    "ubar_max": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(-10, -1e-3)),
        vector(3, st.floats(0, 10)).map(lambda v: np.abs(v) + 0.5),
    ),
    "dubar_min": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(1e-3, 0.49)),
        vector(3, st.floats(0.1, 10)).map(lambda v: -np.abs(v)),
    ),
    "dubar_max": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(-10, -1e-3)),
        vector(3, st.floats(0.1, 10)).map(np.abs),
    ),
    "soft_ubar_bounds": (BAD_BOOL, st.booleans()),
    "hitch_angle_limit": (
        st.one_of(BAD_POSITIVE.filter(lambda v: v is not None), st.floats(math.pi, 1e3)),
        st.one_of(st.none(), st.floats(1e-3, 3.14)),
    ),
    "solver": (
        st.one_of(
            st.text(max_size=8).filter(lambda s: s not in solver_choices()),
            NOT_A_NUMBER,
            st.sampled_from([["daqp"], np.array(["daqp", "x"])]),
        ),
        st.sampled_from(["daqp", "quadprog"]),
    ),
}
SMC_FIELDS = {
    "surface_gain": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(-1e3, -1e-3)), vector(3, NONNEG)
    ),
    "switching_gain": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(-1e3, -1e-3)), vector(3, NONNEG)
    ),
    "reaching_gain": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(-1e3, -1e-3)), vector(3, NONNEG)
    ),
    "known_disturbance": (BAD_BOOL, st.booleans()),
    "ucdot": (
        st.one_of(
            st.text(max_size=8).filter(lambda s: s not in ("exact", "reference", "none")),
            NOT_A_NUMBER,
            st.just(np.array(["exact", "none"])),
        ),
        st.sampled_from(["exact", "reference", "none"]),
    ),
}
FAULT_FIELDS = {
    "model_mass_scale": (BAD_POSITIVE, POSITIVE),
    "q_noise_std": (
        st.one_of(bad_vector(4, per_entry=True), st.floats(-1e3, -1e-3)), vector(4, NONNEG)
    ),
    "u_noise_std": (
        st.one_of(bad_vector(3, per_entry=True), st.floats(-1e3, -1e-3)), vector(3, NONNEG)
    ),
    "measurement_delay": (st.one_of(BAD_NONNEG, st.floats(10.001, 1e308)), st.floats(0, 10)),
    "torque_limit": (
        st.one_of(bad_vector(3, per_entry=True).filter(lambda v: v is not None), st.floats(-1, 0)),
        st.one_of(st.none(), vector(3, POSITIVE)),
    ),
    "torque_rate_limit": (
        st.one_of(bad_vector(3, per_entry=True).filter(lambda v: v is not None), st.floats(-1, 0)),
        st.one_of(st.none(), vector(3, POSITIVE)),
    ),
    "limits_known": (BAD_BOOL, st.booleans()),
    "qp_failures": (
        st.one_of(
            st.text(min_size=1, max_size=4),
            REAL,
            st.none(),
            st.builds(object),
            st.lists(
                st.sampled_from([-1, 1.5, math.nan, math.inf, True, "3", None, 1j, [2]]),
                min_size=1,
                max_size=3,
            ),
            st.just({"a": 1}),
        ),
        st.one_of(
            st.lists(st.integers(0, 10**6), max_size=5),
            st.lists(st.integers(0, 100), max_size=5).map(tuple),
            st.lists(st.integers(0, 100), max_size=5).map(np.array),
        ),
    ),
    "qp_failure_rate": (st.one_of(BAD_NONNEG, st.floats(1.0, 1e308)), st.floats(0, 0.999)),
}


def _draw_check(settings_cls, table, exc, which):
    @given(field_and(table, which))
    def check(fv):
        field, value = fv
        make = lambda: settings_cls(**{field: value})  # noqa: E731
        if which == 0:
            refused(exc, make, (settings_cls.__name__, field), value)
        else:
            obj = make()
            stored = getattr(obj, field)
            if isinstance(stored, tuple):
                kind = int if field == "qp_failures" else float
                assert all(type(x) is kind for x in stored)

    return check


test_mpc_settings_refuse_invalid = fast(120)(
    _draw_check(trailersim.MPCSettings, MPC_FIELDS, SettingsError, 0)
)
test_mpc_settings_accept_valid = fast(60)(
    _draw_check(trailersim.MPCSettings, MPC_FIELDS, SettingsError, 1)
)
test_smc_settings_refuse_invalid = fast(60)(
    _draw_check(trailersim.SMCSettings, SMC_FIELDS, SettingsError, 0)
)
test_smc_settings_accept_valid = fast(30)(
    _draw_check(trailersim.SMCSettings, SMC_FIELDS, SettingsError, 1)
)
test_faults_refuse_invalid = fast(100)(_draw_check(Faults, FAULT_FIELDS, SettingsError, 0))
test_faults_accept_valid = fast(50)(_draw_check(Faults, FAULT_FIELDS, SettingsError, 1))


@fast(40)
@given(
    st.sampled_from([trailersim.MPCSettings(), trailersim.SMCSettings(), Faults()]),
    st.text(min_size=1, max_size=8),
    REAL,
)
def test_settings_replace_names_unknown_fields(obj, key, value):
    assume(key not in {f.name for f in dataclasses.fields(obj)})
    refused(SettingsError, lambda: obj.replace(**{key: value}), repr(key), value, value_shown=False)


A_DISTURBANCE = st.sampled_from([dist.Constant(0.1), dist.NoDisturbance(), dist.PaperDisturbance()])
BAD_SEED = st.one_of(
    st.booleans(),
    st.text(max_size=3),
    st.floats(allow_nan=True),
    st.integers(max_value=-1),
    st.sampled_from([[1, 2], 1j, {}, np.array([1.0]), np.float64(3.0)]),
)
#: class -> {field: (invalid, valid)}
DISTURBANCES = {
    dist.PaperDisturbance: {
        "seed": (BAD_SEED, st.one_of(st.none(), st.integers(0, 2**64), st.just(np.int64(3)))),
        "hold": (BAD_POSITIVE, POSITIVE),
        "start": (st.one_of(BAD_REAL, st.floats(40.0, 1e3)), st.floats(-1e3, 39.9)),
        "end": (st.one_of(BAD_REAL, st.floats(-1e3, 30.0)), st.floats(30.1, 1e3)),
    },
    dist.Constant: {"value": (bad_vector(3), vector(3, REAL))},
    dist.Step: {"value": (bad_vector(3), vector(3, REAL)), "time": (BAD_REAL, REAL)},
    dist.Ramp: {"slope": (bad_vector(3), vector(3, REAL)), "start": (BAD_REAL, REAL)},
    dist.Sinusoid: {
        "amplitude": (bad_vector(3), vector(3, REAL)),
        "offset": (bad_vector(3), vector(3, REAL)),
        "omega": (BAD_REAL, REAL),
        "phase": (BAD_REAL, REAL),
    },
    dist.UniformNoise: {
        "low": (st.one_of(bad_vector(3), st.floats(1e-3, 1e3)), vector(3, st.floats(-10, 0))),
        "high": (st.one_of(bad_vector(3), st.floats(-1e3, -1e-3)), vector(3, st.floats(0, 10))),
        "hold": (BAD_POSITIVE, POSITIVE),
        "seed": (BAD_SEED, st.one_of(st.none(), st.integers(0, 2**64))),
    },
    dist.Window: {
        "inner": (
            st.one_of(REAL, st.none(), st.text(max_size=3), st.just(dist.Constant)),
            A_DISTURBANCE,
        ),
        "start": (BAD_REAL, st.floats(-1e3, 1e3)),
        "end": (
            st.one_of(NOT_A_NUMBER, st.just(math.nan), st.just(-math.inf), st.floats(-1e3, 0.0)),
            st.one_of(st.floats(1e-3, 1e3), st.just(math.inf)),
        ),
    },
    dist.Sum: {
        "terms": (
            st.one_of(
                REAL,
                st.none(),
                st.just("ab"),
                st.lists(REAL, min_size=1, max_size=2),
                A_DISTURBANCE,
            ),
            st.lists(A_DISTURBANCE, max_size=3),
        ),
    },
    dist.Scaled: {
        "inner": (st.one_of(REAL, st.none(), st.text(max_size=3)), A_DISTURBANCE),
        "factor": (BAD_REAL, REAL),
    },
}
DIST_CASES = st.sampled_from([(c, f) for c, table in DISTURBANCES.items() for f in sorted(table)])


@fast(150)
@given(DIST_CASES, st.data())
def test_disturbances_refuse_invalid(case, data):
    cls, field = case
    value = data.draw(DISTURBANCES[cls][field][0], label=f"{cls.__name__}.{field}")
    refused(
        SettingsError,
        lambda: cls(**{field: value}),
        (cls.__name__, field),
        value,
        value_shown=not isinstance(value, dist.Disturbance),
    )


@fast(80)
@given(DIST_CASES, st.data())
def test_disturbances_accept_valid_and_sample(case, data):
    cls, field = case
    value = data.draw(DISTURBANCES[cls][field][1], label=f"{cls.__name__}.{field}")
    d = cls(**{field: value})
    tau = d.sample(np.linspace(0.0, 50.0, 7), seed=1)
    assert tau.shape == (7, 3) and np.all(np.isfinite(tau))


@fast(80)
@given(DIST_CASES.flatmap(
    lambda c: st.tuples(st.just(c), anything_or(DISTURBANCES[c[0]][c[1]][1]))))
def test_disturbances_never_crash(case_value):
    (cls, field), (value, valid) = case_value
    accepted_or_refused(SettingsError, lambda: cls(**{field: value}), valid)


# -- the scenario ----------------------------------------------------------------------------

SCENARIO = trailersim.Scenario.paper()
_NOT_SETTINGS = st.one_of(
    REAL,
    st.none(),
    st.text(max_size=3),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=1),
)
#: field -> (invalid, valid)
SCENARIO_FIELDS = {
    "vehicle": (
        st.one_of(
            st.text(max_size=8).filter(lambda s: s not in ("active", "passive")), NOT_A_NUMBER
        ),
        st.sampled_from(["active", "passive"]),
    ),
    "planner": (
        st.one_of(st.text(max_size=8).filter(lambda s: s not in ("paper", "exact")), NOT_A_NUMBER),
        st.sampled_from(["paper", "exact"]),
    ),
    "initial_velocity": (
        st.one_of(
            st.text(max_size=8).filter(lambda s: s not in ("reference", "rest")), NOT_A_NUMBER
        ),
        st.sampled_from(["reference", "rest"]),
    ),
    "params": (st.one_of(_NOT_SETTINGS, st.just(PAPER.to_dict())), st.just(PAPER.replace(m2=1.0))),
    "model_params": (
        _NOT_SETTINGS.filter(lambda v: v is not None),
        st.sampled_from([None, PAPER.replace(m1=2.0)]),
    ),
    "path": (_NOT_SETTINGS, st.just(paths.Circle(radius=2.0, speed=0.2))),
    # None: the controller's own (its kind's defaults), valid
    "mpc": (
        st.one_of(_NOT_SETTINGS.filter(lambda v: v is not None),
                  st.just(trailersim.SMCSettings())),
        st.one_of(st.just(trailersim.MPCSettings(Np=10)), st.none()),
    ),
    "smc": (
        st.one_of(_NOT_SETTINGS.filter(lambda v: v is not None),
                  st.just(trailersim.MPCSettings())),
        st.one_of(st.just(trailersim.SMCSettings(known_disturbance=True)), st.none()),
    ),
    "disturbance": (st.one_of(_NOT_SETTINGS, st.just(dist.Constant)), A_DISTURBANCE),
    "faults": (st.one_of(_NOT_SETTINGS, st.just(Faults)), st.just(Faults(measurement_delay=0.01))),
    # at least one plant step (1 ms), at most 2e7 plant steps (2e4 s at 1 ms)
    "duration": (
        st.one_of(BAD_POSITIVE, st.floats(1e-7, 0.000999), st.floats(2.001e4, 1e308)),
        st.one_of(st.floats(0.1, 1e4), st.integers(1, 10_000), st.just(np.float64(80.0))),
    ),
    "divergence_bound": (BAD_POSITIVE, POSITIVE),
    "plant_step": (
        st.one_of(BAD_POSITIVE, st.sampled_from([0.003, 0.07, 0.3, 1.0, 1e-300, 5e-324])),
        st.sampled_from([1e-3, 5e-4, 2e-3, 0.01, 0.05, 0.1]),
    ),
    "initial_error": (
        st.one_of(bad_vector(4), REAL, st.lists(REAL, min_size=1, max_size=1)),
        st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    ),
    "seed": (BAD_SEED, st.one_of(st.integers(0, 2**64), st.just(np.int64(7)))),
}


@fast(150)
@given(field_and(SCENARIO_FIELDS, 0))
def test_scenario_replace_refuses_invalid(fv):
    field, value = fv
    refused(SettingsError, lambda: SCENARIO.replace(**{field: value}), ("Scenario", field), value)


@fast(60)
@given(field_and(SCENARIO_FIELDS, 1))
def test_scenario_replace_accepts_valid(fv):
    field, value = fv
    sc = SCENARIO.replace(**{field: value})
    assert sc.replace() == sc
    if field in ("duration", "divergence_bound", "plant_step"):
        assert type(getattr(sc, field)) is float


@fast(40)
@given(st.text(min_size=1, max_size=10), ANYTHING)
def test_scenario_names_unknown_fields(key, value):
    assume(key not in SCENARIO_FIELDS)
    refused(
        SettingsError, lambda: SCENARIO.replace(**{key: value}), repr(key), value, value_shown=False
    )
    refused(
        SettingsError,
        lambda: trailersim.Scenario.paper(**{key: value}),
        repr(key),
        value,
        value_shown=False,
    )


@fast(60)
@given(st.sampled_from(sorted(SCENARIO_FIELDS)).flatmap(
    lambda f: st.tuples(st.just(f), anything_or(SCENARIO_FIELDS[f][1]))))
def test_scenario_never_crashes(fv):
    field, (value, valid) = fv
    assume(valid or not (field == "seed" and isinstance(value, int)))  # any int >= 0 is valid
    accepted_or_refused(SettingsError, lambda: SCENARIO.replace(**{field: value}), valid)


# -- scenario files (TOML): any key of a valid file replaced by a random TOML value ----------

TOML_VALUE = st.recursive(
    st.one_of(
        st.booleans(),
        st.integers(-(2**63), 2**63 - 1),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=6),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)


def _paper_file_dict() -> dict:
    from trailersim.files import scenario_to_dict

    return scenario_to_dict(trailersim.Scenario.paper())


FILE_KEYS = sorted(leaf_paths(_paper_file_dict()), key=repr)


def _at(data, key):
    for k in key:
        data = data[k]
    return data


@fast(80)
@given(st.sampled_from(FILE_KEYS).flatmap(lambda key: st.tuples(st.just(key), st.one_of(
    TOML_VALUE.map(lambda v: (v, False)), st.just((_at(_paper_file_dict(), key), True))))))
def test_scenario_file_values_are_refused_or_accepted_never_crash(key_value):
    """Any key replaced by a random TOML value: refused or read; replaced by its own value (a
    valid file): read, as the paper's scenario."""
    from trailersim.files import ScenarioFileError, scenario_from_dict

    key, (value, valid) = key_value
    data = _paper_file_dict()
    node = data
    for k in key[:-1]:
        node = node[k]
    node[key[-1]] = value
    sc = accepted_or_refused(ScenarioFileError, lambda: scenario_from_dict(data, "test.toml"),
                             valid)
    assert sc is None or isinstance(sc, trailersim.Scenario)
    if valid:
        assert sc == trailersim.Scenario.paper()


def _valid_files() -> list[bytes]:
    from trailersim.files import dumps_scenario

    return [b"", b"duration = 5.0\n", b'vehicle = "passive"\n[mpc]\nNp = 10\n',
            dumps_scenario(trailersim.Scenario.paper()).encode()]


@fast(40)
@given(st.one_of(st.binary(max_size=200).map(lambda b: (b, False)),
                 st.text(max_size=200).map(lambda t: (t.encode(), False)),
                 st.sampled_from(_valid_files()).map(lambda b: (b, True))))
def test_scenario_file_of_random_bytes_is_refused_or_accepted(tmp_path_factory, content_valid):
    from trailersim.files import ScenarioFileError, load_scenario

    content, valid = content_valid
    path = tmp_path_factory.mktemp("file") / "scenario.toml"
    path.write_bytes(content)
    sc = accepted_or_refused(ScenarioFileError, lambda: load_scenario(path), valid)
    assert not valid or isinstance(sc, trailersim.Scenario)


# --------------------------------------------------------------------------------------------
# 5. the command line


def invoke(args: list[str]):
    return CliRunner().invoke(main, args)


def assert_cli_error(result) -> str:
    """Exit status 2, no traceback, at most 3 non-empty lines (click's usage line included)."""
    out = result.output
    assert result.exit_code == 2, (result.exit_code, out, result.exception)
    assert isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in out
    lines = [line for line in out.splitlines() if line.strip()]
    assert 1 <= len(lines) <= 3, out
    return out


def _is_nonneg_int(text: str) -> bool:
    try:
        return int(text) >= 0
    except ValueError:
        return False


def _is_positive_float(text: str) -> bool:
    try:
        x = float(text)
    except ValueError:
        return False
    return x > 0  # includes inf (refused later, by the scenario)


OPTION_TEXT = st.text(
    alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
    max_size=12,
)


@fast(30)
@given(
    st.one_of(
        OPTION_TEXT,
        st.integers(max_value=-1).map(str),
        st.floats().map(repr),
        st.sampled_from(["1e3", "0x10", "3.0", "nan", "-0.5", "9" * 5000]),
    )
)
def test_cli_refuses_bad_seed(tmp_path_factory, seed):
    assume(not _is_nonneg_int(seed))
    out = tmp_path_factory.mktemp("seed")
    result = invoke(
        ["paper", "--out", str(out), "--no-figures", "--duration", "0.2", f"--seed={seed}"]
    )
    assert "--seed" in assert_cli_error(result)
    assert not any(out.iterdir())  # nothing written


@fast(30)
@given(
    st.one_of(
        OPTION_TEXT,
        st.floats(max_value=0.0).map(repr),
        st.sampled_from(
            ["0", "-0", "-1e308", "nan", "NaN", "inf", "-inf", "1e309", "1,5", "80s", ""]
        ),
    )
)
def test_cli_refuses_bad_duration(tmp_path_factory, duration):
    # a valid duration is excluded, also "1e9" (it would run): only bad text reaches here
    assume(not (_is_positive_float(duration) and math.isfinite(float(duration))))
    out = tmp_path_factory.mktemp("dur")
    result = invoke(["paper", "--out", str(out), "--no-figures", f"--duration={duration}"])
    msg = assert_cli_error(result)
    assert "duration" in msg
    assert not any(out.iterdir())


@fast(20)
@given(st.from_regex(r"\A--?[a-zA-Z][a-zA-Z0-9-]{0,12}\Z"))
def test_cli_refuses_unknown_options(tmp_path_factory, option):
    known = {
        "--out",
        "--seed",
        "--known-disturbance",
        "--duration",
        "--no-figures",
        "--force",
        "--help",
        "-h",
    }
    assume(option not in known and not option.startswith("-h"))
    out = tmp_path_factory.mktemp("opt")
    result = invoke(["paper", "--out", str(out), "--duration", "0.2", "--no-figures", option])
    assert_cli_error(result)


@fast(10)
@given(
    st.text(alphabet=string.ascii_letters + string.digits + "_-", min_size=1, max_size=12),
    st.binary(max_size=64),
)
def test_cli_refuses_a_foreign_folder_and_leaves_it_alone(tmp_path_factory, name, content):
    out = tmp_path_factory.mktemp("foreign")
    (out / name).write_bytes(content)
    result = invoke(["paper", "--out", str(out), "--duration", "0.2", "--no-figures"])
    assert "--force" in assert_cli_error(result)
    assert sorted(p.name for p in out.iterdir()) == [name]
    assert (out / name).read_bytes() == content


@fast(10)
@given(st.binary(max_size=64))
def test_cli_refuses_out_pointing_at_a_file(tmp_path_factory, content):
    target = tmp_path_factory.mktemp("file") / "results"
    target.write_bytes(content)
    result = invoke(["paper", "--out", str(target), "--duration", "0.2", "--no-figures"])
    assert "not a folder" in assert_cli_error(result)
    assert target.read_bytes() == content


@fast(8)
@given(st.sampled_from(["--duration", "--seed", "--out"]))
def test_cli_refuses_a_missing_value(tmp_path_factory, option):
    out = tmp_path_factory.mktemp("missing")
    assert_cli_error(invoke(["paper", "--no-figures", "--out", str(out), option]))


@fast(3)
@given(st.integers(0, 2**40), st.booleans())
def test_cli_valid_options_run(tmp_path_factory, seed, known):
    out = tmp_path_factory.mktemp("run") / "res"
    args = ["paper", "--out", str(out), "--duration", "0.2", "--no-figures", "--seed", str(seed)]
    result = invoke(args + (["--known-disturbance"] if known else []))
    assert result.exit_code == 0, (result.output, result.exception)
    assert (out / "metrics.json").is_file()


# --------------------------------------------------------------------------------------------
# 6. numerical trouble mid-run: a status, and the partial result kept


def _assert_partial(res, status: str, duration: float) -> None:
    assert res.status == status and not res.ok, (res.status, res.message)
    assert res.message and res.t[-1] < duration
    n = res.t.size
    assert n >= 1
    for name in (
        "q",
        "u",
        "q_ref",
        "u_ref",
        "qe",
        "uc",
        "ubar",
        "tau",
        "tau_d",
        "surface",
        "trailer",
        "trailer_ref",
    ):
        arr = getattr(res, name)
        assert arr.shape[0] == n, name
        assert np.all(np.isfinite(arr)), f"{name} has NaN/inf in the partial result"
    metrics = res.metrics()  # the partial result can still be measured
    assert metrics["status"] == status


def test_divergence_ends_the_run_with_status_diverged():
    res = trailersim.simulate(trailersim.Scenario.paper(duration=5, divergence_bound=0.3))
    _assert_partial(res, "diverged", 5.0)
    assert "divergence_bound" in res.message


def test_divergence_later_in_the_run_keeps_everything_before_it():
    sc = trailersim.Scenario.paper(
        duration=3.0,
        initial_error=(0, 0, 0, 0),
        disturbance=dist.Step(50.0, time=1.0),
        divergence_bound=0.3,
        jackknife_angle=math.pi,  # the push also folds the hitch: here the divergence is tested
    )
    res = trailersim.simulate(sc)
    _assert_partial(res, "diverged", 3.0)
    assert res.t[-1] > 1.0  # the first second (before the push) is kept


def test_nan_ends_the_run_with_status_nan():
    """NaN through the public API: a disturbance of 1e300 N m from t = 0.5 s overflows the
    state in one plant step."""
    sc = trailersim.Scenario.paper(
        duration=2.0, disturbance=dist.Step(1e300, time=0.5), divergence_bound=1e300
    )
    res = trailersim.simulate(sc)
    _assert_partial(res, "nan", 2.0)
    assert 0.45 < res.t[-1] <= 0.5


@fast(10)
@given(
    st.sampled_from(["surface_gain", "switching_gain", "reaching_gain"]),
    st.floats(1e250, 1e300),
    st.sampled_from(["active", "passive"]),
)
def test_absurd_smc_gains_end_the_run_not_the_program(gain, value, vehicle):
    sc = trailersim.Scenario.paper(
        vehicle=vehicle, duration=1.0, smc=trailersim.SMCSettings(**{gain: value})
    )
    res = trailersim.simulate(sc)
    assert res.status in ("nan", "diverged"), res.status
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.u))


def test_qp_failures_end_the_run_with_status_solver_failed():
    sc = trailersim.Scenario.paper(duration=3.0, faults=Faults(qp_failures=tuple(range(5, 40))))
    _assert_partial(trailersim.simulate(sc), "solver_failed", 3.0)


# --------------------------------------------------------------------------------------------
# regressions: values that once escaped as TypeError / ValueError / OverflowError


REGRESSIONS = {
    "params-b-1e308": lambda: PAPER.replace(b=1e308),  # b**2 overflowed (OverflowError)
    "params-m1-10**400": lambda: PAPER.replace(m1=10**400),
    "waypoints-1e308": lambda: paths.Waypoints([[0, 0], [1e308, 1e308]], 0.2),  # LinAlgError
    "waypoints-bool": lambda: paths.Waypoints([[0, 0], [True, False]], 0.2),  # was accepted
    "waypoints-degree-array": lambda: paths.Waypoints([[0, 0], [1, 0]], 0.2, degree=np.array([5])),
    "reference-planner-array": lambda: trailersim.ReferenceTrajectory(
        paths.Lotus(), PAPER, planner=np.array(["paper", "exact"])
    ),
    "reference-duration-1e308": lambda: trailersim.ReferenceTrajectory(
        paths.Lotus(), PAPER, duration=1e308
    ),
    "reference-duration-1e9": lambda: trailersim.ReferenceTrajectory(  # 745 GiB allocation
        paths.StraightLine(1.0), PAPER, duration=1e9
    ),
    "reference-circle-speed-1e308": lambda: trailersim.ReferenceTrajectory(
        paths.Circle(1.0, 1e308), PAPER
    ),
    "reference-lane-change-length-1e-300": lambda: trailersim.ReferenceTrajectory(
        paths.LaneChange(0.1, 1.0, 1e-300), PAPER
    ),
    "reference-exact-duration-5e-324": lambda: trailersim.ReferenceTrajectory(  # ZeroDivision
        paths.Lotus(), PAPER, planner="exact", duration=5e-324
    ),
    "mpc-Q-string": lambda: trailersim.MPCSettings(Q="abc"),
    "mpc-Q-bool": lambda: trailersim.MPCSettings(Q=True),  # was accepted as 1.0
    "mpc-soft-bounds-string": lambda: trailersim.MPCSettings(soft_ubar_bounds="no"),  # accepted
    "mpc-max-iterations-2**40": lambda: trailersim.MPCSettings(max_iterations=2**40),  # C int
    "mpc-Np-10**400": lambda: trailersim.MPCSettings(Np=10**400),
    "smc-ucdot-array": lambda: trailersim.SMCSettings(ucdot=np.array(["exact", "none"])),
    "faults-qp-failures-string": lambda: Faults(qp_failures="12"),  # was (1, 2)
    "faults-qp-failures-inf": lambda: Faults(qp_failures=[math.inf]),
    "faults-noise-complex": lambda: Faults(q_noise_std=1j),
    "disturbance-seed-string": lambda: dist.PaperDisturbance(seed="abc"),  # was accepted
    "disturbance-window-end-string": lambda: dist.Window(end="1.5"),
    "disturbance-sum-number": lambda: dist.Sum(terms=1.0),
    "scenario-vehicle-array": lambda: trailersim.Scenario.paper(vehicle=np.array(["active"] * 2)),
    "scenario-initial-error-bool": lambda: trailersim.Scenario.paper(initial_error=[True] * 4),
    "scenario-mpc-T-1e308": lambda: trailersim.Scenario.paper(mpc=trailersim.MPCSettings(T=1e308)),
    "scenario-duration-1e308": lambda: trailersim.Scenario.paper(duration=1e308),
}


@pytest.mark.parametrize("name", sorted(REGRESSIONS))
def test_regression_refused_with_the_documented_type(name):
    with pytest.raises(TrailersimError) as info:
        REGRESSIONS[name]()
    assert isinstance(info.value, ValueError) and str(info.value)


def test_reference_engine_reports_nan_like_the_fast_engine():
    sc = trailersim.Scenario.paper(duration=1.0, smc=trailersim.SMCSettings(reaching_gain=1e300))
    for engine in ("fast", "reference"):
        res = trailersim.simulate(sc, engine=engine)
        assert res.status == "nan" and np.all(np.isfinite(res.q)), engine


@pytest.mark.parametrize(
    "case",
    [
        "out-with-nul",
        "duration-1e308",
        "duration-below-one-plant-step",
        "out-below-a-file",
    ],
)
def test_cli_impossible_values_are_usage_errors(tmp_path, case):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    out, duration = {
        "out-with-nul": (str(tmp_path / "a\x00b"), "0.2"),  # ValueError: embedded null byte
        "duration-1e308": (str(tmp_path / "h"), "1e308"),  # OverflowError in simulate
        "duration-below-one-plant-step": (str(tmp_path / "s"), "0.0005"),
        "out-below-a-file": (str(blocker / "sub"), "0.2"),
    }[case]
    assert_cli_error(invoke(["paper", "--out", out, "--duration", duration, "--no-figures"]))
