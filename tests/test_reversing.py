"""Reversing: paths driven in reverse gear, both planners backwards, the paper's cascade
for the active vehicle driving backwards, the jackknife limit, and the passive trailer's reversing
controller (docs/reversing.md)."""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest

import trailersim as ts
from trailersim.control.mpc import LTVMPC, MPCSettings, desired_velocities, error_model
from trailersim.control.reversing import trailer_lq_gain
from trailersim.control.smc import SlidingModeLaw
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
from trailersim.sim.disturbance import NoDisturbance

D = types.SimpleNamespace(d=0.4)
PATHS = [Lotus(), Circle(radius=1.0, speed=0.1), StraightLine(speed=0.1),
         FigureEight(size=1.0, period=60.0), LaneChange(speed=0.1, offset=0.5, length=2.0),
         Waypoints([[0, 0], [2, 0], [3, 1], [3, 3]], speed=0.2)]

EXAMPLES = __import__("pathlib").Path(__file__).resolve().parents[1] / "examples"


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
        from trailersim.analysis.metrics import path_offsets

        dense = path.position(np.linspace(0.0, path.duration + 10.0, 100_001))
        assert np.abs(path_offsets(dense, K)).max() < 1e-6


@dataclasses.dataclass(frozen=True)
class ArcShuttle(ts.paths.Path):
    """P on a circle of radius R at angle alpha0 + beta sin(omega t): forwards (counter-clockwise)
    to a cusp at t = pi / (2 omega), where P stops, then in reverse gear back along the same arc.
    Derivatives of R exp(i alpha(t)) by z^(k+1) = (g_k' + i alpha' g_k) z, Leibniz's rule."""

    radius: float = 1.0
    beta: float = 1.0
    omega: float = 0.12

    @property
    def duration(self) -> float:
        return math.pi / self.omega

    @property
    def cusp(self) -> float:
        return math.pi / (2 * self.omega)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        a = [self.beta * self.omega**j * np.sin(self.omega * t + j * math.pi / 2) for j in range(6)]
        g = [np.ones(t.shape, dtype=complex)] + [np.zeros(t.shape, dtype=complex)] * 4
        out = np.empty(t.shape + (5, 2))
        base = self.radius * np.exp(1j * a[0])
        for k in range(5):
            zk = base * g[0]
            out[..., k, 0], out[..., k, 1] = zk.real, zk.imag
            g = [g[m + 1] + 1j * sum(math.comb(m, j) * a[j + 1] * g[m - j] for j in range(m + 1))
                 for m in range(4 - k)] + [np.zeros(t.shape, dtype=complex)] * (k + 1)
        return out

    def direction(self, t):
        return np.where(np.cos(self.omega * np.asarray(t, dtype=float)) >= 0, 1.0, -1.0)


def test_arc_shuttle_derivatives_are_exact():
    p = ArcShuttle()
    t = np.linspace(0.5, 25.0, 200)
    h = 1e-5
    D, Dp, Dm = p.evaluate(t), p.evaluate(t + h), p.evaluate(t - h)
    for k in range(4):
        np.testing.assert_allclose((Dp[:, k] - Dm[:, k]) / (2 * h), D[:, k + 1], atol=1e-9)
    assert np.hypot(*p.evaluate(p.cusp)[1]) < 1e-15


def test_the_paper_planner_plans_through_a_cusp_on_the_paths_geometry():
    """Through v_r = 0 (eq. 14 is 0/0 there) the reference is continuous and consistent: the
    heading, the same-path hitch angle arcsin(d / 2R) on both sides, K_r on the arc."""
    p = ArcShuttle()
    ref = ReferenceTrajectory(p, ts.VehicleParams.paper())
    t = np.concatenate([np.linspace(0.0, p.duration, 1001), p.cusp + np.linspace(-0.3, 0.3, 601)])
    r = ref.at(t)
    assert np.all(np.isfinite(np.array(r)))
    np.testing.assert_allclose(r.phi - r.theta, math.asin(0.4 / 2.0), atol=1e-9)
    np.testing.assert_allclose(np.hypot(r.x2, r.y2), 1.0, atol=1e-9)
    away = np.abs(t - p.cusp) > 1e-9
    np.testing.assert_array_equal(np.sign(r.v[away]), np.where(t[away] < p.cusp, 1.0, -1.0))
    h = 1e-5
    rp, rm = ref.at(t + h), ref.at(t - h)
    for angle, rate, tol in (("phi", "w1", 1e-7), ("theta", "w2", 1e-7), ("v", "v_dot", 1e-9),
                             ("w1", "w1_dot", 1e-9), ("w2", "w2_dot", 1e-5)):
        fd = (getattr(rp, angle) - getattr(rm, angle)) / (2 * h)
        np.testing.assert_allclose(fd, getattr(r, rate), atol=tol, err_msg=angle)
    np.testing.assert_allclose(ref.at(p.cusp).v, 0.0, atol=1e-12)


def test_cusps_the_planners_cannot_take_are_refused_in_one_line():
    class Flip(Lotus):  # the direction flips while P moves: no cusp
        def direction(self, t):
            return np.where(np.asarray(t) < 40.0, 1.0, -1.0)

    with pytest.raises(PathError, match=r"direction flips at t=40 .* while P moves") as err:
        ReferenceTrajectory(Flip(), D)
    assert "\n" not in str(err.value)

    class Bend(Lotus):  # P(t) = (tau^2, tau^3) / 100, tau = t - 1: the curvature jumps
        def evaluate(self, t):
            tau = np.asarray(t, dtype=float) - 1.0
            z = np.zeros_like(tau)
            x = [tau**2, 2 * tau, 2 + z, z, z]
            y = [tau**3, 3 * tau**2, 6 * tau, 6 + z, z]
            return np.stack([np.stack([x[k], y[k]], axis=-1) for k in range(5)], axis=-2) / 100

        def direction(self, t):
            return np.where(np.asarray(t) <= 1.0, 1.0, -1.0)

    with pytest.raises(PathError, match=r"at the cusp at t=1 .* hitch angle jumps by 3.14"):
        ReferenceTrajectory(Bend(), D, duration=2.0)

    class StopAndGo(StraightLine):  # P stops and goes on: the heading would turn round
        def evaluate(self, t):
            tau = np.asarray(t, dtype=float) - 5.0
            z = np.zeros_like(tau)
            x = [tau**3, 3 * tau**2, 6 * tau, 6 + z, z]
            return np.stack([np.stack([x[k] / 100, z], axis=-1) for k in range(5)], axis=-2)

        def direction(self, t):
            return np.where(np.asarray(t) <= 5.0, 1.0, -1.0)

    with pytest.raises(PathError, match=r"at the cusp at t=5 .* heading phi_r turns by 3.14"):
        ReferenceTrajectory(StopAndGo(speed=0.1), D, duration=10.0)

    class Zero(Circle):  # not a direction
        def direction(self, t):
            return np.zeros(np.shape(t))

    with pytest.raises(PathError, match=r"direction\(t\) must return \+1.0 or -1.0"):
        ReferenceTrajectory(Zero(radius=1.0, speed=0.1), D)


def test_the_exact_planner_plans_through_a_cusp_where_the_path_retraces_itself():
    """K_r at the chord d behind the vehicle's heading: the earlier-time search before the cusp,
    the later-time one after; on the shuttle (the arc driven back along itself) both give the
    same point, K_r stays on the arc with the same-path hitch angle, and the rates are those of
    the angles."""
    p = ArcShuttle()
    ref = ReferenceTrajectory(p, ts.VehicleParams.paper(), planner="exact")
    t = np.concatenate([np.linspace(0.0, p.duration, 1001), p.cusp + np.linspace(-0.3, 0.3, 601)])
    r = ref.at(t)
    assert np.all(np.isfinite(np.array(r)))
    np.testing.assert_allclose(np.hypot(r.x2, r.y2), 1.0, atol=1e-12)  # on the arc
    np.testing.assert_allclose(np.hypot(r.x - r.x2, r.y - r.y2), 0.4, atol=1e-12)
    np.testing.assert_allclose(r.phi - r.theta, math.asin(0.4 / 2.0), atol=1e-9)  # 4e-10
    away = np.abs(t - p.cusp) > 1e-9
    np.testing.assert_array_equal(np.sign(r.v[away]), np.where(t[away] < p.cusp, 1.0, -1.0))
    h = 1e-5
    rp, rm = ref.at(t + h), ref.at(t - h)
    for angle, rate, tol in (("phi", "w1", 1e-7), ("theta", "w2", 1e-9), ("v", "v_dot", 1e-9),
                             ("w1", "w1_dot", 1e-9), ("w2", "w2_dot", 1e-9)):
        fd = (getattr(rp, angle) - getattr(rm, angle)) / (2 * h)
        np.testing.assert_allclose(fd, getattr(r, rate), atol=tol, err_msg=angle)
    one = ref.at(p.cusp + 0.004)  # a scalar call agrees with the vector one
    assert one.x2 == ref.at(np.array([p.cusp + 0.004])).x2[0]


def test_the_exact_planner_through_a_route_cusp():
    """A docking route that keeps moving at its ends (stop_at_ends = false): the forward leg runs
    1.25 m straight into the cusp, more than d, so the route retraces itself there. K_r lies on
    the run it is searched in, the chord is d, and the rates match the angles (v_r's excepted
    in the cusp's window: there v_r and v_dot_r are interpolated apart, 2 % of v_dot_r's top,
    either planner); the active vehicle follows it."""
    from trailersim.analysis.metrics import path_offsets

    route = ts.paths.Route([[0, 0], [4, 0], [2, 0], [2, -2]], speed=0.2, min_radius=0.6,
                           transition_length=0.3, directions=["forward", "reverse", "reverse"],
                           stop_at_ends=False)
    (tc,) = route.stop_times
    ref = ReferenceTrajectory(route, ts.VehicleParams.paper(), planner="exact")
    t = np.linspace(0.0, route.duration, 4001)
    r = ref.at(t)
    K = np.column_stack([r.x2, r.y2])
    np.testing.assert_allclose(np.hypot(r.x - r.x2, r.y - r.y2), 0.4, atol=1e-12)
    for run in (t < tc, t >= tc):  # forwards K_r is behind P in time, reversing ahead of it
        span = np.linspace(-10.0, tc, 200_001) if run[0] else np.linspace(tc, t[-1] + 10, 200_001)
        assert np.abs(path_offsets(route.position(span), K[run])).max() < 1e-6
    assert np.degrees(np.abs(r.phi - r.theta)).max() < 20.0  # measured 19.47° (the corner)
    h = 1e-4
    rp, rm = ref.at(t + h), ref.at(t - h)
    for angle, rate in (("phi", "w1"), ("theta", "w2"), ("w1", "w1_dot"), ("w2", "w2_dot")):
        fd = (getattr(rp, angle) - getattr(rm, angle)) / (2 * h)
        np.testing.assert_allclose(fd, getattr(r, rate), atol=1e-7, err_msg=angle)
    res = ts.simulate(ts.Scenario.paper(path=route, duration=route.duration, planner="exact",
                                        initial_error=(0.0, 0.0, 0.0, 0.0)))
    assert res.status == "ok"
    assert np.hypot(*(res.trailer[-1] - res.trailer_ref[-1])) < 0.02  # measured 1.74 cm


def test_the_exact_planner_refuses_cusps_it_cannot_plan_in_one_line():
    from trailersim.files import load_scenario
    from trailersim.reference.cusps import check_exact_side

    params = ts.VehicleParams.paper()
    dock = load_scenario(EXAMPLES / "route_docking.toml").path
    with pytest.raises(PathError, match=r"at rest at its start t=0 s .* stop_at_ends = false"):
        ReferenceTrajectory(dock, params, planner="exact")
    turn = dataclasses.replace(load_scenario(EXAMPLES / "three_point_turn.toml").path,
                               stop_at_ends=False)  # 0.198 m of straight into cusp 1, < d
    with pytest.raises(PathError, match=r"cusp at t=16.87.* differ by 0.0096 m") as err:
        ReferenceTrajectory(turn, params, planner="exact")
    assert "\n" not in str(err.value)
    back = ts.paths.Route([[0, 0], [3, 0], [1, 0], [4, 0]], speed=0.2, min_radius=0.6,
                          directions=["forward", "reverse", "forward"], stop_at_ends=False)
    with pytest.raises(PathError, match=r"jumps along the path"):  # reverse into a far end
        ReferenceTrajectory(back, params, planner="exact")
    D0 = np.zeros((1, 5, 2))
    with pytest.raises(PathError, match=r"in front of the vehicle \(hitch angle 180 deg\)"):
        check_exact_side(np.zeros(1), D0, np.array([math.pi]), np.array([0.0]))


def test_active_vehicle_drives_through_a_cusp_in_both_engines_alike():
    p = ArcShuttle()
    sc = ts.Scenario.paper(path=p, duration=p.duration, initial_error=(-0.05, -0.02, 0.1, 0.05))
    fast, ref = ts.simulate(sc), ts.simulate(sc, engine="reference")
    assert fast.status == ref.status == "ok" and fast.engine == "fast"
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-9)
    k_err = np.hypot(*(fast.trailer - fast.trailer_ref).T)
    cusp = int(round(p.cusp / sc.plant_step))
    assert k_err[cusp] < 0.015 and k_err[-1] < 0.012  # measured 1.21 cm and 0.96 cm
    assert np.all(np.diff(np.sign(fast.u[cusp - 500: cusp + 500, 0])) <= 0)  # v changes sign once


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


#: The mirror of the tracking error in reverse gear (docs/model.md §10.9): ex, ey and v change
#: sign, the angles and the yaw rates do not.
MIRROR_QE, MIRROR_U = np.diag([-1.0, -1.0, 1.0, 1.0]), np.diag([-1.0, 1.0, 1.0])
PAPER_START = (-0.4, -0.2, math.pi / 5, math.pi / 20)
MIRRORED_START = (0.4, 0.2, math.pi / 5, math.pi / 20)


@pytest.mark.parametrize("fast", [False, True], ids=["numpy", "compiled"])
def test_mpc_eq29_and_ucdot_in_reverse_gear_are_the_mirror_of_forward_gear(fast):
    """At -vr the MPC's move for the mirrored state is the mirrored move (exactly: Q, R diagonal,
    the bounds symmetric), eq. 29's vc and §10.2's dvc/dt change sign, the rates do not."""
    rng = np.random.default_rng(12)
    for _ in range(50):
        qe = rng.normal(size=4) * [0.3, 0.2, 0.5, 0.3]
        ub = rng.normal(size=3) * [0.2, 0.3, 0.3]
        vr, w1r = rng.uniform(0.05, 0.2), rng.normal() * 0.2
        fwd = LTVMPC(MPCSettings.paper(), fast=fast).step(qe, ub, vr, w1r)
        back = LTVMPC(MPCSettings.paper(), fast=fast).step(MIRROR_QE @ qe, MIRROR_U @ ub,
                                                                  -vr, w1r)
        assert fwd.ok and back.ok
        np.testing.assert_allclose(back.ubar, MIRROR_U @ fwd.ubar, rtol=0, atol=1e-12)
        ref_u, ref_udot = np.array([vr, w1r, 0.1]), rng.normal(size=3) * 0.05
        for ephi in (qe[2], 1.5):  # 1.5 rad: inside the guard |cos ephi| >= 0.1
            np.testing.assert_allclose(desired_velocities(MIRROR_U @ ub, MIRROR_U @ ref_u, ephi),
                                       MIRROR_U @ desired_velocities(ub, ref_u, ephi), atol=1e-15)
            for mode in ("exact", "reference", "none"):
                np.testing.assert_allclose(
                    SlidingModeLaw.uc_derivative(mode, -ub[0], -vr, MIRROR_U @ ref_udot, ephi, 0.3),
                    MIRROR_U @ SlidingModeLaw.uc_derivative(mode, ub[0], vr, ref_udot, ephi, 0.3),
                    atol=1e-15)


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


def _circle_offsets(reverse: bool, start) -> np.ndarray:
    """Largest distance of P and of K from the circle over the last 15 s of one lap [m]."""
    path = Circle(radius=1.2, speed=0.12)
    res = ts.simulate(ts.Scenario.paper(path=path.backwards() if reverse else path,
                                        duration=path.duration, initial_error=start))
    assert res.status == "ok" and res.engine == "fast"
    late = res.t > res.t[-1] - 15.0
    return np.array([np.abs(np.hypot(*pts[late].T) - 1.2).max()
                     for pts in (res.q[:, :2], res.trailer)])


def _lotus_offsets(reverse: bool, start) -> np.ndarray:
    res = ts.simulate(ts.Scenario.paper(path=Lotus().backwards() if reverse else Lotus(),
                                        initial_error=start))
    assert res.status == "ok"
    m = res.metrics()
    return np.array([m["max_tractor_offset_m"], m["max_trailer_offset_m"]])


def test_reverse_gear_tracks_within_1p5x_of_forward_from_the_same_start():
    """The circle of R = 1.2 m (0.12 m/s, one lap, the last 15 s) and the lotus (after 20 s):
    reversing from the mirrored start, P and K are within 1.5x of forwards from the paper's start
    (measured: circle 1.11x, 1.01x; lotus 1.00x, 1.15x). The paper's qe(0) is given in the frame
    of the reference heading, which points against the motion in reverse gear: reversing from it
    is the mirror of driving forwards from the mirrored start, and is as far off as that
    (measured 18.6 and 16.8 mm against 18.5 and 18.2 mm, 13x the forward run from the paper's
    start): the start makes the difference, not the gear (docs/model.md §10.9)."""
    fwd = _circle_offsets(False, PAPER_START)  # measured 1.41, 1.39 mm
    back = _circle_offsets(True, MIRRORED_START)  # 1.56, 1.41 mm
    assert np.all(back <= 1.5 * fwd), (back, fwd)
    assert np.all(fwd < 2e-3), fwd
    back_paper = _circle_offsets(True, PAPER_START)  # 18.63, 16.76 mm
    fwd_mirrored = _circle_offsets(False, MIRRORED_START)  # 18.47, 18.24 mm
    assert np.all(back_paper <= 1.5 * fwd_mirrored), (back_paper, fwd_mirrored)
    assert np.all(fwd_mirrored > 10 * fwd), (fwd_mirrored, fwd)
    fwd, back = _lotus_offsets(False, PAPER_START), _lotus_offsets(True, MIRRORED_START)
    assert np.all(back <= 1.5 * fwd), (back, fwd)  # measured 1.49, 4.04 cm against 1.49, 3.52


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
    assert res.status == "ok" and res.engine == "fast"
    hitch = np.abs(res.model.hitch_angle(res.q))
    assert hitch.max() < math.radians(35)
    late = res.t >= 20.0
    offset = np.hypot(*(res.trailer[late] - res.trailer_ref[late]).T)
    assert offset.max() < 0.01  # measured 5.0 mm
    assert res.info["hitch_desired"].size == 3000  # every 10 ms but at the final sample


def test_hitch_cascade_takes_the_passive_trailer_through_a_cusp():
    """Forwards along an arc of 2 m, stop, back along it: the cascade projects K on the leg whose
    gear matches (the path comes back along itself) and keeps the trailer on the arc."""
    p = ArcShuttle(radius=2.0)
    sc = ts.Scenario.paper(vehicle="passive", path=p, duration=p.duration,
                           initial_error=(-0.05, -0.02, 0.1, 0.05))
    res = ts.simulate(sc, controller=ts.HitchCascade())
    assert res.status == "ok"
    k_err = np.hypot(*(res.trailer - res.trailer_ref).T)
    assert k_err[-1] < 0.005  # measured 2.2 mm (the paper's controller: 20 cm)
    assert np.abs(res.model.hitch_angle(res.q)).max() < math.radians(15)  # measured 11.7°


def test_hitch_cascade_refuses_a_train_and_bad_settings():
    from trailersim.model import with_trailers

    train = ts.Scenario.paper(duration=1.0).replace(vehicle=with_trailers("active", 2))
    with pytest.raises(SettingsError, match="HitchCascade is for one trailer.*has 2 trailers"):
        ts.simulate(train, controller=ts.HitchCascade())
    with pytest.raises(SettingsError, match="hitch_max"):
        ts.HitchCascadeSettings(hitch_max=2.0)
    with pytest.raises(SettingsError, match="q_lateral"):
        ts.HitchCascadeSettings(q_lateral=-1.0)
    with pytest.raises(SettingsError, match="HitchCascadeSettings"):
        ts.HitchCascade(settings={"q_hitch": 1.0})
    with pytest.raises(SettingsError, match="hitch_rate_feedforward = 'yes' is invalid"):
        ts.HitchCascadeSettings(hitch_rate_feedforward="yes")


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


def test_docking_route_with_stops_at_both_ends_and_a_cusp():
    """Docking: a route that starts at rest, stops and reverses (a cusp), and reverses into a
    bay to rest is planned through its stops (the ends planned as cusps of the mirrored route);
    the active vehicle docks with the trailer point within 2 cm and 1° of the goal, and the
    passive vehicle under the paper's controller (blind to its hitch angle) jackknifes."""
    from trailersim.files import load_scenario

    sc = load_scenario(EXAMPLES / "route_docking.toml")
    ref = sc.make_reference()
    r = ref.at(np.array([0.0, sc.path.stop_times[0], sc.path.duration]))
    assert np.allclose(r.v, 0.0, atol=1e-9) and np.all(np.isfinite(r.theta))
    res = ts.simulate(sc)
    assert res.status == "ok"
    goal_K, goal_theta = res.trailer_ref[-1], res.q_ref[-1, 3]
    assert np.hypot(*(res.trailer[-1] - goal_K)) <= 0.02
    assert abs(np.degrees(res.q[-1, 3] - goal_theta)) <= 1.0
    passive = ts.simulate(sc.replace(vehicle="passive"))
    assert passive.status == "jackknifed" and "jackknife_angle" in passive.message


# -- the passive vehicle through cusps: K's foot on the path --------------------------------------


def test_path_foot_keeps_to_the_run_being_driven():
    """K's foot is the nearest point of the run (stretch between stops) being driven: where the
    docking route's reverse leg runs back over its forward one it lies on the reverse leg, and
    behind the start at rest (P' = 0 to fourth order there) it is the start."""
    from trailersim.control.reversing import PathFoot
    from trailersim.files import load_scenario

    ref = load_scenario(EXAMPLES / "route_docking.toml").make_reference()
    path, stops = ref.path, ref.cusp_times
    np.testing.assert_allclose(stops, [0.0, 34.375, 66.473968], atol=1e-6)
    assert PathFoot(ref, window=1.2).project(np.array([-0.4, 0.05]), 1.0) == 0.0
    K = np.array([4.5, 0.01])
    s = PathFoot(ref, window=1.2).project(K, 40.0)  # 4.5 m is passed at 7.8 s and at 44.06 s
    D = path.evaluate(s)
    assert s == pytest.approx(44.0625, abs=1e-6) and path.direction(s) == -1.0
    assert abs((K - D[0]) @ D[1]) < 1e-12  # the exact foot (Newton's step)
    # K_r all along: the foot is the nearest point of the run being driven (brute force)
    foot = PathFoot(ref, window=1.2)
    t = np.arange(0.0, ref.duration, 0.25)
    r = ref.at(t)
    dense_t = np.linspace(0.0, ref.duration, 200_001)
    dense = path.evaluate(dense_t)[:, 0]
    run_of = np.searchsorted(stops, dense_t, side="right")
    for ti, k in zip(t, np.column_stack([r.x2, r.y2]), strict=True):
        s = foot.project(k, ti)
        run = int(np.searchsorted(stops, ti, side="right"))
        assert path.direction(s) == path.direction(ti)
        in_run = (run_of == run) | (dense_t == stops[run - 1])
        nearest = np.hypot(*(dense[in_run] - k).T).min()
        found = np.hypot(*(path.evaluate(s)[0] - k))
        assert nearest - 5e-5 <= found <= nearest + 1e-9  # the samples are 66 µm apart


def test_path_foot_interpolates_the_route_it_evaluated_once():
    """The foot's tables stand in for the route at a controller's call: the position within
    1e-10 m (cubic Hermite between vertices 2 mm apart), its time derivatives, the route's
    own heading and curvature within 1e-5 (linear), at random instants and at the cusp."""
    from trailersim.control.reversing import PathFoot
    from trailersim.files import load_scenario

    ref = load_scenario(EXAMPLES / "route_docking.toml").make_reference()
    foot = PathFoot(ref, window=1.2)
    t = np.concatenate([np.random.default_rng(0).uniform(0.0, ref.duration, 500),
                        ref.cusp_times])
    exact = ref.path.evaluate(t)[:, :3]
    local = np.array([foot.local(s) for s in t])
    assert np.abs(local[:, 0] - exact[:, 0]).max() < 1e-10
    assert np.abs(local[:, 1:] - exact[:, 1:]).max() < 1e-5
    geometry = np.array([foot.geometry(s) for s in t])
    assert np.abs(geometry[:, 0] - ref.path.heading(t)).max() < 1e-5
    assert np.abs(geometry[:, 1] - ref.path.curvature(t)).max() < 1e-4


def test_hitch_cascade_docks_the_passive_vehicle():
    """The passive vehicle with its reversing controller docks (the route's reverse leg
    runs back over its forward one; before K's foot kept to the run being driven it diverged at
    56.7 s, the foot stuck at the start where P' = 0)."""
    from trailersim.files import load_scenario

    sc = load_scenario(EXAMPLES / "route_docking.toml").replace(vehicle="passive")
    res = ts.simulate(sc, controller=ts.HitchCascade())
    assert res.status == "ok"
    info = res.info
    np.testing.assert_array_equal(sc.path.direction(np.maximum(info["foot_time"], 0.0)),
                                  sc.path.direction(info["t_hitch"]))
    assert np.hypot(*(res.trailer[-1] - res.trailer_ref[-1])) < 0.005  # measured 0.58 mm
    assert abs(np.degrees(res.q[-1, 3] - res.q_ref[-1, 3])) < 0.5  # measured 0.066°
    assert np.abs(res.model.hitch_angle(res.q)).max() < math.radians(35)  # measured 27.0°


def test_three_point_turn_turns_the_active_vehicle_round_in_a_narrow_road():
    """examples/three_point_turn.toml: forwards, stop, reverse, stop, forwards; P stays within a
    band of 1.3 m (a U-turn at min_radius 0.8 m needs 1.6 m), the heading turns by pi, and the
    active vehicle ends near the goal; the passive vehicle under the paper's controller
    jackknifes."""
    from trailersim.files import load_scenario

    sc = load_scenario(EXAMPLES / "three_point_turn.toml")
    path = sc.path
    np.testing.assert_array_equal(path.direction([5.0, 25.0, 50.0]), [1.0, -1.0, 1.0])
    assert path.stop_times.size == 4  # start, two cusps, end
    y = path.position(np.linspace(0.0, path.duration, 20_001))[:, 1]
    assert y.min() >= -1e-12 and y.max() <= 1.3 + 1e-12 < 2 * path.min_radius
    assert path.heading(path.duration) - path.heading(0.0) == pytest.approx(math.pi, abs=1e-9)
    res = ts.simulate(sc)
    assert res.status == "ok"
    k_err = np.hypot(*(res.trailer[-1] - res.trailer_ref[-1]))
    assert k_err < 0.03  # measured 2.39 cm, lateral: eq. 47's disturbance at 30-40 s
    assert abs(np.degrees(res.q[-1, 3] - res.q_ref[-1, 3])) < 1.0  # measured 4e-9°
    calm = ts.simulate(sc.replace(disturbance=NoDisturbance()))
    assert np.hypot(*(calm.trailer[-1] - calm.trailer_ref[-1])) < 1e-4  # measured 0.01 mm
    assert ts.simulate(sc.replace(vehicle="passive")).status == "jackknifed"
