"""Tests of trailersim.reference: eqs. 10-16, the exact same-path planner, validation."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from trailersim.errors import ParameterError, PathError, SettingsError
from trailersim.paths import Circle, FigureEight, LaneChange, Lotus, StraightLine, Waypoints
from trailersim.reference import PLANNERS, ReferenceState, ReferenceTrajectory

PARAMS = types.SimpleNamespace(d=0.4)  # stand-in for VehicleParams (only d is used)
D_HITCH = 0.4
FIELDS = ("x", "y", "phi", "theta", "v", "w1", "w2", "v_dot", "w1_dot", "w2_dot", "x2", "y2")
T = sp.Symbol("t", real=True)


class SympyPath:
    """A path stand-in from SymPy expressions (duck-typed: evaluate + duration)."""

    def __init__(self, x, y, duration):
        self.duration = duration
        self._f = [[sp.lambdify(T, sp.diff(e, T, k), "numpy") for e in (x, y)] for k in range(5)]

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        out = np.empty(t.shape + (5, 2))
        for k in range(5):
            for c in range(2):
                out[..., k, c] = np.broadcast_to(self._f[k][c](t), t.shape)
        return out


@pytest.fixture(scope="module")
def lotus_refs():
    return {p: ReferenceTrajectory(Lotus(), PARAMS, planner=p) for p in PLANNERS}


def fd(f, t, h):
    """Fourth-order central difference (truncation h^4 f^(5) / 30)."""
    return (f(t - 2 * h) - 8 * f(t - h) + 8 * f(t + h) - f(t + 2 * h)) / (12 * h)


# ---------------------------------------------------------------------------- the result type


def test_state_fields_and_types(lotus_refs):
    assert ReferenceState._fields == FIELDS
    ref = lotus_refs["paper"]
    r = ref.at(3.0)
    assert all(type(v) is float for v in r)
    r = ref.at(np.zeros((2, 3)))
    assert all(isinstance(v, np.ndarray) and v.shape == (2, 3) for v in r)
    assert ref.at([1.0, 2.0]).x.shape == (2,)
    assert ref.duration == 80.0 and ref.d == 0.4 and ref.planner == "paper"
    assert ref.t_grid[0] == 0.0 and ref.t_grid[-1] == 80.0
    assert "Lotus" in repr(ref)


def test_tractor_part_is_eq10_11(lotus_refs):
    t = np.linspace(0.0, 80.0, 97)
    D = Lotus().evaluate(t)
    for ref in lotus_refs.values():
        r = ref.at(t)
        np.testing.assert_allclose(r.x, D[:, 0, 0], atol=1e-15)
        np.testing.assert_allclose(r.v, np.hypot(D[:, 1, 0], D[:, 1, 1]), rtol=1e-14)
        np.testing.assert_allclose(np.cos(r.phi), D[:, 1, 0] / r.v, atol=1e-14)
        np.testing.assert_allclose(np.sin(r.phi), D[:, 1, 1] / r.v, atol=1e-14)
        # K_r at distance d from P_r, along the trailer heading (eq. 12)
        np.testing.assert_allclose(r.x - r.x2, D_HITCH * np.cos(r.theta), atol=1e-12)
        np.testing.assert_allclose(r.y - r.y2, D_HITCH * np.sin(r.theta), atol=1e-12)


# ---------------------------------------------------------------------------- derivatives

DERIV_PATHS = {
    "lotus": Lotus(),
    "figure8": FigureEight(size=1.5, period=60.0),
    "lane": LaneChange(speed=0.3, offset=0.5, length=2.0, start_x=1.0),
    "waypoints": Waypoints([[0, 0], [1, 0.4], [2, -0.2], [3.2, 0.5], [4, 1.5]], speed=0.3),
}


def _interior_times(path, n=301):
    T_end = path.duration
    t = np.linspace(0.1, T_end - 0.1, n)
    # stay away from the points where the 5th derivative of the path jumps (the stencils
    # spanning them lose their h^4 accuracy): LaneChange ends, Waypoints knots
    if isinstance(path, LaneChange):
        joints = np.array([path.start_x, path.start_x + path.length]) / path.speed
    elif isinstance(path, Waypoints):
        joints = path.waypoint_times
    else:
        return t
    return t[np.min(np.abs(t[:, None] - joints[None, :]), axis=1) > 0.06]


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("name", list(DERIV_PATHS))
def test_rates_match_finite_differences(planner, name):
    path = DERIV_PATHS[name]
    ref = ReferenceTrajectory(path, PARAMS, planner=planner)
    t = _interior_times(path)
    r = ref.at(t)
    h = 2.5e-3
    # FD error: truncation h^4 |f^(5)|/30 + rounding ~eps |f| / h (~1e-12). Measured: at most
    # 1e-10 (lane change and waypoints; their errors fall 16-fold per halving of h at h = 1e-2,
    # i.e. truncation, not a wrong term), 1e-12 on the lotus; a wrong term would be >= 1e-6.
    for value, rate in (
        ("phi", "w1"),
        ("theta", "w2"),
        ("v", "v_dot"),
        ("w1", "w1_dot"),
        ("w2", "w2_dot"),
    ):
        num = fd(lambda s, value=value: getattr(ref.at(s), value), t, h)
        err = np.max(np.abs(num - getattr(r, rate)))
        assert err < 1e-9, (rate, err)


def test_paper_planner_against_sympy():
    # eqs. 10, 11, 14 on the lotus, symbolically; w2 and w2_dot by SymPy differentiation
    r = sp.Rational(15, 100) * (10 + sp.cos(sp.Rational(16, 50) * T))
    x, y = r * sp.cos(sp.Rational(4, 50) * T), r * sp.sin(sp.Rational(4, 50) * T)
    xd, yd = sp.diff(x, T), sp.diff(y, T)
    v = sp.sqrt(xd**2 + yd**2)
    w1 = (xd * sp.diff(yd, T) - yd * sp.diff(xd, T)) / v**2
    hitch = sp.asin(sp.Rational(2, 5) * w1 / (2 * v))
    theta = sp.atan2(yd, xd) - hitch
    f_hitch = sp.lambdify(T, hitch, "numpy")
    f_w2 = sp.lambdify(T, sp.diff(theta, T), "numpy")
    f_w2d = sp.lambdify(T, sp.diff(theta, T, 2), "numpy")
    f_w1d = sp.lambdify(T, sp.diff(w1, T), "numpy")
    f_vd = sp.lambdify(T, sp.diff(v, T), "numpy")
    t = np.linspace(0.0, 80.0, 41)
    ref = ReferenceTrajectory(Lotus(), PARAMS, planner="paper")
    s = ref.at(t)
    np.testing.assert_allclose(s.phi - s.theta, f_hitch(t), atol=1e-13)
    np.testing.assert_allclose(s.w2, f_w2(t), atol=1e-13)
    np.testing.assert_allclose(s.w2_dot, f_w2d(t), atol=1e-13)
    np.testing.assert_allclose(s.w1_dot, f_w1d(t), atol=1e-13)
    np.testing.assert_allclose(s.v_dot, f_vd(t), atol=1e-14)


# ---------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("clockwise", [False, True])
@pytest.mark.parametrize("radius", [0.25, 1.0, 3.0])
def test_circle_hitch_angle_closed_form(radius, clockwise):
    circle = Circle(radius=radius, speed=0.2, center=(1.0, -1.0), phase=0.3, clockwise=clockwise)
    t = np.linspace(0.0, circle.duration, 53)
    refs = {p: ReferenceTrajectory(circle, PARAMS, planner=p) for p in PLANNERS}
    states = {p: refs[p].at(t) for p in PLANNERS}
    sign = -1.0 if clockwise else 1.0
    expected = sign * math.asin(D_HITCH / (2 * radius))
    for p, s in states.items():
        np.testing.assert_allclose(s.phi - s.theta, expected, atol=1e-12, err_msg=p)
        np.testing.assert_allclose(np.hypot(s.x2 - 1.0, s.y2 + 1.0), radius, atol=1e-12)
        np.testing.assert_allclose(s.w1, sign * 0.2 / radius, rtol=1e-12)
        np.testing.assert_allclose(s.w2, s.w1, atol=1e-12)
        np.testing.assert_allclose([s.v_dot, s.w1_dot, s.w2_dot], 0.0, atol=1e-12)
    for a, b, name in zip(states["paper"], states["exact"], FIELDS):
        np.testing.assert_allclose(a, b, atol=1e-9, rtol=0, err_msg=name)


@pytest.mark.parametrize("planner", PLANNERS)
def test_straight_line_tows_straight(planner):
    line = StraightLine(speed=0.5, heading=2.5, start=(1.0, 2.0))
    ref = ReferenceTrajectory(line, PARAMS, planner=planner, duration=10.0)
    s = ref.at(np.linspace(0.0, 10.0, 11))
    np.testing.assert_allclose(s.phi, 2.5, atol=1e-14)
    np.testing.assert_allclose(s.theta, 2.5, atol=1e-14)
    np.testing.assert_allclose(s.x - s.x2, D_HITCH * math.cos(2.5), atol=1e-12)
    np.testing.assert_allclose(s.y - s.y2, D_HITCH * math.sin(2.5), atol=1e-12)
    np.testing.assert_allclose([s.w1, s.w2, s.w1_dot, s.w2_dot, s.v_dot], 0.0, atol=1e-13)


# ---------------------------------------------------------------------------- the lotus


def _distance_to_lotus(K):
    """Distance from points K to the lotus curve, independently of the planners.

    Dense sampling of one closed turn (0 .. 2 pi / 0.08 s) in a k-d tree for the nearest sample,
    then a local minimisation of |P(s) - K|^2 over the path parameter s by brentq on its
    derivative, 2 (P(s) - K).P'(s), bracketed by the neighbouring samples.
    """
    lot = Lotus()
    period = 2 * math.pi / lot.turn_rate
    ts = np.linspace(0.0, period, 100001)
    _, idx = cKDTree(lot.position(ts)).query(K)
    h = ts[1]

    def grad(s, k):
        D = lot.evaluate(s)
        return float(np.dot(D[0] - k, D[1]))

    out = np.empty(len(K))
    for n, (k, i) in enumerate(zip(K, idx)):
        s = brentq(grad, ts[i] - h, ts[i] + h, args=(k,), xtol=1e-15, rtol=1e-15)
        out[n] = np.hypot(*(lot.position(s) - k))
    return out


def test_lotus_trailer_point_on_path(lotus_refs):
    t = np.linspace(0.0, 80.0, 1601)
    dist = {}
    for p, ref in lotus_refs.items():
        s = ref.at(t)
        dist[p] = _distance_to_lotus(np.column_stack([s.x2, s.y2]))
    i = int(np.argmax(dist["paper"]))
    print(
        f"lotus, max distance of K_r from the path: exact {dist['exact'].max():.3g} m, "
        f"paper (eq. 14) {dist['paper'][i]:.5f} m at t = {t[i]:.2f} s"
    )
    assert dist["exact"].max() < 1e-6
    assert dist["paper"].max() > 1e-4
    # docs/model.md §11.3: "up to 2.92 cm" (measured 0.0292 m)
    assert 0.01 < dist["paper"].max() < 0.05


@pytest.mark.parametrize("planner", PLANNERS)
def test_lotus_angles_continuous_across_pi(lotus_refs, planner):
    ref = lotus_refs[planner]
    t = np.arange(0.0, 80.0, 1e-3)
    s = ref.at(t)
    assert -math.pi < s.phi[0] <= math.pi
    assert s.phi[0] == pytest.approx(math.pi / 2, abs=1e-14)
    assert np.max(np.abs(np.diff(s.phi))) < 0.01
    assert np.max(np.abs(np.diff(s.theta))) < 0.01
    # the wrapped heading does jump there: phi_r passes pi between 19 and 20.5 s
    i19, i20 = 19000, 20500
    assert s.phi[i19] < math.pi < s.phi[i20]
    raw = np.arctan2(np.sin(s.phi), np.cos(s.phi))
    assert np.max(np.abs(np.diff(raw[i19:i20]))) > 6.0
    # scalar and vector calls agree exactly, also just outside [0, duration]
    probe = np.concatenate([t[::800], [19.6, 19.6349, -0.3, 80.2]])
    vec = ref.at(probe)
    for j, tj in enumerate(probe):
        assert tuple(ref.at(float(tj))) == tuple(np.asarray(vec)[:, j])


@pytest.mark.parametrize("planner", PLANNERS)
def test_at_handles_a_whole_plant_grid(lotus_refs, planner):
    """One vectorised call over 160,000 points (the simulator's use); its speed is measured by
    ``trailersim bench``, not asserted here (timings are noisy on shared machines)."""
    ref = lotus_refs[planner]
    t = np.arange(0.0, 80.0, 5e-4)  # 160,000 points
    s = ref.at(t)
    assert s.x.shape == (160000,)
    assert np.all(np.isfinite(np.column_stack(s)))


def test_outside_window_extends_continuously(lotus_refs):
    for ref in lotus_refs.values():
        s = ref.at(np.array([-0.5, -1e-3, 0.0, 80.0, 80.001, 80.5]))
        assert np.all(np.isfinite(np.asarray(s)))
        assert abs(s.phi[1] - s.phi[2]) < 1e-3 and abs(s.phi[3] - s.phi[4]) < 1e-3
        assert abs(s.theta[1] - s.theta[2]) < 1e-3 and abs(s.theta[3] - s.theta[4]) < 1e-3


def test_duration_defaults_and_override():
    ref = ReferenceTrajectory(Lotus(), PARAMS, duration=20.0)
    assert ref.duration == 20.0 and ref.t_grid[-1] == 20.0
    with pytest.raises(PathError, match="duration"):
        ReferenceTrajectory(StraightLine(speed=1.0), PARAMS)


def test_vehicle_params_paper():
    from trailersim.model import params
    vp = params.VehicleParams.paper()
    ref = ReferenceTrajectory(Lotus(), vp, planner="exact")
    assert ref.d == 0.4
    a = ref.at(np.linspace(0, 80, 11))
    b = ReferenceTrajectory(Lotus(), PARAMS, planner="exact").at(np.linspace(0, 80, 11))
    for u, w in zip(a, b):
        np.testing.assert_array_equal(u, w)


# ---------------------------------------------------------------------------- bad input


def _xy_where(msg):
    return "t=" in msg and "x=" in msg and "y=" in msg


@pytest.mark.parametrize("planner", PLANNERS)
def test_circle_below_half_d_refused(planner):
    with pytest.raises(PathError) as err:
        ReferenceTrajectory(Circle(radius=0.15, speed=0.1), PARAMS, planner=planner)
    msg = str(err.value)
    assert _xy_where(msg) and "t=0 s" in msg and "x=0.15 m" in msg, msg
    assert "d/2 = 0.2 m" in msg and "smaller d" in msg, msg
    if planner == "paper":
        assert "turning radius 0.15 m" in msg
    else:
        assert "no trailer point" in msg


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize(("t0", "expected"), [(2.345, "t=2.345"), (2.0, "t=2 s")])
def test_vanishing_speed_refused(planner, t0, expected):
    # x = (t - t0)^3: the path stops for an instant (at a grid node for t0 = 2, between
    # nodes for t0 = 2.345)
    u = T - t0
    path = SympyPath(u**3, sp.Rational(1, 2) * u**3 + 0 * T, duration=5.0)
    with pytest.raises(PathError) as err:
        ReferenceTrajectory(path, PARAMS, planner=planner)
    msg = str(err.value)
    assert "vanishes" in msg and expected in msg and _xy_where(msg), msg


def test_reversing_path_refused():
    path = SympyPath((T - 2) ** 2, 0 * T, duration=4.0)  # stops at t = 2 and comes back
    with pytest.raises(PathError, match=r"vanishes at t=2 s \(x=0 m, y=0 m\)"):
        ReferenceTrajectory(path, PARAMS)


class NanAfter:
    """Circle of radius 1 whose output turns NaN for t > t_bad (or t < t_bad if before)."""

    duration = 6.0

    def __init__(self, t_bad, before=False):
        self.t_bad, self.before = t_bad, before
        self.circle = Circle(radius=1.0, speed=0.5)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        out = self.circle.evaluate(t)
        bad = t < self.t_bad if self.before else t > self.t_bad
        out[bad, 2] = np.nan
        return out


@pytest.mark.parametrize("planner", PLANNERS)
def test_nan_path_refused(planner):
    with pytest.raises(PathError) as err:
        ReferenceTrajectory(NanAfter(3.0), PARAMS, planner=planner)
    msg = str(err.value)
    assert "not finite" in msg and "t=3.01 s" in msg and "order [2]" in msg, msg


def test_nan_before_start_only_matters_to_exact_planner():
    path = NanAfter(0.0, before=True)
    ReferenceTrajectory(path, PARAMS, planner="paper")  # never looks before t = 0
    with pytest.raises(PathError, match="before t=0"):
        ReferenceTrajectory(path, PARAMS, planner="exact")


def test_exact_planner_refuses_jumping_trailer_point():
    # a loop that brings the path back within d of itself: the latest chord crossing jumps
    loop = Waypoints([[0, 0], [1, 0], [1.1, 0.3], [0.9, 0.35], [1.0, 0.0], [2, 0]], speed=0.3)
    with pytest.raises(PathError) as err:
        ReferenceTrajectory(loop, PARAMS, planner="exact")
    msg = str(err.value)
    assert "jumps" in msg and "planner='paper'" in msg and _xy_where(msg), msg


def test_wrong_output_shape_refused():
    class Flat:
        duration = 1.0

        def evaluate(self, t):
            return np.zeros(np.shape(t) + (2,))

    with pytest.raises(PathError, match=r"shape"):
        ReferenceTrajectory(Flat(), PARAMS)
    with pytest.raises(PathError, match="evaluate"):
        ReferenceTrajectory(object(), PARAMS, duration=1.0)


@pytest.mark.parametrize("d", [0.0, -0.4, math.nan, math.inf, "0.4", None, True])
def test_bad_d_refused(d):
    with pytest.raises(ParameterError, match="params.d"):
        ReferenceTrajectory(Lotus(), types.SimpleNamespace(d=d))


def test_bad_settings_refused():
    with pytest.raises(SettingsError, match="planner"):
        ReferenceTrajectory(Lotus(), PARAMS, planner="Paper")
    with pytest.raises(SettingsError, match="grid_step"):
        ReferenceTrajectory(Lotus(), PARAMS, grid_step=0.0)
    for bad in (0.0, -1.0, math.nan, "80"):
        with pytest.raises(PathError, match="duration"):
            ReferenceTrajectory(Lotus(), PARAMS, duration=bad)


def test_phi_at_zero_in_half_open_interval():
    # heading exactly -pi by atan2 (dy/dt = -0.0): phi_r(0) is reported as +pi
    class West:
        duration = 2.0

        def evaluate(self, t):
            t = np.asarray(t, dtype=float)
            out = np.zeros(t.shape + (5, 2))
            out[..., 0, 0] = -t
            out[..., 1, 0] = -1.0
            out[..., 1, 1] = -0.0
            return out

    ref = ReferenceTrajectory(West(), PARAMS)
    assert ref.at(0.0).phi == math.pi
    assert ref.at(1.5).phi == math.pi
