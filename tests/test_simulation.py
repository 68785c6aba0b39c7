"""The closed loop (Fig. 4) and the paper's experiment (Section 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trailersim.control.mpc import MPCSettings
from trailersim.control.smc import SMCSettings
from trailersim.errors import SettingsError
from trailersim.experiments.paper import run_paper
from trailersim.model import wrap_angle
from trailersim.paths import Circle
from trailersim.sim import Scenario, simulate
from trailersim.sim.disturbance import NoDisturbance, PaperDisturbance


@pytest.fixture(scope="module")
def paper_run():
    """The full experiment, both vehicles, 80 s each (run once for this module)."""
    return run_paper(seed=0)


def test_paper_experiment_converges(paper_run):
    for res in (paper_run.active, paper_run.passive):
        assert res.ok, res.message
        m = res.metrics()
        # tractor posture errors vanish: final 10 s RMS position error below 5 mm
        assert m["final_window_rms"]["x1"] < 5e-3
        assert m["final_window_rms"]["y1"] < 5e-3
        assert m["final_window_rms"]["phi"] < 5e-3
        # from an initial error of 0.45 m
        assert math.hypot(*res.qe[0, :2]) == pytest.approx(math.hypot(0.4, 0.2))
    ma = paper_run.metrics["active"]
    assert ma["final_window_rms"]["theta"] < 5e-3


def test_active_articulation_keeps_the_trailer_on_the_path(paper_run):
    """The paper's qualitative claim: the trailer index and the swept path are far smaller with
    active articulation (docs/model.md §11.4: the tractors track almost identically)."""
    ma, mp = paper_run.metrics["active"], paper_run.metrics["passive"]
    for reading in ("signed_area", "iae"):
        assert ma[reading]["er"] < 0.5 * mp[reading]["er"]
    assert ma["swept_path_width_m"] < 0.7 * mp["swept_path_width_m"]
    assert ma["max_trailer_offset_m"] < 0.5 * mp["max_trailer_offset_m"]
    # the tractors' indices agree within a few percent
    assert ma["iae"]["ef"] == pytest.approx(mp["iae"]["ef"], rel=0.05)


def test_constraints_hold_at_every_step(paper_run):
    s = MPCSettings()
    for res in (paper_run.active, paper_run.passive):
        m = res.ubar.shape[1]
        assert np.all(res.qp_ok)
        assert np.all(res.ubar >= np.array(s.ubar_min[:m]) - 1e-9)
        assert np.all(res.ubar <= np.array(s.ubar_max[:m]) + 1e-9)
        assert np.all(res.dubar >= np.array(s.dubar_min[:m]) - 1e-9)
        assert np.all(res.dubar <= np.array(s.dubar_max[:m]) + 1e-9)


def test_metrics_have_the_documented_shape(paper_run):
    keys = {"x1", "y1", "phi", "x2", "y2", "theta", "v", "w1", "w2", "ef", "er", "em"}
    for vehicle in ("active", "passive"):
        m = paper_run.metrics[vehicle]
        assert keys <= set(m["signed_area"]) and keys <= set(m["iae"])
        assert set(m["em_smc"]) == {"signed_area", "iae"}
        n = 3 if vehicle == "active" else 2
        assert len(m["max_abs_ubar"]) == n and len(m["peak_torque_Nm"]) == n
        assert {"solves", "failures", "median_solve_us"} <= set(m["qp"])
        assert m["qp"]["solves"] == 800
        # the indices are the weighted sums of eq. 48-49
        a = m["iae"]
        assert a["ef"] == pytest.approx(100 * a["x1"] + 100 * a["y1"] + 10 * a["phi"])
        assert a["em"] == pytest.approx(100 * (a["v"] + a["w1"] + a["w2"]))
    assert "natural" in paper_run.metrics["passive"]
    # the signed area of the SMC's own error is small by construction of the PI surface
    assert paper_run.metrics["active"]["em_smc"]["signed_area"] < 0.2 * paper_run.metrics[
        "active"]["em_smc"]["iae"]


def test_same_seed_same_numbers_other_seed_other_numbers():
    sc = Scenario.paper(duration=3.0, disturbance=PaperDisturbance(start=0.5, end=2.5))
    a, b = simulate(sc), simulate(sc)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    c = simulate(sc.replace(seed=1))
    assert not np.array_equal(a.q, c.q)


def test_known_disturbance_is_cancelled_exactly():
    """docs/model.md §11.1: with τ̂d = τd the closed-loop states are those without the
    disturbance."""
    base = Scenario.paper(duration=6.0, smc=SMCSettings(known_disturbance=True),
                          disturbance=PaperDisturbance(start=1.0, end=4.0))
    with_d = simulate(base)
    without = simulate(base.replace(disturbance=NoDisturbance()))
    assert np.max(np.abs(with_d.tau_d)) > 0.1
    np.testing.assert_allclose(with_d.q, without.q, atol=1e-12)
    np.testing.assert_allclose(with_d.u, without.u, atol=1e-12)
    # unknown to the controller, the same disturbance does move the vehicle
    unknown = simulate(base.replace(smc=SMCSettings()))
    assert np.max(np.abs(unknown.u - without.u)) > 1e-4


def test_step_halving_changes_the_indices_by_less_than_one_percent():
    sc = Scenario.paper(duration=20.0, disturbance=PaperDisturbance(start=8.0, end=14.0))
    coarse = simulate(sc).metrics(transient=10.0)
    fine = simulate(sc.replace(plant_step=5e-4)).metrics(transient=10.0)
    for reading in ("signed_area", "iae"):
        for k in ("ef", "er", "em"):
            assert fine[reading][k] == pytest.approx(coarse[reading][k], rel=0.01), (reading, k)


def test_forced_solver_failure_is_survived_and_counted():
    sc = Scenario.paper(duration=3.0)
    res = simulate(sc, fail_mpc_at={5, 6, 7, 20})
    assert res.ok
    assert int(np.sum(~res.qp_ok)) == 4
    assert list(res.qp_fallback[[5, 6, 7, 20]]) == ["shifted_plan"] * 4
    m = res.metrics()
    assert m["qp"]["failures"] == 4 and m["qp"]["fallbacks"] == 4


def test_persistent_solver_failure_ends_the_run_with_partial_result():
    sc = Scenario.paper(duration=5.0)
    res = simulate(sc, fail_mpc_at=set(range(10, 50)))
    assert res.status == "solver_failed" and "failed" in res.message
    assert 1.0 < res.t[-1] < 3.0  # kept up to the failure
    assert np.all(np.isfinite(res.q))


def test_divergence_is_reported_with_partial_result():
    sc = Scenario.paper(duration=5.0, divergence_bound=0.3)  # initial error 0.447 m
    res = simulate(sc)
    assert res.status == "diverged" and "divergence_bound" in res.message
    assert res.t.size >= 1 and np.all(np.isfinite(res.q))


def test_circle_steady_state_hitch_angles():
    """docs/model.md §11.5: on a circle of radius R the active hitch angle settles at
    arcsin(d/2R), the passive one at arcsin(d/R)."""
    R, d = 1.0, 0.4
    path = Circle(radius=R, speed=0.15)
    for vehicle, want in (("active", math.asin(d / (2 * R))), ("passive", math.asin(d / R))):
        sc = Scenario(vehicle=vehicle, path=path, duration=40.0, disturbance=NoDisturbance(),
                      initial_error=(0.0, 0.0, 0.0, 0.0))
        res = simulate(sc)
        assert res.ok
        hitch = res.q[-1000:, 2] - res.q[-1000:, 3]
        assert np.mean(hitch) == pytest.approx(want, abs=2e-3), vehicle


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle(np.array([3 * math.pi, -math.pi, 0.5])),
                               [math.pi, math.pi, 0.5])


@pytest.mark.parametrize(
    "change, field",
    [({"vehicle": "truck"}, "vehicle"), ({"duration": -1.0}, "duration"),
     ({"plant_step": 0.03}, "plant_step"), ({"initial_error": (0, 0)}, "initial_error"),
     ({"seed": -1}, "seed"), ({"planner": "magic"}, "planner"), ({"durtion": 3}, "durtion")],
)
def test_bad_scenarios_are_refused(change, field):
    with pytest.raises(SettingsError) as err:
        Scenario.paper(**change)
    assert field in str(err.value)


def test_a_run_longer_than_its_route_says_so():
    """Past the last waypoint the reference runs on straight; the run warns
    and its message says so, and a run that stops at the route's end does not."""
    import warnings

    from trailersim.errors import TrailersimWarning
    from trailersim.paths import Waypoints

    route = Waypoints([[0, 0], [2, 0], [3, 1], [3, 3]], speed=0.2)
    sc = Scenario.paper(path=route, planner="exact", duration=route.duration + 3.0)
    with pytest.warns(TrailersimWarning, match=r"runs 3 s past the end of its path"):
        res = simulate(sc)
    assert res.status == "ok" and "past the end of its path" in res.message
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrailersimWarning)
        res = simulate(sc.replace(duration=route.duration))
    assert res.message == "completed"


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_progress_is_reported_up_to_the_end(engine):
    """A long run can show progress; the reports are monotone and the last one
    is the end of the run."""
    calls = []
    sc = Scenario.paper(duration=2.0)
    simulate(sc, engine=engine, progress=lambda t, total: calls.append((t, total)))
    assert calls[0] == (0.0, 2.0) and calls[-1] == (2.0, 2.0)
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))
    with pytest.raises(SettingsError, match="progress = 3 is invalid"):
        simulate(sc, progress=3)


def test_the_past_the_end_note_says_how_the_path_goes_on():
    """A circle's reference keeps circling past its end, a waypoint path's goes straight on: the
    note says which, not 'straight past the route's last point' for both."""
    import warnings

    import trailersim as ts
    from trailersim.paths import Circle, Waypoints

    c = Circle(radius=1.2, speed=0.12)
    w = Waypoints([[0, 0], [1, 0], [2, 1]], speed=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = ts.simulate(ts.Scenario.paper(path=c, duration=c.duration + 0.5))
        rw = ts.simulate(ts.Scenario.paper(path=w, duration=w.duration + 0.5, planner="exact"))
    assert "the formula of the circle goes on" in rc.message and "straight" not in rc.message
    assert "straight on along its last tangent" in rw.message
