"""Tests of trailersim.paths: exact derivatives (against SymPy), contract, validation, Waypoints."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from trailersim.errors import PathError
from trailersim.paths import (
    Circle,
    FigureEight,
    LaneChange,
    Lotus,
    Path,
    Route,
    StraightLine,
    Waypoints,
)

T = sp.Symbol("t", real=True)
TIMES = np.concatenate([np.linspace(-7.0, 83.0, 23), [0.0, 19.6, 40.0]])


def sympy_jet(x_expr, y_expr, times):
    """Derivatives 0..4 of (x, y) by SymPy, evaluated at ``times``: shape (n, 5, 2)."""
    out = np.empty((len(times), 5, 2))
    for c, expr in enumerate((x_expr, y_expr)):
        for k in range(5):
            f = sp.lambdify(T, sp.diff(expr, T, k), "numpy")
            out[:, k, c] = np.broadcast_to(f(np.asarray(times, dtype=float)), (len(times),))
    return out


def assert_jet_close(got, expected, rel=1e-12):
    # per derivative order: tolerance relative to the order's magnitude on the sample
    for k in range(5):
        scale = max(np.abs(expected[:, k]).max(), 1e-300)
        np.testing.assert_allclose(
            got[:, k], expected[:, k], rtol=0, atol=rel * scale, err_msg=f"derivative of order {k}"
        )


# ---------------------------------------------------------------------------- SymPy checks


def test_lotus_matches_eq46_derivatives():
    # eq. 46 in its product form (the code uses a product-to-sum harmonic expansion)
    r = sp.Rational(15, 100) * (10 + sp.cos(sp.Rational(16, 50) * T))
    x, y = r * sp.cos(sp.Rational(4, 50) * T), r * sp.sin(sp.Rational(4, 50) * T)
    assert_jet_close(Lotus().evaluate(TIMES), sympy_jet(x, y, TIMES))


def test_lotus_custom_coefficients():
    lot = Lotus(scale=0.2, base=3.0, petal_rate=0.5, turn_rate=0.1, duration=10.0)
    r = sp.Rational(2, 10) * (3 + sp.cos(T / 2))
    x, y = r * sp.cos(T / 10), r * sp.sin(T / 10)
    assert_jet_close(lot.evaluate(TIMES), sympy_jet(x, y, TIMES))


@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_derivatives(clockwise):
    c = Circle(radius=1.5, speed=0.3, center=(0.5, -2.0), phase=0.7, clockwise=clockwise)
    w = (-1 if clockwise else 1) * sp.Rational(3, 10) / sp.Rational(3, 2)
    x = sp.Rational(1, 2) + sp.Rational(3, 2) * sp.cos(sp.Float(0.7, 30) + w * T)
    y = -2 + sp.Rational(3, 2) * sp.sin(sp.Float(0.7, 30) + w * T)
    assert_jet_close(c.evaluate(TIMES), sympy_jet(x, y, TIMES))


def test_straight_line_derivatives():
    line = StraightLine(speed=0.4, heading=2.0, start=(1.0, -1.0))
    x = 1 + sp.Rational(4, 10) * sp.cos(2) * T
    y = -1 + sp.Rational(4, 10) * sp.sin(2) * T
    got = line.evaluate(TIMES)
    exp = sympy_jet(x, y, TIMES)
    np.testing.assert_allclose(got[:, :2], exp[:, :2], rtol=1e-13, atol=1e-13)
    assert np.all(got[:, 2:] == 0.0)


def test_figure_eight_is_gerono_lemniscate():
    fig = FigureEight(size=2.0, period=40.0, center=(1.0, 0.0))
    w = 2 * sp.pi / 40
    x, y = 1 + 2 * sp.sin(w * T), sp.sin(w * T) * sp.cos(w * T) * 2
    assert_jet_close(fig.evaluate(TIMES), sympy_jet(x, y, TIMES))
    # implicit equation of Gerono's lemniscate: X^4 = a^2 (X^2 - Y^2), X, Y relative to the centre
    X, Y = (fig.position(TIMES) - (1.0, 0.0)).T
    np.testing.assert_allclose(X**4, 4.0 * (X**2 - Y**2), atol=1e-12)


def test_lane_change_derivatives_in_each_region():
    lc = LaneChange(speed=0.5, offset=0.8, length=3.0, start_x=1.0)
    u = (sp.Rational(1, 2) * T - 1) / 3
    smooth = 126 * u**5 - 420 * u**6 + 540 * u**7 - 315 * u**8 + 70 * u**9
    times = np.linspace(2.0 + 1e-6, 8.0 - 1e-6, 17)  # inside the shift (x in [1, 4])
    assert_jet_close(lc.evaluate(times), sympy_jet(T / 2, sp.Rational(8, 10) * smooth, times))
    before, after = np.linspace(-5.0, 2.0, 8), np.linspace(8.0, 20.0, 8)
    assert_jet_close(lc.evaluate(before), sympy_jet(T / 2, sp.Integer(0) * T, before))
    assert_jet_close(lc.evaluate(after), sympy_jet(T / 2, sp.Rational(8, 10) + 0 * T, after))


def test_lane_change_is_c4_at_its_ends():
    lc = LaneChange(speed=0.5, offset=0.8, length=3.0, start_x=1.0)
    for tj in (2.0, 8.0):
        jump = lc.evaluate(tj + 1e-9) - lc.evaluate(tj - 1e-9)
        assert np.all(np.abs(jump) < 1e-8), jump


# ---------------------------------------------------------------------------- contract


ALL_PATHS = [
    Lotus(),
    Circle(radius=1.0, speed=0.2),
    StraightLine(speed=1.0, heading=0.3),
    FigureEight(size=1.0, period=30.0),
    LaneChange(speed=0.5, offset=1.0, length=4.0),
    Waypoints([[0, 0], [1, 0.5], [2, 0.0], [3, 1.0]], speed=0.5),
    Route([[0, 0], [3, 0], [1, 0], [1, 2]], speed=0.5, min_radius=0.4,
          directions=["forward", "reverse", "reverse"]),
]


@pytest.mark.parametrize("path", ALL_PATHS, ids=lambda p: type(p).__name__)
def test_shapes_and_protocol(path):
    assert isinstance(path, Path)
    assert path.evaluate(1.0).shape == (5, 2)
    assert path.evaluate(np.zeros((3, 4))).shape == (3, 4, 5, 2)
    assert path.evaluate([0.0, 1.0]).shape == (2, 5, 2)
    assert path.position(np.zeros(7)).shape == (7, 2)
    np.testing.assert_array_equal(path.position(2.0), path.evaluate(2.0)[0])
    assert isinstance(path.describe(), str) and type(path).__name__[:4] in path.describe()
    # vector and scalar evaluation agree exactly (elementwise computations only)
    ts = np.linspace(-1.0, 20.0, 41)
    vec = path.evaluate(ts)
    for i, t in enumerate(ts):
        np.testing.assert_array_equal(path.evaluate(float(t)), vec[i])


@pytest.mark.parametrize("path", ALL_PATHS, ids=lambda p: type(p).__name__)
def test_frozen(path):
    with pytest.raises(dataclasses.FrozenInstanceError):
        path.speed = 3.0  # type: ignore[misc]


def test_durations():
    assert Lotus().duration == 80.0
    assert Circle(radius=2.0, speed=0.5).duration == pytest.approx(2 * math.pi * 2.0 / 0.5)
    assert StraightLine(speed=1.0).duration is None
    assert FigureEight(size=1.0, period=25.0).duration == 25.0
    assert LaneChange(speed=0.5, offset=1.0, length=4.0, start_x=1.0).duration == 12.0


def test_lotus_closes_after_one_turn():
    period = 2 * math.pi / (4 / 50)
    np.testing.assert_allclose(Lotus().evaluate(period), Lotus().evaluate(0.0), atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    radius=st.floats(0.05, 50.0),
    speed=st.floats(0.01, 5.0),
    phase=st.floats(-10.0, 10.0),
    clockwise=st.booleans(),
    t=st.floats(-100.0, 100.0),
)
def test_circle_closed_form(radius, speed, phase, clockwise, t):
    c = Circle(radius=radius, speed=speed, center=(1.0, 2.0), phase=phase, clockwise=clockwise)
    D = c.evaluate(t)
    rel = D[0] - (1.0, 2.0)
    assert np.hypot(*rel) == pytest.approx(radius, rel=1e-12)
    assert np.hypot(*D[1]) == pytest.approx(speed, rel=1e-12)
    # signed curvature +-1/R: cross(P', P'') / v^3
    kappa = (D[1, 0] * D[2, 1] - D[1, 1] * D[2, 0]) / speed**3
    assert kappa == pytest.approx((-1 if clockwise else 1) / radius, rel=1e-9)


# ---------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("factory", "field", "value"),
    [
        (lambda: Circle(radius=0.0, speed=1.0), "radius", "0.0"),
        (lambda: Circle(radius=-1.0, speed=1.0), "radius", "-1.0"),
        (lambda: Circle(radius=float("nan"), speed=1.0), "radius", "nan"),
        (lambda: Circle(radius=1.0, speed=0.0), "speed", "0.0"),
        (lambda: Circle(radius=1.0, speed=1.0, center=(0.0, math.inf)), "center", "inf"),
        (lambda: Circle(radius=1.0, speed=1.0, clockwise="yes"), "clockwise", "yes"),
        (lambda: Circle(radius="1", speed=1.0), "radius", "'1'"),
        (lambda: StraightLine(speed=-2.0), "speed", "-2.0"),
        (lambda: StraightLine(speed=1.0, heading=math.nan), "heading", "nan"),
        (lambda: FigureEight(size=0.0, period=10.0), "size", "0.0"),
        (lambda: FigureEight(size=1.0, period=-3.0), "period", "-3.0"),
        (lambda: LaneChange(speed=1.0, offset=1.0, length=0.0), "length", "0.0"),
        (lambda: LaneChange(speed=math.inf, offset=1.0, length=1.0), "speed", "inf"),
        (lambda: LaneChange(speed=1.0, offset=1.0, length=1.0, start_x=-1.0), "start_x", "-1.0"),
        (lambda: Lotus(scale=0.0), "scale", "0.0"),
        (lambda: Lotus(duration=-80.0), "duration", "-80.0"),
        (lambda: Waypoints([[0, 0], [1, 1]], speed=0.0), "speed", "0.0"),
        (lambda: Waypoints([[0, 0], [1, 1]], speed=-1.0), "speed", "-1.0"),
        (lambda: Waypoints([[0, 0], [1, 1]], speed=1.0, degree=6), "degree", "6"),
    ],
)
def test_bad_values_name_field_and_value(factory, field, value):
    with pytest.raises(PathError) as err:
        factory()
    msg = str(err.value)
    assert field in msg and value in msg, msg


def test_path_error_is_value_error():
    with pytest.raises(ValueError):
        Circle(radius=0.0, speed=1.0)


# ---------------------------------------------------------------------------- Waypoints

POINTS = np.array([[0.0, 0.0], [1.0, 0.4], [2.0, -0.2], [3.2, 0.5], [4.0, 1.5], [3.5, 2.5]])


@pytest.fixture(scope="module")
def wp():
    return Waypoints(POINTS, speed=0.5)


def test_waypoints_pass_through_points(wp):
    times = wp.waypoint_times
    assert times[0] == 0.0 and times[-1] == pytest.approx(wp.duration, rel=1e-15)
    assert np.all(np.diff(times) > 0)
    np.testing.assert_allclose(wp.position(times), POINTS, rtol=0, atol=1e-12)
    # the arc length between consecutive points exceeds the chord
    assert np.all(np.diff(times) * wp.speed > np.hypot(*np.diff(POINTS, axis=0).T))


def fd_derivative(f, t, h):
    """Fourth-order central difference (truncation h^4 f^(5) / 30)."""
    return (f(t - 2 * h) - 8 * f(t - h) + 8 * f(t + h) - f(t + 2 * h)) / (12 * h)


def test_waypoints_speed_is_constant(wp):
    t = np.linspace(-2.0, wp.duration + 2.0, 20001)
    D = wp.evaluate(t)
    # from the analytic derivatives: the speed is `speed` to rounding (measured ~1e-16)
    err_analytic = np.max(np.abs(np.hypot(*D[:, 1].T) - wp.speed))
    assert err_analytic < 1e-13
    # from the positions alone (independent of the derivative formulas): the error of the
    # fourth-order difference is h^4 |P^(5)|/30 + ~eps |P| / h ~ 1e-12; measured ~1e-11 m/s
    ti = np.linspace(0.05, wp.duration - 0.05, 2001)
    vel = fd_derivative(wp.position, ti, 1e-3)
    err_fd = np.max(np.abs(np.hypot(*vel.T) - wp.speed))
    print(f"Waypoints |P'| - speed: analytic {err_analytic:.2e}, finite differences {err_fd:.2e}")
    assert err_fd < 1e-9


@pytest.mark.parametrize("degree", [5, 7])
def test_waypoints_derivatives_match_finite_differences(degree):
    w = Waypoints(POINTS, speed=0.5, degree=degree)
    t = np.linspace(0.05, w.duration - 0.05, 301)
    h = 2e-3
    D = w.evaluate(t)
    for k in range(4):
        fd = fd_derivative(lambda s, k=k: w.evaluate(s)[..., k, :], t, h)
        scale = np.abs(D[:, k + 1]).max()
        # interior knots: the 5th derivative of a quintic jumps, so the stencils that straddle
        # a knot have O(h^2) error in the 4th derivative: a looser bound for k = 3
        tol = (1e-8 if k < 3 else 2e-4) * scale
        assert np.max(np.abs(fd - D[:, k + 1])) < tol, (k, np.max(np.abs(fd - D[:, k + 1])))


def test_waypoints_continuity(wp):
    eps = 1e-9
    # interior points: C4 (quintic spline); ends: C3 junction with the straight continuations
    for ti in wp.waypoint_times[1:-1]:
        jump = np.abs(wp.evaluate(ti + eps) - wp.evaluate(ti - eps))
        assert np.all(jump[:5] < 1e-6), jump
    for ti in (0.0, wp.duration):
        jump = np.abs(wp.evaluate(ti + eps) - wp.evaluate(ti - eps))
        assert np.all(jump[:4] < 1e-6), jump
    # degree 7: C4 also at the ends
    w7 = Waypoints(POINTS, speed=0.5, degree=7)
    for ti in (0.0, w7.duration):
        jump = np.abs(w7.evaluate(ti + eps) - w7.evaluate(ti - eps))
        assert np.all(jump < 1e-6), jump


def test_waypoints_straight_continuations(wp):
    d0 = wp.evaluate(0.0)
    tangent0 = d0[1] / wp.speed
    t = np.array([-3.0, -0.5])
    D = wp.evaluate(t)
    np.testing.assert_allclose(D[:, 0], POINTS[0] + wp.speed * t[:, None] * tangent0, atol=1e-14)
    assert np.all(D[:, 2:] == 0.0)
    T_end = wp.duration
    d1 = wp.evaluate(T_end)
    D = wp.evaluate(T_end + 2.0)
    np.testing.assert_allclose(D[0], POINTS[-1] + 2.0 * d1[1], atol=1e-12)


def test_waypoints_two_points_is_a_segment():
    w = Waypoints([[0.0, 0.0], [3.0, 4.0]], speed=2.0)
    assert w.length == pytest.approx(5.0, rel=1e-14)
    np.testing.assert_allclose(w.position(1.0), [1.2, 1.6], atol=1e-14)


@pytest.mark.parametrize(
    ("points", "fragments"),
    [
        ([[0.0, 0.0]], ["at least 2", "got 1"]),
        (np.zeros((0, 2)), ["at least 2", "got 0"]),
        ([[0, 0], [1, 0], [1, 0], [2, 1]], ["points[1]", "points[2]", "coincide"]),
        ([[0, 0], [1, 0], [2, 1], [3, math.nan]], ["points[3]", "not finite"]),
        ([[0, 0], [math.inf, 0], [2, 1]], ["points[1]", "not finite"]),
        ([[0, 0, 0], [1, 1, 1]], ["shape (N, 2)", "(2, 3)"]),
        ([0.0, 1.0, 2.0], ["shape (N, 2)", "(3,)"]),
        ([["a", "b"], ["c", "d"]], ["shape (N, 2)"]),
    ],
)
def test_waypoints_bad_points(points, fragments):
    with pytest.raises(PathError) as err:
        Waypoints(points, speed=1.0)
    for frag in fragments:
        assert frag in str(err.value), str(err.value)


def test_waypoints_points_are_copied_and_read_only():
    pts = POINTS.copy()
    w = Waypoints(pts, speed=1.0)
    pts[0, 0] = 99.0
    assert w.points[0, 0] == 0.0
    with pytest.raises(ValueError):
        w.points[0, 0] = 1.0


def test_figure_eight_smallest_turning_radius():
    # documented: radius `size` at the tips, smallest 0.2088 size near them
    fig = FigureEight(size=1.0, period=2 * math.pi)
    t = np.linspace(0.0, 2 * math.pi, 400001)
    D = fig.evaluate(t)
    kappa = np.abs(D[:, 1, 0] * D[:, 2, 1] - D[:, 1, 1] * D[:, 2, 0]) / np.hypot(*D[:, 1].T) ** 3
    assert 1.0 / kappa.max() == pytest.approx(0.2088, abs=1e-4)
    assert 1.0 / kappa[np.argmin(np.abs(t - math.pi / 2))] == pytest.approx(1.0, rel=1e-9)


def test_waypoints_arc_length_parametrisation(wp):
    # independent of the spline internals: the length of a fine polyline through the positions
    # (error ~ L (kappa h)^2 / 24 ~ 1e-11 m here) equals speed * t
    t = np.linspace(0.0, wp.duration, 400001)
    run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp.position(t), axis=0).T))])
    assert np.max(np.abs(run - wp.speed * t)) < 1e-9


@settings(max_examples=15, deadline=None)
@given(
    steps=st.lists(st.tuples(st.floats(0.2, 2.0), st.floats(-2.0, 2.0)), min_size=1, max_size=7),
    speed=st.floats(0.05, 3.0),
)
def test_waypoints_random_points(steps, speed):
    # random polylines (heading changes of up to ~115 degrees between steps)
    heading = np.cumsum([a for _, a in steps])
    lengths = np.array([r for r, _ in steps])
    pts = np.vstack(
        [[0.0, 0.0], np.cumsum(lengths[:, None] * np.c_[np.cos(heading), np.sin(heading)], axis=0)]
    )
    w = Waypoints(pts, speed=speed)
    np.testing.assert_allclose(w.position(w.waypoint_times), pts, rtol=0, atol=1e-11)
    t = np.linspace(-1.0, w.duration + 1.0, 2001)
    assert np.max(np.abs(np.hypot(*w.evaluate(t)[:, 1].T) - speed)) < 1e-12 * max(1.0, speed)
    tf = np.linspace(0.0, w.duration, 100001)
    run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(w.position(tf), axis=0).T))])
    assert np.max(np.abs(run - speed * tf)) < 1e-6 * w.length


def test_a_route_beyond_the_point_limit_is_refused_before_the_spline(monkeypatch):
    """The spline's set-up grows with the points (about 7 s for
    100,000); beyond the limit the route is refused at once, naming the count and the limit."""
    import scipy.interpolate

    from trailersim.paths import Waypoints

    def no_spline(*a, **k):
        raise AssertionError("the spline was built for a route that is refused")

    monkeypatch.setattr(scipy.interpolate, "make_interp_spline", no_spline)
    n = Waypoints.MAX_POINTS + 1
    pts = np.column_stack([np.arange(n) * 0.1, np.zeros(n)])
    with pytest.raises(PathError, match=f"{n} points exceed the limit of {n - 1}"):
        Waypoints(pts, speed=0.2)
