"""The planner (docs/planning.md): routes to a goal through a site, checked independently of the
planner's own bookkeeping, driven closed loop, written to files and read back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from click.testing import CliRunner

import trailersim as ts
from trailersim.cli import main
from trailersim.errors import SettingsError
from trailersim.files import load_scenario
from trailersim.files.plan import load_plan_file
from trailersim.geometry import vehicle_outlines
from trailersim.geometry.site import Site

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
# the wall-clock limit of searches whose assertions are about the plan, not its speed: a loaded
# machine (or a cold compilation cache, whose compiling counts against the limit) must not turn
# them into timeouts; their bound is the node cap, their speed is benchmarks/plan_speed.py's figure
NOT_TIMED = 600.0


def _untimed(req):
    return {**req, "time_limit": NOT_TIMED}


def _box(name, x0, y0, x1, y1, kind="wall"):
    return {"name": name, "kind": kind, "polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


@pytest.fixture(scope="module")
def bay():
    """The active vehicle's bay reversal on the tractor's lattice (P on the route, the trailer at
    eq. 14); by default it plans on the trailer's (tests/test_planning_active_trailer.py)."""
    sc, req = load_plan_file(EXAMPLES / "plan_bay_reversal.toml")
    req = {**req, "settings": ts.PlannerSettings(lattice="tractor")}
    plan = ts.plan(sc, **_untimed(req))
    assert plan.mode == "steered"
    return sc, req, plan


def _independent_clearance(plan, scenario):
    """The smallest distance of any outline at the planned configurations to any obstacle,
    with shapely on the geometry module's outlines (not the planner's checker)."""
    q = plan.configurations
    placed = vehicle_outlines(q, scenario.params.d, scenario.vehicle_geometry)
    polys = shapely.polygons(np.concatenate(list(placed.values())))
    return min(float(shapely.distance(polys, o.geometry).min()) for o in scenario.site.obstacles)


def test_bay_reversal_plan_is_ok_and_its_bodies_keep_the_margin(bay):
    sc, req, plan = bay
    assert plan.status == "ok", plan.message
    assert plan.planning_time_s <= NOT_TIMED
    assert plan.cusps >= 1 and plan.length_m > 1.0
    # the route is driven into the bay in reverse, and ends at the goal exactly
    assert plan.route.directions[-1] == "reverse"
    end = plan.route.evaluate(plan.route.duration)[0]
    assert np.hypot(*(end - plan.goal[:2])) < 1e-9
    assert abs(ts.model.wrap_angle(plan.route.heading(plan.route.duration) - plan.goal[2])) < 1e-9
    # sampled every 5 mm of route; the bodies never come nearer than the margin
    assert np.max(np.hypot(*np.diff(plan.configurations[:, :2], axis=0).T)) <= 0.0051
    clearance = _independent_clearance(plan, sc)
    assert clearance >= sc.site.margin
    assert clearance == pytest.approx(plan.min_clearance_m, abs=1e-9)


def test_planned_trailer_is_the_reference_planners(bay):
    """The planner places a steered trailer at eq. 14's angle: the same as the package's paper
    planner on the route (a second implementation), through the cusp."""
    sc, _, plan = bay
    ref = plan.scenario().make_reference()
    theta_ref = ref.at(plan.times[1:-1]).q[:, 3]
    err = ts.model.wrap_angle(plan.configurations[1:-1, 3] - theta_ref)
    assert np.max(np.abs(err)) < 1e-4


def test_bay_reversal_executed_closed_loop_reaches_the_goal(bay):
    sc, _, plan = bay
    ran = plan.execute()
    assert ran.status == "ok"
    assert ran.final_position_error_m < 0.05
    assert abs(ran.final_heading_error_rad) < math.radians(5)
    assert ran.min_clearance_m >= 0.01


def test_turnaround_at_the_closed_end_of_an_aisle():
    sc, req = load_plan_file(EXAMPLES / "plan_turnaround.toml")
    plan = ts.plan(sc, **_untimed(req))
    assert plan.status == "ok", plan.message
    assert plan.cusps >= 1
    assert _independent_clearance(plan, sc) >= sc.site.margin
    ran = plan.execute()
    assert ran.status == "ok" and ran.final_position_error_m < 0.05
    assert abs(ran.final_heading_error_rad) < math.radians(5) and ran.min_clearance_m >= 0.01


def _constraint_residual(plan, d):
    """The passive trailer's no-slip constraint dθ/dσ = sin(φ − θ)/d along the planned
    configurations (σ the distance P runs along the tractor's heading), by finite differences:
    the largest |dθ/dσ − sin β / d| [1/m] and the largest |β| [rad]."""
    q = plan.configurations
    beta = ts.model.wrap_angle(q[:, 2] - q[:, 3])
    dp = np.diff(q[:, :2], axis=0)
    heading = 0.5 * (q[1:, 2] + q[:-1, 2])
    dsigma = dp[:, 0] * np.cos(heading) + dp[:, 1] * np.sin(heading)
    moving = np.abs(dsigma) > 1e-6  # the samples at a cusp coincide
    dtheta = np.diff(q[:, 3])[moving] / dsigma[moving]
    mid = np.sin(0.5 * (beta[1:] + beta[:-1]))[moving] / d
    return np.abs(dtheta - mid).max(), np.abs(beta).max()


def test_passive_plan_obeys_the_trailer_constraint_and_the_hitch_limit():
    """A passive trailer's planned heading satisfies its no-slip constraint along the route,
    dθ/dσ = sin(φ − θ)/d (checked by finite differences), within the planning hitch limit: the
    trailer's route (its flat output) with straight hitches at both ends; with a bent start hitch
    the lattice moves P and integrates the trailer's constraint instead (the base controller)."""
    site = Site(obstacles=[_box("north", -0.5, 1.5, 3.5, 1.6), _box("south", -0.5, -1.6, 3.5,
                                                                     -1.5)], margin=0.01)
    sc = ts.Scenario(vehicle="passive", site=site)
    plan = ts.plan(sc, start=[0.0, 0.0, 0.0], goal=[2.5, 0.8, 0.0], time_limit=NOT_TIMED)
    assert plan.status == "ok", plan.message
    assert plan.mode == "trailer"
    residual, worst = _constraint_residual(plan, sc.params.d)
    assert residual < 2e-3 and worst <= plan.settings.hitch_limit
    # the trailer axle K drives the route's geometry: on it wherever it is within a run
    q = plan.configurations
    K = q[:, :2] - sc.params.d * np.column_stack([np.cos(q[:, 3]), np.sin(q[:, 3])])
    dense = plan.route.evaluate(np.linspace(0.0, plan.route.duration, 20_001))[:, 0]
    line = shapely.LineString(dense)
    inside = K[(K[:, 0] > dense[0, 0]) & (K[:, 0] < dense[-1, 0])]
    assert max(line.distance(shapely.Point(k)) for k in inside[::10]) < 1e-6
    spec = plan.scenario().controller
    assert spec.kind == "hitch_cascade" and spec.settings.hitch_rate_feedforward
    assert _independent_clearance(plan, sc) >= sc.site.margin
    bent = ts.plan(sc, start=[0.0, 0.0, 0.0], start_hitch=0.2, goal=[2.5, 0.8, 0.0],
                   time_limit=NOT_TIMED)
    assert bent.status == "ok" and bent.mode == "integrated", bent.message
    residual, worst = _constraint_residual(bent, sc.params.d)
    assert residual < 2e-3 and worst <= plan.settings.hitch_limit
    assert abs(ts.model.wrap_angle(bent.configurations[0, 2] - bent.configurations[0, 3])
               - 0.2) < 1e-12
    assert bent.scenario().controller.kind == "paper"


def test_the_passive_vehicle_reverses_its_trailer_into_the_bay():
    """The bay reversal for the passive vehicle: its trailer's route goes in reverse into the
    bay, the bodies keep the margin (shapely on the planned configurations), and the reversing
    cascade drives it closed loop to the goal."""
    sc, req = load_plan_file(EXAMPLES / "plan_bay_reversal.toml")
    sc = sc.replace(vehicle="passive")
    plan = ts.plan(sc, **_untimed(req))
    assert plan.status == "ok" and plan.mode == "trailer", plan.message
    assert plan.route.directions[-1] == "reverse" and plan.cusps >= 1
    end = plan.configurations[-1]
    assert np.hypot(*(end[:2] - plan.goal[:2])) < 1e-9 and abs(end[2] - end[3]) < 1e-12
    clearance = _independent_clearance(plan, sc)
    assert clearance >= sc.site.margin
    assert clearance == pytest.approx(plan.min_clearance_m, abs=1e-9)
    ran = plan.execute()
    assert ran.status == "ok"
    assert ran.final_position_error_m < 0.02  # measured 3.1 mm
    assert abs(ran.final_heading_error_rad) < math.radians(1)  # measured 0.02 deg
    assert ran.min_clearance_m >= 0.01  # measured 4.4 cm, the plan's 4.6 cm


def test_an_enclosed_goal_gives_no_path_within_the_limit():
    """The goal lies in a pen walled on every side (a polygon with a hole)."""
    pen = {"name": "pen", "kind": "wall",
           "polygon": [[2.0, 0.0], [3.4, 0.0], [3.4, 1.4], [2.0, 1.4]],
           "holes": [[[2.1, 0.1], [3.3, 0.1], [3.3, 1.3], [2.1, 1.3]]]}
    site = Site(obstacles=[_box("south", -1.0, -1.0, 4.0, -0.9), _box("north", -1.0, 1.9, 4.0,
                                                                      2.0), pen])
    sc = ts.Scenario(vehicle="active", site=site)
    plan = ts.plan(sc, start=[0.0, 0.5, 0.0], goal=[2.7, 0.7, 0.0], time_limit=NOT_TIMED)
    # "no_path", not "timeout": the search ran out of states, not of time
    assert plan.status == "no_path" and plan.route is None
    with pytest.raises(SettingsError, match="no route"):
        plan.scenario()


def test_a_hard_problem_stops_at_the_time_limit():
    sc, req = load_plan_file(EXAMPLES / "plan_turnaround.toml")
    plan = ts.plan(sc, **{**req, "time_limit": 0.2})
    assert plan.status == "timeout"
    # the kernels' loading (a compilation, with a stale cache) is outside the limit
    assert plan.planning_time_s - plan.stats["kernel_loading_s"] < 0.2 + 0.5


@pytest.mark.parametrize(("change", "match"), [
    ({"start": [2.95, 0.0, 0.0]}, r"start = .*overlaps wall 'end wall'"),
    ({"goal": [9.0, 0.0, 0.0]}, r"goal = .*outside the site's extent"),
    ({"start": [1.0, 0.0]}, r"start = \[1.0, 0.0\] is invalid: give three finite numbers"),
    ({"goal": [1.0, float("nan"), 0.0]}, r"goal = .* is invalid: give three finite numbers"),
    ({"time_limit": 0.0}, r"time_limit = 0.0 is invalid: give a finite number of seconds > 0"),
    ({"time_limit": -1}, r"time_limit = -1 is invalid"),
    ({"goal_tolerance": [0.0, 0.1]}, r"goal_tolerance"),
    ({"start_hitch": [0.1, 0.2]}, r"start_hitch = \[0.1, 0.2\] is invalid: give 1 hitch"),
    ({"goal_hitch": 0.2}, r"goal_hitch = \[0.2\] is invalid for steered carts"),
])
def test_bad_requests_are_refused_in_one_line_before_any_search(change, match):
    sc, req = load_plan_file(EXAMPLES / "plan_turnaround.toml")
    with pytest.raises(SettingsError, match=match) as err:
        ts.plan(sc, **{**req, **change})
    assert "\n" not in str(err.value)


DOCK = """
vehicle = "active"

[plan]
start = [0.5, 0.0, 0.0]
goal = [0.0, -0.8, 1.5707963267948966]
time_limit = 600

[site]
margin = 0.01

[[site.obstacles]]
name = "yard"
kind = "wall"
polygon = [[-0.8, -1.6], [2.6, -1.6], [2.6, 0.9], [-0.8, 0.9]]
holes = [[[-0.7, -1.5], [2.5, -1.5], [2.5, 0.8], [-0.7, 0.8]]]
"""


def test_cli_plan_writes_a_planned_scenario_that_runs_the_same(tmp_path):
    src = tmp_path / "dock.toml"
    src.write_text(DOCK)
    out = tmp_path / "dock"
    r = CliRunner().invoke(main, ["plan", str(src), "--out", str(out), "--run"])
    assert r.exit_code == 0, r.output
    data = json.loads((out / "plan.json").read_text())
    assert data["status"] == "ok" and data["route"]["directions"][-1] == "reverse"
    assert data["executed"]["status"] == "ok"
    assert data["executed"]["final_position_error_m"] < 0.05
    assert data["executed"]["min_clearance_m"] >= 0.01
    assert (out / "plan.png").stat().st_size > 0 and (out / "run" / "metrics.json").is_file()
    # planned.toml read back gives the same run as the plan's own scenario
    sc, req = load_plan_file(src)
    plan = ts.plan(sc, **_untimed(req))
    a = ts.simulate(load_scenario(out / "planned.toml"))
    b = ts.simulate(plan.scenario())
    assert a.status == b.status == "ok"
    np.testing.assert_allclose(a.q, b.q, atol=1e-9, rtol=0)


def test_cli_plan_exit_codes(tmp_path):
    text = (EXAMPLES / "plan_turnaround.toml").read_text()
    wall = tmp_path / "wall.toml"
    wall.write_text(text.replace("start = [2.0, 0.0, 0.0]", "start = [2.95, 0.0, 0.0]"))
    r = CliRunner().invoke(main, ["plan", str(wall), "--out", str(tmp_path / "a")])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "overlaps wall 'end wall'" in lines[0] and "start" in lines[0]
    zero = tmp_path / "zero.toml"
    zero.write_text(text.replace("time_limit = 10.0", "time_limit = 0"))
    r = CliRunner().invoke(main, ["plan", str(zero), "--out", str(tmp_path / "b")])
    assert r.exit_code == 2 and "time_limit = 0 is invalid" in r.output
    assert len(r.output.strip().splitlines()) == 1
    typo = tmp_path / "typo.toml"
    typo.write_text(text.replace("time_limit = 10.0", "time_limt = 10.0"))
    r = CliRunner().invoke(main, ["plan", str(typo), "--out", str(tmp_path / "c")])
    assert r.exit_code == 2 and "did you mean 'time_limit'" in r.output
    enclosed = tmp_path / "enclosed.toml"
    end_wall = "polygon = [[3.0, -0.50], [3.1, -0.50], [3.1, 0.50], [3.0, 0.50]]"
    assert end_wall in text
    enclosed.write_text(text.replace(end_wall, end_wall + '\n\n[[site.obstacles]]\nname = '
                                     '"gate"\nkind = "wall"\npolygon = [[2.0, -0.50], '
                                     '[2.1, -0.50], [2.1, 0.50], [2.0, 0.50]]')
                        .replace("goal = [1.5, 0.0, 3.141592653589793]",
                                 "goal = [2.75, 0.0, 0.0]")
                        .replace("start = [2.0, 0.0, 0.0]", "start = [1.0, 0.0, 0.0]"))
    r = CliRunner().invoke(main, ["plan", str(enclosed), "--out", str(tmp_path / "d")])
    assert r.exit_code == 1, r.output
    assert json.loads((tmp_path / "d" / "plan.json").read_text())["status"] == "no_path"


def test_a_train_of_two_reverses_into_a_bay():
    sc, req = load_plan_file(EXAMPLES / "plan_bay_reversal_train.toml")
    assert sc.model.n_trailers == 2
    plan = ts.plan(sc, **_untimed(req))
    assert plan.status == "ok", plan.message
    assert plan.configurations.shape[1] == 5 and plan.cusps >= 1
    q = plan.configurations
    placed = vehicle_outlines(q, sc.model.hitch_lengths, sc.vehicle_geometry)
    polys = shapely.polygons(np.concatenate(list(placed.values())))
    assert min(float(shapely.distance(polys, o.geometry).min())
               for o in sc.site.obstacles) >= sc.site.margin
    ran = plan.execute()
    assert ran.status == "ok" and ran.final_position_error_m < 0.05
    assert abs(ran.final_heading_error_rad) < math.radians(5) and ran.min_clearance_m >= 0.01


def test_the_compiled_stages_match_their_readable_twins():
    """The numba kernels against the NumPy forms: the passive hitch of a train along the
    lattice, and the site check's verdicts on random configurations near the walls."""
    from trailersim.geometry import VehicleLayout
    from trailersim.planning._kernels import passive_hitch
    from trailersim.planning.collision import SiteChecker
    from trailersim.planning.primitives import Primitive, hitch_along

    d = np.array([0.4, 0.3])
    prims = [Primitive.make(k * math.pi / 8, 0.1, g, 0.4, 0.2) for g in (1.0, -1.0)
             for k in (0, 1, -2, 4)]
    L = max(p.xy.shape[0] for p in prims)
    kappa, ds = np.zeros((len(prims), L)), np.zeros((len(prims), L))
    for i, p in enumerate(prims):
        kappa[i, : p.kappa.size], ds[i, : p.ds.size] = p.kappa, p.ds
    beta0 = np.array([0.2, -0.1])
    fast = passive_hitch(kappa, ds, np.array([p.gear for p in prims]), d, beta0)
    for i, p in enumerate(prims):
        slow = hitch_along(p.kappa, p.ds, p.gear, d, False, beta0)
        np.testing.assert_allclose(fast[i, : p.kappa.size], slow, atol=1e-12)
    sc, _ = load_plan_file(EXAMPLES / "plan_turnaround.toml")
    layout = VehicleLayout.for_scenario(sc)
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(0.0, 3.0, 400), rng.uniform(-0.45, 0.45, 400),
                         rng.uniform(-np.pi, np.pi, 400)])
    q = np.column_stack([q, q[:, 2] + rng.uniform(-0.5, 0.5, 400)])
    seg = np.arange(400)
    kw = {"site": sc.site, "layout": layout, "extent": sc.site.bounds(), "buffer": 0.005}
    a = SiteChecker(**kw, compiled=True).free_segments(q, seg, 400)
    b = SiteChecker(**kw, compiled=False).free_segments(q, seg, 400)
    np.testing.assert_array_equal(a, b)
    placed = layout.place(q)
    union = shapely.union_all(sc.site.geometries())
    dist = np.min([shapely.distance(shapely.polygons(c), union) for c in placed.values()], axis=0)
    exact = dist >= 0.015
    inside = SiteChecker(**kw).inside_extent(q)
    np.testing.assert_array_equal(a, exact & inside)
    assert 50 < a.sum() < 350  # both verdicts occur
    # a sweep (configurations in a state's frame, in 200 segments) placed at states: one
    # compiled call with its early exits, the verdicts of the placed configurations
    checker = SiteChecker(**kw)
    rel = q - np.array([1.5, 0.0, 0.0, 0.0])
    seg = np.arange(400) // 2
    sweep = checker.sweep(rel, seg, 200)
    verdicts = []
    for pose in rng.uniform([1.2, -0.05, -0.1], [1.8, 0.05, 0.1], (20, 3)):
        placed = checker.place(rel, pose)
        verdicts.append(checker.free_at(sweep, pose))
        np.testing.assert_array_equal(verdicts[-1], checker.free_segments(placed, seg, 200))
    assert 0.05 < np.mean(verdicts) < 0.95
    # the field's exact distances (compiled) against shapely's; the screened clearance
    from trailersim.planning.collision import min_clearance, point_distances

    x, y = rng.uniform(-0.6, 3.2, 2000), rng.uniform(-0.7, 0.7, 2000)
    np.testing.assert_allclose(point_distances(x, y, sc.site.geometries(), union),
                               shapely.distance(shapely.points(x, y), union), atol=1e-12)
    clear = q[a]
    assert min_clearance(sc.site, layout, clear, checker) == min_clearance(sc.site, layout,
                                                                           clear)


def test_trailersim_run_refuses_a_plan_file_in_one_line(tmp_path):
    r = CliRunner().invoke(main, ["run", str(EXAMPLES / "plan_turnaround.toml"), "--out",
                                  str(tmp_path / "o")])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "trailersim plan" in lines[0]


def test_the_node_cap_bounds_the_search_and_the_plan_serialises(tmp_path):
    sc, req = load_plan_file(EXAMPLES / "plan_turnaround.toml")
    capped = ts.plan(sc, **req, settings=ts.PlannerSettings(max_nodes=50))
    assert capped.status == "no_path" and capped.stats["capped"]
    assert capped.stats["generated"] <= 50 and "node cap" in capped.message
    data = json.loads(capped.to_json())
    assert data["status"] == "no_path" and data["route"] is None
    with pytest.raises(SettingsError, match="PlannerSettings.max_nodes = 0 is invalid"):
        ts.PlannerSettings(max_nodes=0)
    with pytest.raises(SettingsError, match="PlannerSettings.turns"):
        ts.PlannerSettings(turns=(9,))


@pytest.mark.parametrize("vehicle", ["active", "passive"])
def test_smoothing_shortens_the_route_within_its_bounds(bay, vehicle):
    """The smoothed bay reversal against the search's: not longer, the same runs and cusps, at
    the goal, its bodies keeping the margin (shapely, independently), every corner within the
    route's curvature bound and the hitch within its planned bound (eq. 14's for the active
    trailer, arctan(d c) for the passive trailer's route)."""
    sc, req, found = bay
    if vehicle == "passive":
        sc = sc.replace(vehicle="passive")
        req = {**req, "settings": ts.PlannerSettings()}  # its own lattice: the trailer's
        found = ts.plan(sc, **_untimed(req))
    plan = ts.plan(sc, **_untimed(req), smooth=True)
    assert found.status == plan.status == "ok", plan.message
    info = plan.stats["smoothing"]
    assert info["accepted"] >= 1 and info["cost_after"] < info["cost_before"]
    assert plan.length_m < found.length_m
    assert plan.stats["unsmoothed_length_m"] == pytest.approx(found.length_m, abs=1e-9)
    runs = [d for i, d in enumerate(plan.route.directions)
            if i == 0 or d != plan.route.directions[i - 1]]
    assert runs == [d for i, d in enumerate(found.route.directions)
                    if i == 0 or d != found.route.directions[i - 1]]
    route = plan.route
    assert np.hypot(*(route.evaluate(route.duration)[0] - plan.goal[:2])) < 1e-9
    assert abs(ts.model.wrap_angle(route.heading(route.duration) - plan.goal[2])) < 1e-6
    clearance = _independent_clearance(plan, sc)
    assert clearance >= sc.site.margin
    t = np.linspace(0.0, route.duration, 20_001)
    assert np.abs(route.curvature(t)).max() <= 1.0 / plan.settings.min_radius + 1e-9
    beta = np.abs(ts.model.wrap_angle(plan.configurations[:, 2] - plan.configurations[:, 3]))
    d, R = sc.params.d, plan.settings.min_radius
    bound = math.asin(d / (2 * R)) if vehicle == "active" else math.atan(d / R)
    assert beta.max() <= bound + 1e-6
    if vehicle == "passive":
        residual, _ = _constraint_residual(plan, d)
        assert residual < 2e-3


def test_smoothing_without_casadi_is_refused_in_one_line(monkeypatch):
    import sys

    sc, req = load_plan_file(EXAMPLES / "plan_turnaround.toml")
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(SettingsError, match=r"smooth = true needs CasADi.*trailersim\[smooth\]"):
        ts.plan(sc, **req, smooth=True)
    with pytest.raises(SettingsError, match="smooth = 'yes' is invalid"):
        ts.plan(sc, **req, smooth="yes")
