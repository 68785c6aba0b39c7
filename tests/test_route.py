"""paths.Route: corridor containment, derivatives, the speed profile's stops, radii, directions
through cusps, scenario files, refused input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trailersim import Scenario
from trailersim.errors import PathError, ScenarioFileError
from trailersim.files import dump_scenario, load_scenario, scenario_from_dict
from trailersim.paths import Route, Waypoints
from trailersim.sim.disturbance import NoDisturbance

CORNERS = [[0.0, 0.0], [2.0, 0.0], [3.0, 1.0], [3.0, 3.0]]
#: drive past a bay, stop, reverse straight back, then turn into the bay (a cusp at [6, 0])
DOCKING = [[0.0, 0.0], [6.0, 0.0], [3.0, 0.0], [3.0, -3.0]]
DOCK_DIRS = ("forward", "reverse", "reverse")


def _in_triangle(p: np.ndarray, a, b, c, tol: float = 1e-12) -> np.ndarray:
    """Which rows of ``p`` lie in the (closed) triangle abc, to ``tol`` m."""
    a, b, c = (np.asarray(x, dtype=float) for x in (a, b, c))

    def side(u, v):
        e = v - u
        return (e[0] * (p[:, 1] - u[1]) - e[1] * (p[:, 0] - u[0])) / np.hypot(*e)

    s = np.stack([side(a, b), side(b, c), side(c, a)])
    return np.all(s >= -tol, axis=0) | np.all(s <= tol, axis=0)


def _on_segment(p: np.ndarray, a, b, tol: float = 1e-12) -> np.ndarray:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    e = b - a
    x = np.clip(((p - a) @ e) / (e @ e), 0.0, 1.0)
    return np.hypot(*(a + x[:, None] * e - p).T) <= tol


@pytest.mark.parametrize("min_radius, transition", [(0.5, 0.3), (0.8, 0.0), (0.3, None)])
def test_route_stays_in_the_corridor_where_the_spline_leaves_it(min_radius, transition):
    """Each point of the route lies on a leg or in the hull of a corner's legs (the triangle
    of the waypoint and its neighbours); the quintic spline through the same points does not."""
    route = Route(CORNERS, speed=0.2, min_radius=min_radius, transition_length=transition)
    p = route.position(np.linspace(0.0, route.duration, 20001))
    inside = np.zeros(p.shape[0], dtype=bool)
    for i in range(1, len(CORNERS) - 1):
        inside |= _in_triangle(p, CORNERS[i - 1], CORNERS[i], CORNERS[i + 1])
    assert inside.all(), p[~inside][:3]
    # the tightest axis-aligned facts of these corners
    assert p[:, 0].max() <= 3.0 + 1e-12 and p[:, 1].min() >= -1e-12
    spline = Waypoints(CORNERS, speed=0.2)
    q = spline.position(np.linspace(0.0, spline.duration, 20001))
    assert q[:, 0].max() > 3.1 and q[:, 1].min() < -0.1  # the spline swings outside the corridor
    # the straight parts lie on the legs, from each end to the corner's setback
    e = route.corner_setbacks
    assert np.all(e[1:-1] > 0) and e[0] == e[-1] == 0
    for i in range(len(CORNERS) - 1):
        a, b = np.array(CORNERS[i]), np.array(CORNERS[i + 1])
        u = (b - a) / np.hypot(*(b - a))
        seg = np.linspace(a + e[i] * u, b - e[i + 1] * u, 50)
        d = np.min(np.hypot(*(p[:, None, :] - seg[None]).transpose(2, 0, 1)), axis=0)
        assert d.max() < 2e-3  # the route passes along each straight part


def test_corner_radius_is_never_below_the_minimum_and_curvature_is_continuous():
    route = Route(CORNERS, speed=0.2, min_radius=0.5, transition_length=0.3)
    t = np.linspace(-1.0, route.duration + 1.0, 40001)
    k = route.curvature(t)
    assert np.abs(k).max() <= 1.0 / 0.5 + 1e-12
    assert np.abs(k).max() == pytest.approx(2.0, rel=1e-6)  # 45 deg corners reach the plateau
    # curvature from the returned derivatives agrees, and moves in small steps (no jump)
    d = route.evaluate(t)
    v = np.hypot(*d[:, 1].T)
    moving = v > 1e-3
    vel, acc = d[moving, 1], d[moving, 2]
    k_from_p = (vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / v[moving] ** 3
    np.testing.assert_allclose(k_from_p, k[moving], atol=1e-9)
    assert np.abs(np.diff(k)).max() < 0.01
    # a pure line-arc route (transition_length = 0) jumps, as documented
    arcs = Route(CORNERS, speed=0.2, min_radius=0.5, transition_length=0.0)
    assert np.abs(np.diff(arcs.curvature(t))).max() == pytest.approx(2.0)


@pytest.mark.parametrize("points, dirs", [(CORNERS, None), (DOCKING, DOCK_DIRS)])
def test_derivatives_match_finite_differences(points, dirs):
    """Central differences of order k - 1 give order k, converging as h^2 (through corners,
    ramps and the cusp; P is C4 there)."""
    route = Route(points, speed=0.2, min_radius=1.0 if dirs else 0.5, directions=dirs,
                  transition_length=0.4)
    t = np.linspace(-1.0, route.duration + 1.0, 30001)
    exact = route.evaluate(t)
    assert exact.shape == (t.size, 5, 2)
    errors = []
    for h in (1e-3, 1e-4):
        fd = (route.evaluate(t + h) - route.evaluate(t - h)) / (2 * h)
        errors.append(np.abs(fd[:, :-1] - exact[:, 1:]).max(axis=(0, 2)))
    scale = np.abs(exact[:, 1:]).max(axis=(0, 2))
    assert np.all(errors[1] <= 1e-6 * scale), (errors, scale)
    assert np.all(errors[1] <= errors[0])
    assert route.evaluate(2.5).shape == (5, 2)
    assert route.evaluate(t[:30000].reshape(3, -1)).shape == (3, 10000, 5, 2)
    # a value does not depend on the batch it is computed in
    np.testing.assert_array_equal(route.evaluate(t[1234:1236]), exact[1234:1236])


def test_speed_stops_at_cusps_and_ends_within_the_acceleration_limit():
    route = Route(DOCKING, speed=0.3, min_radius=1.0, directions=DOCK_DIRS, accel_limit=0.08)
    stops = route.stop_times
    assert stops.size == 3 and stops[0] == 0.0 and stops[-1] == pytest.approx(route.duration)
    d = route.evaluate(stops)
    assert np.abs(d[:, 1]).max() == 0.0  # at rest at the start, the cusp and the end
    t = np.linspace(-2.0, route.duration + 2.0, 60001)
    d = route.evaluate(t)
    v = np.hypot(*d[:, 1].T)
    assert v.max() == pytest.approx(0.3, abs=1e-12)  # cruises at the speed asked
    accel = np.gradient(route.arc_length(t), t, edge_order=2)
    accel = np.gradient(accel, t, edge_order=2)
    assert np.abs(accel).max() <= 0.08 * (1 + 1e-4)
    assert np.abs(accel).max() >= 0.08 * 0.99  # the limit is used, not a much gentler ramp
    np.testing.assert_allclose(route.position(stops[1]), [6.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(route.position(route.duration + 5.0), [3.0, -3.0], atol=1e-12)
    np.testing.assert_allclose(route.position(-5.0), [0.0, 0.0], atol=1e-12)
    # the arc length is monotone and totals the route's length
    s = route.arc_length(t)
    assert np.all(np.diff(s) >= 0.0) and s[-1] == pytest.approx(route.length)


def test_short_runs_lower_their_peak_and_flying_ends_cruise():
    short = Route([[0, 0], [0.5, 0]], speed=1.0, min_radius=1.0, accel_limit=0.1)
    t = np.linspace(0, short.duration, 4001)
    v = np.hypot(*short.evaluate(t)[:, 1].T)
    assert v.max() == pytest.approx(math.sqrt(16 * 0.1 * 0.5 / 35), rel=1e-6)
    flying = Route(CORNERS, speed=0.2, min_radius=0.5, stop_at_ends=False)
    t = np.linspace(-3, flying.duration + 3, 2001)
    np.testing.assert_allclose(np.hypot(*flying.evaluate(t)[:, 1].T), 0.2, rtol=1e-12)
    assert flying.duration == pytest.approx(flying.length / 0.2)
    assert flying.stop_times.size == 0
    with pytest.raises(PathError, match="too short to stop from speed 1 m/s"):
        Route([[0, 0], [1, 0], [0.5, 0]], speed=1.0, min_radius=1.0,
              directions=["forward", "reverse"], stop_at_ends=False)


def test_direction_and_heading_through_a_cusp():
    route = Route(DOCKING, speed=0.2, min_radius=1.0, directions=DOCK_DIRS)
    tc = route.stop_times[1]
    t = np.array([-1.0, 1.0, tc - 1e-3, tc, tc + 1e-3, route.duration, route.duration + 1])
    np.testing.assert_array_equal(route.direction(t), [1, 1, 1, -1, -1, -1, -1])
    assert route.direction(t.reshape(7, 1)).shape == (7, 1)
    # the heading is continuous: forward +x before the cusp, still +x reversing after it, and
    # -pi/2 + pi = +pi/2 reversing into the bay (P moves -y, the vehicle faces +y)
    grid = np.linspace(0.0, route.duration, 20001)
    h = route.heading(grid)
    assert np.abs(np.diff(h)).max() < 1e-3
    assert h[0] == pytest.approx(0.0) and h[-1] == pytest.approx(math.pi / 2)
    # P's motion reverses at the cusp while the heading does not
    before, after = route.evaluate(tc - 5.0)[1], route.evaluate(tc + 5.0)[1]
    assert before[0] > 0 and after[0] < 0
    # reversing on a leg: the heading points against the motion
    mid = route.evaluate(tc + 5.0)[1]
    ht = route.heading(tc + 5.0)
    assert np.dot(mid, [math.cos(ht), math.sin(ht)]) < 0
    # the whole route in the other gear flips every leg
    back = route.backwards()
    assert back.gear == "reverse" and back.backwards() == route
    np.testing.assert_array_equal(back.direction(t), -route.direction(t))
    np.testing.assert_allclose(back.evaluate(grid[::97]), route.evaluate(grid[::97]), atol=1e-12)
    assert Route(CORNERS, 0.2, 0.5, gear="reverse").direction(np.array([0.0, 9.0])).tolist() == [
        -1.0, -1.0]


def test_file_round_trip(tmp_path):
    data = {"duration": "path",
            "path": {"kind": "route", "points": DOCKING, "speed": 0.2, "min_radius": 1.0,
                     "directions": list(DOCK_DIRS), "accel_limit": 0.05}}
    scenario = scenario_from_dict(data)
    assert isinstance(scenario.path, Route)
    assert scenario.duration == pytest.approx(scenario.path.duration)
    back = load_scenario(dump_scenario(scenario, tmp_path / "r.toml"))
    assert back == scenario and back.path == scenario.path
    t = np.linspace(-1.0, scenario.duration + 1.0, 101)
    np.testing.assert_array_equal(back.path.evaluate(t), scenario.path.evaluate(t))
    whole = Scenario(path=Route(CORNERS, 0.2, 0.5, gear="reverse", transition_length=0.2,
                                stop_at_ends=False))
    assert load_scenario(dump_scenario(whole, tmp_path / "w.toml")) == whole
    assert 'gear = "reverse"' in (tmp_path / "w.toml").read_text()


def test_example_route_file_loads():
    from pathlib import Path

    example = Path(__file__).parents[1] / "examples" / "route_docking.toml"
    scenario = load_scenario(example)
    assert isinstance(scenario.path, Route) and scenario.path.stop_times.size == 3


@pytest.mark.parametrize("kwargs, words", [
    ({"points": [[0, 0], [1, 0], [1, 0], [2, 1]]}, "points[1] and points[2] coincide"),
    ({"points": [[0, 0], [1, 0], [1, 1]], "min_radius": 2.0}, "leg from points[0] to points[1]"),
    ({"points": [[0, 0], [1, 0], [0.5, 0]]}, "folds back"),
    ({"points": [[0, 0], [6, 0], [3, -3]], "directions": ["forward", "reverse"]},
     "points[1] = [6.0, 0.0] is a cusp (the direction changes) but its legs turn by -135 deg"),
    ({"directions": ["forward"]}, "directions has 1 entries but the 4 points make 3 legs"),
    ({"directions": ["forward", "backward", "reverse"]}, "directions[1]"),
    ({"directions": "reverse"}, "use gear = 'reverse'"),
    ({"gear": "back"}, "Route.gear"),
    ({"speed": 0.0}, "Route.speed must be > 0"),
    ({"min_radius": -1}, "Route.min_radius must be > 0"),
    ({"accel_limit": math.nan}, "Route.accel_limit"),
    ({"transition_length": -0.1}, "Route.transition_length must be >= 0"),
    ({"transition_length": 1e-9}, "Route.transition_length = 1e-09 m is out of range"),
    ({"speed": 1e308}, "Route.speed = 1e+308 m/s is out of range"),
    ({"min_radius": 1e-300}, "below a micron"),
    ({"speed": 5e-324, "directions": DOCK_DIRS, "stop_at_ends": False}, "duration overflows"),
    ({"points": [[0, 0]]}, "1 points, expected 2"),
    ({"points": [[0, 0], [math.inf, 0]]}, "points[1]"),
    ({"points": [[0, 0, 0], [1, 1, 1]]}, "shape (N, 2)"),
    ({"points": "a"}, "Route.points"),
    ({"stop_at_ends": "yes"}, "Route.stop_at_ends"),
])
def test_bad_input_is_refused_in_one_line(kwargs, words):
    args = {"points": DOCKING, "speed": 0.2, "min_radius": 0.5, **kwargs}
    with pytest.raises(PathError) as err:
        Route(**args)
    msg = str(err.value)
    assert words in msg and "\n" not in msg


def test_bad_file_is_refused_naming_the_key():
    data = {"path": {"kind": "route", "points": CORNERS, "speed": 0.2, "min_radius": 3.0}}
    with pytest.raises(ScenarioFileError) as err:
        scenario_from_dict(data, source="r.toml")
    assert str(err.value).startswith("r.toml: path: Route: the leg from points[0]")
    data["path"].update(min_radius=0.5, directions=["forward", "sideways", "reverse"])
    with pytest.raises(ScenarioFileError, match="r.toml: path.directions: "):
        scenario_from_dict(data, source="r.toml")


def test_a_forward_route_without_stops_is_followed_by_the_planners_of_today():
    """stop_at_ends = false and no cusp: P never stops, so today's planners take it, and the
    cascade tracks it through both corners."""
    from trailersim import simulate

    route = Route(CORNERS, speed=0.2, min_radius=0.5, stop_at_ends=False)
    result = simulate(Scenario(path=route, duration=12.0, initial_error=(0.0, 0.0, 0.0, 0.0),
                               disturbance=NoDisturbance()))
    assert result.status == "ok", result.message
    err = np.hypot(*(result.q[:, :2] - result.q_ref[:, :2]).T)
    assert err.max() < 0.01


def test_random_routes_stay_in_their_corridor_at_their_radius():
    """Fifty random polylines (turns up to 160 deg, long enough legs): every point of each
    route lies on a leg or in the triangle of a corner, and no radius is below the minimum."""
    rng = np.random.default_rng(12)
    for _ in range(50):
        n = int(rng.integers(3, 7))
        heading = np.cumsum(np.concatenate([[rng.uniform(-np.pi, np.pi)],
                                            rng.uniform(-2.8, 2.8, n - 2)]))
        legs = rng.uniform(4.0, 8.0, n - 1)[:, None] * np.c_[np.cos(heading), np.sin(heading)]
        pts = np.vstack([[0.0, 0.0], np.cumsum(legs, axis=0)])
        radius = float(rng.uniform(0.2, 0.6))
        route = Route(pts, speed=0.5, min_radius=radius,
                      transition_length=float(rng.uniform(0.0, radius)))
        t = np.linspace(0.0, route.duration, 4001)
        p = route.position(t)
        inside = np.zeros(p.shape[0], dtype=bool)
        for i in range(1, n - 1):
            inside |= _in_triangle(p, pts[i - 1], pts[i], pts[i + 1], tol=1e-9)
        inside |= _on_segment(p, pts[0], pts[1], 1e-9) | _on_segment(p, pts[-2], pts[-1], 1e-9)
        assert inside.all(), (pts.tolist(), radius, p[~inside][:3])
        assert np.abs(route.curvature(t)).max() <= 1.0 / radius * (1 + 1e-12)


def test_pure_arcs_have_the_textbook_setback_and_join_the_legs():
    """transition_length = 0: a 90 deg corner is a quarter circle of radius R with setback
    R tan(45 deg) = R; with blends the corner leaves and rejoins the legs exactly there."""
    arcs = Route([[0, 0], [3, 0], [3, 3]], speed=0.2, min_radius=1.0, transition_length=0.0)
    assert arcs.corner_setbacks[1] == pytest.approx(1.0, rel=1e-13)
    t = np.linspace(0.0, arcs.duration, 5001)
    p = arcs.position(t)
    on_arc = (p[:, 0] > 2.0 + 1e-9) & (p[:, 1] < 1.0 - 1e-9)
    np.testing.assert_allclose(np.hypot(p[on_arc, 0] - 2.0, p[on_arc, 1] - 1.0), 1.0,
                               atol=1e-13)
    blended = Route([[0, 0], [3, 0], [3, 3]], speed=0.2, min_radius=1.0)
    e = blended.corner_setbacks[1]
    assert e > 1.0  # the blends need room beyond the arc's tangent points
    p = blended.position(np.linspace(0.0, blended.duration, 20001))
    before = p[:, 0] <= 3.0 - e
    after = p[:, 1] >= e
    assert np.abs(p[before, 1]).max() == 0.0 and np.abs(p[after, 0] - 3.0).max() < 1e-14
    assert np.all(before | after | ((p[:, 0] > 3.0 - e) & (p[:, 1] < e)))


def test_the_smooth_step_is_its_polynomial_to_the_last_bit():
    """The blend's Horner evaluation equals numpy's Polynomial of S, S', S'', S''' and the
    integral (and S is the septic of the docstring: S(0) = 0, S(1) = 1, ∫S = 1/2)."""
    from trailersim.paths import _speed

    x = np.random.default_rng(1).uniform(0.0, 1.0, 10_000)
    for order, poly in [(-1, _speed._S_INT), *enumerate(_speed._S)]:
        np.testing.assert_array_equal(_speed.smooth_step(x, order), poly(x))
        assert _speed.smooth_step(0.3, order) == poly(0.3)
    assert _speed.smooth_step(0.0, 0) == 0.0 and _speed.smooth_step(1.0, 0) == 1.0
    assert _speed.smooth_step(1.0, -1) == 0.5
