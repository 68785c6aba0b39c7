"""The active vehicle on the trailer's lattice (docs/planning.md §2, §6): ``HitchCascade`` drives
its trailer as a passive axle would move (w2 = v sin(φ − θ) / d, docs/reversing.md), so a route
planned for the trailer's axle K is one it can track; the planner searches both lattices for it
(``PlannerSettings.lattice``); the plan is written as ``planned.toml`` and run again."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from click.testing import CliRunner
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import trailersim as ts
from trailersim.cli import main
from trailersim.errors import SettingsError
from trailersim.files import load_scenario
from trailersim.files.plan import load_plan_file
from trailersim.geometry import vehicle_outlines
from trailersim.paths import Circle, StraightLine

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NOT_TIMED = 600.0  # as tests/test_planning.py: the plans' bound is the node cap, not the clock


def _narrowest_bay():
    spec = importlib.util.spec_from_file_location("narrowest_bay", EXAMPLES / "narrowest_bay.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _passive_theta(res, d: float) -> np.ndarray:
    """The trailer heading the passive model gives along the run's own tractor motion: θ̇ =
    v sin(φ − θ) / d (docs/model.md §2) with v(t), φ(t) the run's, integrated independently
    (scipy's RK45 on splines of them) *backwards* in time from the run's final θ — reversing, the
    constraint is unstable forwards in time and stable backwards (δθ̇ = −(v/d) cos β δθ)."""
    t, q, u = np.asarray(res.t), np.asarray(res.q), np.asarray(res.u)
    v, phi = CubicSpline(t, u[:, 0]), CubicSpline(t, q[:, 2])
    sol = solve_ivp(lambda s, z: [v(s) * math.sin(phi(s) - z[0]) / d], (t[-1], t[0]),
                    [q[-1, 3]], t_eval=t[::-1], rtol=1e-10, atol=1e-12, max_step=0.01)
    return sol.y[0][::-1]


@pytest.mark.parametrize("path", [StraightLine(speed=0.12).backwards(),
                                  Circle(radius=2.0, speed=0.12).backwards()],
                         ids=["straight", "circle"])
def test_hitch_cascade_moves_the_active_trailer_as_the_passive_model(path):
    """Reversing from the paper's initial error, the active vehicle under ``HitchCascade``: its
    trailer heading is the passive model's integrated along the run's own tractor motion, the
    commanded w2 the passive yaw rate of the configuration it was commanded at, and the run is
    the passive vehicle's under the same controller (other dynamics, the same kinematics)."""
    sc = ts.Scenario.paper(vehicle="active", path=path, duration=12.0)
    res = ts.simulate(sc, controller=ts.HitchCascade())
    assert res.status == "ok" and res.engine == "fast"
    d = sc.params.d
    q, u = np.asarray(res.q), np.asarray(res.u)
    # the trailer moves as a passive axle: after the torque layer's transient from the paper's
    # initial velocities (2 s), θ̇ = w2 within 1e-3 rad/s of v sin β / d (measured 2.0e-4 on the
    # straight, 4.2e-5 on the circle: the torque layer's tracking of a command held 10 ms)
    late = np.asarray(res.t) >= 2.0
    rate = np.abs(u[:, 2] - u[:, 0] * np.sin(q[:, 2] - q[:, 3]) / d)
    assert rate[late].max() < 1e-3
    theta = _passive_theta(res, d)
    assert np.abs(theta - q[:, 3])[late].max() < 2e-3  # measured 5.4e-4 and 9.1e-5 rad
    passive = ts.simulate(sc.replace(vehicle="passive"), controller=ts.HitchCascade())
    assert passive.status == "ok"
    gap = np.abs(np.asarray(passive.q) - q)
    # measured 3.0 mm and 0.012 rad on the straight, 1.2 mm and 0.005 rad on the circle
    assert gap[:, :2].max() < 5e-3 and gap[:, 2:].max() < 0.02


def test_hitch_cascade_on_the_active_vehicle_in_both_engines_alike():
    sc = ts.Scenario.paper(vehicle="active", path=Circle(radius=2.0, speed=0.12).backwards(),
                           duration=2.0)
    fast = ts.simulate(sc, controller=ts.HitchCascade())
    ref = ts.simulate(sc, controller=ts.HitchCascade(), engine="reference")
    assert fast.engine == "fast" and fast.status == ref.status == "ok"
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-9)


def test_the_lattice_setting_is_validated_in_one_line():
    with pytest.raises(SettingsError, match=r"PlannerSettings.lattice = 'kart' is invalid: give "
                                            r"'auto', 'tractor' or 'trailer'"):
        ts.PlannerSettings(lattice="kart")
    with pytest.raises(SettingsError, match="PlannerSettings.lattice = 1 is invalid"):
        ts.PlannerSettings(lattice=1)
    sc, req = load_plan_file(EXAMPLES / "plan_bay_reversal.toml")
    trailer = ts.PlannerSettings(lattice="trailer")
    for scenario, extra in ((sc, {"start_hitch": 0.2}),
                            (load_plan_file(EXAMPLES / "plan_bay_reversal_train.toml")[0], {})):
        with pytest.raises(SettingsError, match=r"lattice = 'trailer' is invalid for this "
                                                r"request.*give 'auto' or 'tractor'") as err:
            ts.plan(scenario, **{**req, **extra}, settings=trailer)
        assert "\n" not in str(err.value)


def _clearance(plan, sc) -> float:
    """The planned bodies' smallest distance to the site, by shapely on the geometry module's
    outlines (not the planner's checker)."""
    placed = vehicle_outlines(plan.configurations, sc.params.d, sc.vehicle_geometry)
    polys = shapely.polygons(np.concatenate(list(placed.values())))
    return min(float(shapely.distance(polys, o.geometry).min()) for o in sc.site.obstacles)


def test_the_active_vehicle_reverses_into_a_bay_from_a_narrow_aisle():
    """The narrowest-bay example's site with a 0.7 m aisle (the tractor's lattice reverses into
    the bay from 1.1 m at the narrowest, docs/planning.md §8): the active vehicle plans on the
    trailer's lattice, its bodies clear of the site (shapely), and executes to the goal."""
    nb = _narrowest_bay()
    sc = ts.Scenario(vehicle="active", site=nb.bay_site(0.25, 0.7))
    start = [0.0, -0.3 + 0.7 * 0.7 / 1.3, 0.0]
    plan = ts.plan(sc, start=start, goal=nb.GOALS["reverse"], time_limit=NOT_TIMED)
    assert plan.status == "ok" and plan.mode == "trailer" and plan.lattice == "trailer"
    assert plan.stats["lattices"]["trailer"]["status"] == "ok"
    assert plan.route.directions[-1] == "reverse"
    clearance = _clearance(plan, sc)
    assert clearance >= sc.site.margin
    assert clearance == pytest.approx(plan.min_clearance_m, abs=1e-9)
    ran = plan.execute()
    assert ran.status == "ok"
    assert ran.final_position_error_m < 0.05 and abs(ran.final_heading_error_rad) < math.radians(5)
    assert ran.min_clearance_m >= 0.01
    # the search interleaved with the tractor's is the trailer lattice's own: the same route
    alone = ts.plan(sc, start=start, goal=nb.GOALS["reverse"], time_limit=NOT_TIMED,
                    settings=ts.PlannerSettings(lattice="trailer"))
    assert alone.route.points == plan.route.points
    assert alone.stats["expanded"] == plan.stats["expanded"]
    # and it is the passive vehicle's route: the same lattice, bodies and site
    passive = ts.plan(sc.replace(vehicle="passive"), start=start, goal=nb.GOALS["reverse"],
                      time_limit=NOT_TIMED)
    assert passive.mode == "trailer" and passive.route.points == plan.route.points


def test_an_active_trailer_plan_as_planned_toml_runs_the_same(tmp_path):
    """``trailersim plan --run`` of the bay reversal (the active vehicle; its trailer's lattice
    finds the route first): plan.json names the lattice, planned.toml names the cascade with its
    feedforward, and read back it gives the plan's own run to 1e-9."""
    out = tmp_path / "bay"
    src = EXAMPLES / "plan_bay_reversal.toml"
    r = CliRunner().invoke(main, ["plan", str(src), "--out", str(out), "--run"])
    assert r.exit_code == 0, r.output
    data = json.loads((out / "plan.json").read_text())
    assert data["vehicle"] == "active" and data["lattice"] == data["mode"] == "trailer"
    assert data["controller"] == "hitch_cascade" and data["executed"]["status"] == "ok"
    assert set(data["stats"]["lattices"]) == {"tractor", "trailer"}
    loaded = load_scenario(out / "planned.toml")
    assert loaded.controller.kind == "hitch_cascade"
    assert loaded.controller.settings.hitch_rate_feedforward
    sc, req = load_plan_file(src)
    plan = ts.plan(sc, **{**req, "time_limit": NOT_TIMED})
    a, b = ts.simulate(loaded), ts.simulate(plan.scenario())
    assert a.status == b.status == "ok"
    np.testing.assert_allclose(a.q, b.q, atol=1e-9, rtol=0)
    assert _clearance(plan, sc) >= sc.site.margin


def test_a_scenario_naming_a_controller_that_tracks_p_keeps_the_tractors_lattice():
    """A plan file's ``[controller] kind = "corridor"`` (a kind that tracks P at eq. 14) keeps
    the routes that kind drives under "auto"; asked for the trailer's lattice, the plan's
    controller is the reversing cascade, over the file's sliding-mode layer."""
    from trailersim.control.registry import ControllerSpec

    sc, req = load_plan_file(EXAMPLES / "plan_bay_reversal.toml")
    corridor = sc.replace(controller=ControllerSpec("corridor"))
    plan = ts.plan(corridor, **{**req, "time_limit": NOT_TIMED})
    assert plan.status == "ok" and plan.mode == "steered" and "lattices" not in plan.stats
    assert plan.scenario().controller.kind == "corridor"
    forced = ts.plan(corridor, **{**req, "time_limit": NOT_TIMED},
                     settings=ts.PlannerSettings(lattice="trailer"))
    assert forced.mode == "trailer" and forced.scenario().controller.kind == "hitch_cascade"
    assert forced.scenario().controller.smc == corridor.controller.smc
