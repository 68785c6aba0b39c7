"""Reversing (issue 12): paths driven in reverse gear, both planners backwards, the paper's cascade
for the active vehicle driving backwards, the jackknife limit, and the passive trailer's reversing
controller (docs/reversing.md)."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

import trailersim as ts
from trailersim.control.mpc import error_model
from trailersim.control.reversing import trailer_lq_gain
from trailersim.disturbance import NoDisturbance
from trailersim.errors import PathError, SettingsError
from trailersim.files.scenario import scenario_from_dict, scenario_to_dict
from trailersim.paths import (
    Circle,
    FigureEight,
    LaneChange,
    Lotus,
    Reversed,
    StraightLine,
    Waypoints,
)
from trailersim.reference import ReferenceTrajectory

D = types.SimpleNamespace(d=0.4)
PATHS = [Lotus(), Circle(radius=1.0, speed=0.1), StraightLine(speed=0.1),
         FigureEight(size=1.0, period=60.0), LaneChange(speed=0.1, offset=0.5, length=2.0),
         Waypoints([[0, 0], [2, 0], [3, 1], [3, 3]], speed=0.2)]


# -- paths -----------------------------------------------------------------------------------


@pytest.mark.parametrize("path", PATHS, ids=lambda p: type(p).__name__)
def test_backwards_keeps_the_points_and_times_and_reverses_the_direction(path):
    back = path.backwards()
    assert isinstance(back, Reversed) and isinstance(back, ts.paths.Path)
    t = np.linspace(-1.0, 30.0, 57)
    np.testing.assert_array_equal(back.evaluate(t), path.evaluate(t))
    np.testing.assert_array_equal(back.direction(t), -np.ones_like(t))
    assert back.direction(2.0).shape == ()
    assert back.duration == path.duration
    assert back.backwards() is path
    assert "reverse" in back.describe()


def test_a_path_with_its_own_direction_is_not_reversed_again():
    class Routed(Circle):
        def direction(self, t):
            return np.ones(np.shape(t))

    with pytest.raises(PathError, match="its own direction"):
        Reversed(Routed(radius=1.0, speed=0.1))
    with pytest.raises(PathError, match="Reversed.path"):
        Reversed(42)


def test_direction_reverse_in_a_scenario_file_round_trips():
    sc = ts.Scenario.paper(path=Lotus().backwards())
    data = scenario_to_dict(sc)
    assert data["path"] == {**scenario_to_dict(ts.Scenario.paper())["path"],
                            "direction": "reverse"}
    assert scenario_from_dict(data, source="f.toml") == sc
    data["path"]["direction"] = "forward"
    assert scenario_from_dict(data, source="f.toml").path == Lotus()
    data["path"] = {"kind": "waypoints", "points": [[0, 0], [1, 0], [2, 1]], "speed": 0.1,
                    "direction": "reverse"}
    assert isinstance(scenario_from_dict(data, source="f.toml").path, Reversed)
    data["path"]["direction"] = "backwards"
    with pytest.raises(ts.errors.ScenarioFileError, match=r"path.direction: .*\"reverse\""):
        scenario_from_dict(data, source="f.toml")


# -- reference planning in reverse ------------------------------------------------------------


@pytest.mark.parametrize("planner", ["paper", "exact"])
def test_reversed_circle_reference_same_path_hitch_angle_and_trailer_ahead(planner):
    R, speed = 1.0, 0.1
    fwd = ReferenceTrajectory(Circle(radius=R, speed=speed), D, planner=planner)
    back = ReferenceTrajectory(Circle(radius=R, speed=speed).backwards(), D, planner=planner)
    t = np.linspace(0.0, 60.0, 31)
    f, b = fwd.at(t), back.at(t)
    alpha = math.asin(0.4 / (2 * R))
    np.testing.assert_allclose(b.v, -speed, rtol=1e-12)
    np.testing.assert_allclose(b.phi, f.phi + math.pi - 2 * math.pi * (f.phi[0] > 0), atol=1e-12)
    np.testing.assert_allclose(b.w1, f.w1, atol=1e-12)
    np.testing.assert_allclose(b.phi - b.theta, -alpha, atol=1e-12)  # the same-path value
    np.testing.assert_allclose(b.w2, speed / R, atol=1e-9)
    # K_r on the circle at the chord d AHEAD of P along the motion: P(t + 2 alpha R / speed)
    ahead = Circle(radius=R, speed=speed).position(t + 2 * alpha * R / speed)
    np.testing.assert_allclose(np.column_stack([b.x2, b.y2]), ahead, atol=1e-9)


@pytest.mark.parametrize("planner", ["paper", "exact"])
@pytest.mark.parametrize("path", [Lotus(), Waypoints([[0, 0], [2, 0], [3, 1], [3, 3]], speed=0.2)],
                         ids=["lotus", "waypoints"])
def test_reverse_reference_derivatives_match_finite_differences(planner, path):
    ref = ReferenceTrajectory(path.backwards(), ts.VehicleParams.paper(), planner=planner)
    t = np.linspace(0.5, path.duration - 0.5, 300)
    h = 1e-4
    r, rp, rm = ref.at(t), ref.at(t + h), ref.at(t - h)
    assert np.all(r.v < 0)
    for angle, rate in (("phi", "w1"), ("theta", "w2"), ("v", "v_dot"), ("w1", "w1_dot"),
                        ("w2", "w2_dot")):
        fd = (getattr(rp, angle) - getattr(rm, angle)) / (2 * h)
        np.testing.assert_allclose(fd, getattr(r, rate), atol=1e-7, err_msg=angle)
    assert np.max(np.abs(np.diff(r.theta))) < 0.1 and np.max(np.abs(np.diff(r.phi))) < 0.1
    # the heading points against the motion of P: (cos phi, sin phi) . P' = v < 0
    D1 = path.evaluate(t)[:, 1]
    np.testing.assert_allclose(np.cos(r.phi) * D1[:, 0] + np.sin(r.phi) * D1[:, 1], r.v,
                               atol=1e-12)
    K = np.column_stack([r.x2, r.y2])
    P = np.column_stack([r.x, r.y])
    np.testing.assert_allclose(np.hypot(*(P - K).T), 0.4, atol=1e-12)
    assert np.all(np.einsum("ij,ij->i", K - P, D1) > 0)  # the trailer leads along the motion
    if planner == "exact":  # K_r on the path (its distance to the dense polyline of P)
        from trailersim.metrics import path_offsets

        dense = path.position(np.linspace(0.0, path.duration + 10.0, 100_001))
        assert np.abs(path_offsets(dense, K)).max() < 1e-6


def test_a_cusp_is_refused_in_one_line():
    class Cusp(Lotus):
        def direction(self, t):
            return np.where(np.asarray(t) < 40.0, 1.0, -1.0)

    with pytest.raises(PathError, match=r"changes direction \(a cusp\) at t=40") as err:
        ReferenceTrajectory(Cusp(), D)
    assert "\n" not in str(err.value)


def test_error_model_is_the_jacobian_of_the_exact_dynamics_in_reverse():
    """eq. 19 linearised at v_r < 0: the same matrices, with v_r negative (docs/reversing.md)."""
    vr, w1r = -0.12, 0.15

    def f(qe, ub):
        ex, ey, eph, _ = qe
        v = (ub[0] + vr) / math.cos(eph)
        return np.array([v * math.cos(eph) - vr + w1r * ey, v * math.sin(eph) - w1r * ex,
                         ub[1], ub[2]])

    A, B = error_model(vr, w1r, 4)
    h = 1e-7
    x0, u0 = np.zeros(4), np.zeros(3)
    JA = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(4)])
    JB = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(A, JA, atol=1e-8)
    np.testing.assert_allclose(B, JB, atol=1e-8)
    assert A[1, 2] == vr


# -- closed loop ------------------------------------------------------------------------------


def test_active_vehicle_reverses_the_lotus_as_well_as_it_drives_it_forwards():
    """The paper's cascade, eq. 47 unknown to it, at the paper's speed: after the transient
    (20 s) the trailer offset and the swept width backwards are within 1.5x of forwards."""
    fwd = ts.simulate(ts.Scenario.paper()).metrics()
    back_run = ts.simulate(ts.Scenario.paper(path=Lotus().backwards()))
    assert back_run.status == "ok" and back_run.engine == "fast"
    back = back_run.metrics()
    for key in ("max_trailer_offset_m", "swept_path_width_m"):
        assert back[key] <= 1.5 * fwd[key], (key, back[key], fwd[key])
    assert back["swept_path_width_m"] < 0.08  # measured 7.06 cm (forwards 6.50 cm)


def test_reversed_steady_circle_hitch_angle_tends_to_the_same_path_value():
    R = 1.0
    sc = ts.Scenario.paper(path=Circle(radius=R, speed=0.12).backwards(), duration=50.0,
                           disturbance=NoDisturbance())
    res = ts.simulate(sc)
    assert res.status == "ok"
    err = np.abs(np.abs(res.model.hitch_angle(res.q)) - math.asin(0.4 / (2 * R)))
    at = err[[10_000, 20_000, 30_000, 40_000, 50_000]]
    assert np.all(np.diff(at) < 0), at  # decays (with the slow lateral mode, model.md §11.6)
    assert at[-1] < 2e-3  # measured 1.5e-3 rad at 50 s


def test_passive_vehicle_with_the_papers_controller_jackknifes_reversing():
    sc = ts.Scenario.paper(vehicle="passive", path=Lotus().backwards(), duration=30.0)
    res = ts.simulate(sc)
    assert res.status == ts.Status.JACKKNIFED == "jackknifed"
    assert "jackknife_angle = 90.0°" in res.message and res.t[-1] < 15.0
    hitch = np.abs(res.model.hitch_angle(res.q))
    assert hitch[-1] > math.pi / 2 >= hitch[:-1].max()
    assert res.metrics()["status"] == "jackknifed"  # the partial run is measured


def test_hitch_cascade_reverses_the_passive_trailer_without_jackknifing():
    """On a gentle path (a circle of 2 m reversed at the paper's speed, eq. 47 unknown) the paper's
    controller jackknifes; the hitch-angle cascade keeps the trailer on the path."""
    sc = ts.Scenario.paper(vehicle="passive", path=Circle(radius=2.0, speed=0.12).backwards(),
                           duration=30.0)
    assert ts.simulate(sc).status == "jackknifed"
    res = ts.simulate(sc, controller=ts.HitchCascade())
    assert res.status == "ok" and res.engine == "reference"
    hitch = np.abs(res.model.hitch_angle(res.q))
    assert hitch.max() < math.radians(35)
    late = res.t >= 20.0
    offset = np.hypot(*(res.trailer[late] - res.trailer_ref[late]).T)
    assert offset.max() < 0.01  # measured 4.6 mm
    assert res.info["hitch_desired"].size == 3000  # every 10 ms but at the final sample


def test_hitch_cascade_refuses_the_active_vehicle_and_bad_settings():
    with pytest.raises(SettingsError, match="passive trailer"):
        ts.simulate(ts.Scenario.paper(duration=1.0), controller=ts.HitchCascade())
    with pytest.raises(SettingsError, match="hitch_max"):
        ts.HitchCascadeSettings(hitch_max=2.0)
    with pytest.raises(SettingsError, match="q_lateral"):
        ts.HitchCascadeSettings(q_lateral=-1.0)
    with pytest.raises(SettingsError, match="HitchCascadeSettings"):
        ts.HitchCascade(settings={"q_hitch": 1.0})


def test_trailer_lq_gain_stabilises_its_model_in_both_directions():
    for sigma in (-1.0, 1.0):
        K = trailer_lq_gain(sigma, 16.0, 1.0)
        closed = np.array([[0.0, sigma], [0.0, 0.0]]) - np.array([[0.0], [1.0]]) @ K[None, :]
        assert np.all(np.linalg.eigvals(closed).real < 0)


@pytest.mark.parametrize("bad", [0.0, -1.0, 4.0, "90", float("nan")])
def test_jackknife_angle_is_validated(bad):
    with pytest.raises(SettingsError, match="jackknife_angle"):
        ts.Scenario.paper(jackknife_angle=bad)


def test_jackknife_angle_pi_switches_the_check_off():
    sc = ts.Scenario.paper(vehicle="passive", path=StraightLine(speed=0.12).backwards(),
                           duration=12.0, jackknife_angle=math.pi)
    res = ts.simulate(sc)
    assert res.status == "ok" and np.abs(res.model.hitch_angle(res.q)).max() > math.pi / 2
