"""The disturbance observer (control.dob) and the delay/limit awareness (control.aware) against
their closed-form claims, and the claims of docs/controllers.md that fit the suite's budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trailersim as ts
from trailersim.control.aware import (
    LimitAwareMPC,
    Predicted,
    implied_accelerations,
    implied_move_bounds,
)
from trailersim.control.cascade import Cascade, MPCPosture
from trailersim.control.dob import DisturbanceObserver, DOBSettings, DOBTorque
from trailersim.control.registry import ControllerSpec
from trailersim.errors import SettingsError
from trailersim.model import ActiveVehicle, PassiveVehicle, rk4_step
from trailersim.model.params import VehicleParams
from trailersim.sim.disturbance import Constant, PaperDisturbance, Scaled
from trailersim.sim.faults import Faults

P = VehicleParams.paper()


def _final_rms(res, window=10.0):
    fw = res.t >= res.t[-1] - window
    eP = np.hypot(*(res.q[fw, :2] - res.q_ref[fw, :2]).T)
    eK = np.hypot(*(res.trailer[fw] - res.trailer_ref[fw]).T)
    return float(np.sqrt(np.mean(eP**2))), float(np.sqrt(np.mean(eK**2)))


@pytest.mark.parametrize("cls", [ActiveVehicle, PassiveVehicle])
@pytest.mark.parametrize("L", [5.0, 40.0])
def test_estimate_of_a_constant_disturbance_is_the_first_order_lag(cls, L):
    """A moving, turning vehicle under constant torques and a constant τd: the estimate is
    τd (1 − e^{−L t}) (the observer's closed form) to the plant-step's O(h) error."""
    veh = cls(P)
    m, h = veh.n_u, 1e-3
    dob = DisturbanceObserver(veh, L, h)
    q = np.array([0.0, 0.0, 0.3, 0.1])
    u = np.array([0.2, 0.4, 0.3][:m])
    tau = np.array([0.05, 0.03, 0.01][:m])
    tau_d = np.array([0.1, 0.02, 0.015][:m])
    dob.update(q, u, tau)
    worst = 0.0
    for k in range(1, 1501):
        q, u = rk4_step(veh, q, u, tau, tau_d, h)
        est = dob.update(q, u, tau)
        want = tau_d * (1.0 - math.exp(-L * k * h))
        worst = max(worst, float(np.max(np.abs(est - want))))
    assert worst < 2e-3 * np.max(np.abs(tau_d)) * max(1.0, L * h * 50)
    np.testing.assert_allclose(est, tau_d, rtol=2e-3)


def test_observer_with_no_disturbance_estimates_zero_whatever_the_motion():
    veh = ActiveVehicle(P)
    dob = DisturbanceObserver(veh, 20.0, 1e-3)
    q, u = np.array([0.0, 0.0, 0.2, -0.3]), np.array([0.3, -0.5, 0.8])
    rng = np.random.default_rng(1)
    dob.update(q, u, np.zeros(3))
    worst = 0.0
    for _ in range(500):
        tau = rng.uniform(-0.3, 0.3, 3)  # a new torque every step, held over it
        q, u = rk4_step(veh, q, u, tau, np.zeros(3), 1e-3)
        worst = max(worst, float(np.max(np.abs(dob.update(q, u, tau)))))
    assert worst < 1e-4  # N, N m: the midpoint rule against RK4, under 0.3 N m torques


def test_closed_loop_estimate_converges_to_the_projected_constant_disturbance():
    tau_d = (0.2, 0.05, 0.05)
    sc = ts.Scenario.paper(duration=3.0, disturbance=Constant(tau_d))
    spec = sc.controller
    ctl = Cascade(MPCPosture(spec.mpc), DOBTorque(spec.smc, DOBSettings(bandwidth=20.0)))
    res = ts.simulate(sc, controller=ctl)
    assert res.ok
    est = res.info["tau_d_hat"]
    k = np.searchsorted(res.t, 1.0)
    np.testing.assert_allclose(est[k:], np.broadcast_to(tau_d, est[k:].shape), rtol=0.05,
                               atol=5e-3)


@pytest.mark.parametrize("field,value", [("bandwidth", 0.0), ("bandwidth", -1.0),
                                         ("bandwidth", 1e4), ("bandwidth", "fast"),
                                         ("know_limits", 1), ("know_delay", "yes"),
                                         ("move_margin", 0.0), ("move_margin", 1.5)])
def test_settings_are_validated_in_one_line(field, value):
    with pytest.raises(SettingsError, match=rf"DOBSettings\.{field} = .* is invalid: .*") as e:
        DOBSettings(**{field: value})
    assert "\n" not in str(e.value)


def test_anti_windup_keeps_the_command_within_the_limits_and_freezes_the_integral():
    sc = ts.Scenario.paper(duration=1.0, faults=Faults(torque_limit=0.5, torque_rate_limit=50.0))
    layer = DOBTorque(sc.controller.smc, DOBSettings())
    spec = sc.controller
    res = ts.simulate(sc, controller=Cascade(MPCPosture(spec.mpc), layer), engine="reference")
    fast = ts.simulate(sc, controller=Cascade(MPCPosture(spec.mpc), DOBTorque(spec.smc)))
    assert fast.engine == "fast"
    np.testing.assert_allclose(fast.tau, res.tau, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast.info["saturated"], res.info["saturated"])
    assert np.max(np.abs(res.tau)) <= 0.5 + 1e-12
    assert np.max(np.abs(np.diff(res.tau, axis=0))) <= 50.0 * 1e-3 + 1e-12
    sat = res.info["saturated"]
    assert sat.any() and not sat.all()
    # what the layer returned is what the actuator applied: the observer is told the truth
    np.testing.assert_array_equal(np.array(layer._applied), res.tau)


def test_implied_accelerations_are_the_torque_map_at_rest():
    veh = ActiveVehicle(P)
    acc = implied_accelerations(veh, (0.5, 0.5, 0.5), hitch_angles=(0.0,))
    Mbar, _, Nbar = veh.reduced_matrices(np.zeros(4), np.zeros(3))
    np.testing.assert_allclose(acc, np.abs(np.linalg.solve(Mbar, Nbar)) @ [0.5, 0.5, 0.5])
    # a torque within the limits never accelerates a channel beyond its bound
    rng = np.random.default_rng(0)
    for tau in rng.uniform(-0.5, 0.5, (200, 3)):
        assert np.all(np.abs(np.linalg.solve(Mbar, Nbar @ tau)) <= acc + 1e-12)
    s = implied_move_bounds(ts.MPCSettings(), veh, (0.5,) * 3, 0.5)
    assert s.dubar_max[0] == pytest.approx(0.5 * acc[0] * 0.1, rel=0.05)
    assert s.dubar_max[1] == 1.0  # the tractor's yaw is agile: the paper's bound stays
    assert s.dubar_min == tuple(-x for x in s.dubar_max)
    # a rate limit: a torque ramp from zero over the sample, ½ ȧ T² (ȧ from the same map)
    r = implied_move_bounds(ts.MPCSettings(), veh, None, 0.5, rate_limit=(5.0,) * 3)
    jerk = implied_accelerations(veh, (5.0,) * 3)
    assert r.dubar_max[2] == pytest.approx(0.5 * 0.5 * jerk[2] * 0.01)
    assert r.dubar_max[1] == 1.0


def test_limit_aware_mpc_leaves_an_unlimited_scenario_alone():
    sc = ts.Scenario.paper(duration=0.5)
    post = LimitAwareMPC(sc.controller.mpc, 0.5)
    post.reset(sc)
    assert post.settings == sc.controller.mpc
    post.reset(sc.replace(faults=Faults(torque_limit=0.5)))
    assert post.settings.dubar_max[2] < sc.controller.mpc.dubar_max[2]


def test_predictor_without_delay_passes_through_and_predicts_the_delayed_state():
    sc = ts.Scenario.paper(duration=1.0)
    a = ts.simulate(sc, controller=Cascade.paper(sc.controller.mpc, sc.controller.smc))
    b = ts.simulate(sc, controller=Predicted(Cascade.paper(sc.controller.mpc, sc.controller.smc)))
    np.testing.assert_array_equal(a.q, b.q)
    # with a delay and an exact model (no disturbance), the prediction is the true state
    sc = ts.Scenario.paper(duration=1.0, disturbance=ts.disturbance.NoDisturbance(),
                           faults=Faults(measurement_delay=0.05))
    seen = []

    class Spy(Cascade):
        def step(self, obs):
            seen.append((obs.k, obs.q.copy()))
            return super().step(obs)

    res = ts.simulate(sc, controller=Predicted(Spy()))
    for k, q in seen[60::97]:
        np.testing.assert_allclose(q, res.q[k], atol=1e-9)


def test_predictor_refuses_a_bad_delay_and_a_velocity_controller():
    with pytest.raises(SettingsError, match="Predicted delay"):
        Predicted(Cascade(), delay=-0.1)
    with pytest.raises(SettingsError, match="output must be 'torque'"):
        Predicted(MPCPosture())


# -- the claims of docs/controllers.md -----------------------------------------------------


def test_dob_beats_the_paper_on_its_experiment_at_no_higher_peak_torque():
    """eq. 47 unknown: the paper's ef ≈ 70, er ≈ 66; the observer's ≤ 30 (80 s, ~10 s)."""
    from trailersim.experiments.comparison import comparison_row

    sc = ts.Scenario.paper()
    paper = comparison_row("paper", ts.simulate(sc))
    dob = comparison_row("dob", ts.simulate(sc.replace(controller=ControllerSpec("dob"))))
    assert paper["ef"] == pytest.approx(69.86, abs=0.05)
    assert paper["er"] == pytest.approx(65.86, abs=0.05)
    assert dob["status"] == "ok" and dob["ef"] <= 30.0 and dob["er"] <= 30.0
    assert dob["peak_torque_Nm"] <= paper["peak_torque_Nm"] * (1 + 1e-12)


def test_measurement_delay_100ms_paper_fails_dob_recovers():
    sc = ts.Scenario.paper(duration=20.0, faults=Faults(measurement_delay=0.1))
    paper = ts.simulate(sc)
    assert not paper.ok and paper.t[-1] < 2.0
    dob = ts.simulate(sc.replace(controller=ControllerSpec("dob")))
    assert dob.ok
    assert max(_final_rms(dob, window=5.0)) < 0.02


def test_untold_torque_limit_paper_fails_dob_recovers():
    sc = ts.Scenario.paper(duration=20.0, faults=Faults(torque_limit=0.5))
    paper = ts.simulate(sc)
    assert not paper.ok and paper.t[-1] < 2.0
    dob = ts.simulate(sc.replace(controller=ControllerSpec("dob")))
    assert dob.ok and np.max(np.abs(dob.tau)) <= 0.5
    assert max(_final_rms(dob, window=5.0)) < 0.1


def test_three_times_eq47_dob_final_offset_below_2cm():
    sc = ts.Scenario.paper(duration=50.0, disturbance=Scaled(PaperDisturbance(), 3.0))
    paper = ts.simulate(sc)
    dob = ts.simulate(sc.replace(controller=ControllerSpec("dob")))
    assert dob.ok and max(_final_rms(dob)) <= 0.02
    assert not paper.ok or max(_final_rms(paper)) > 0.1


def test_torque_rate_limit_paper_fails_dob_recovers():
    sc = ts.Scenario.paper(duration=5.0, faults=Faults(torque_rate_limit=5.0))
    paper = ts.simulate(sc)
    assert not paper.ok and paper.t[-1] < 1.0
    dob = ts.simulate(sc.replace(controller=ControllerSpec("dob")))
    assert dob.ok and np.max(np.abs(np.diff(dob.tau, axis=0))) <= 5.0 * 1e-3 + 1e-12
