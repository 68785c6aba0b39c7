"""One engine: the compiled engine against the readable loop for every registered controller
kind on every vehicle it applies to, with and without a site, user controllers of both outputs,
and the Gymnasium environments — the same runs to 1e-9, the same end at the same sample."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

import trailersim as ts
from trailersim.control.kanayama import Kanayama as _Kanayama
from trailersim.control.registry import CONTROLLERS, ControllerSpec
from trailersim.files.scenario import load_scenario
from trailersim.model import ActiveVehicle, PassiveTrainVehicle, PassiveVehicle, TrainVehicle
from trailersim.sim.disturbance import PaperDisturbance
from trailersim.sim.faults import Faults

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CI = os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")

VEHICLES = {
    "active": ActiveVehicle(),
    "passive": PassiveVehicle(),
    "train2": TrainVehicle(trailers=2),
    "passive_train2": PassiveTrainVehicle(trailers=2),
}
#: the kinds that solve an NLP each sample (CasADi) run a shorter horizon
SLOW = {"nmpc", "nmpc_corridor"}
#: kinds that need the site's obstacles
SITED = {"corridor", "nmpc_corridor"}


def _needs(kind: str):
    if kind in SLOW:
        if CI:
            import casadi  # noqa: F401
        else:
            pytest.importorskip("casadi")


def assert_same_run(fast, ref, what: str) -> None:
    """Two results of one scenario: same status, same samples, every series and every record of
    the controller's info within 1e-9."""
    assert fast.engine == "fast" and ref.engine == "reference", what
    assert fast.status == ref.status, (what, fast.message, ref.message)
    assert fast.message == ref.message, what
    assert fast.t.shape == ref.t.shape, what
    for f in ("q", "u", "tau", "qe"):
        np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=0, atol=1e-9,
                                   err_msg=f"{what}: {f}")
    assert sorted(fast.info) == sorted(ref.info), what
    for key, a in fast.info.items():
        b = ref.info[key]
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape, (what, key, a.shape, b.shape)
        if a.dtype.kind in "fc":
            if key.endswith("time"):  # wall times
                continue
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=f"{what}: info {key}")
        else:
            np.testing.assert_array_equal(a, b, err_msg=f"{what}: info {key}")


def _cases():
    for kind, entry in CONTROLLERS.items():
        for vname, model in VEHICLES.items():
            if entry.applies_to(model) and not (kind in SLOW and vname.startswith("passive")):
                yield kind, vname


@pytest.mark.parametrize("kind, vehicle", sorted(_cases()))
def test_every_kind_on_every_vehicle_runs_the_same_in_both_engines(kind, vehicle):
    _needs(kind)
    if kind in SITED:  # the aisle's site and route, cut to the corner
        sc = load_scenario(EXAMPLES / "aisle_90.toml").replace(duration=9.0 if kind not in SLOW
                                                               else 1.0)
        sc = sc.replace(controller=ControllerSpec(kind, sc.controller.settings)
                        if sc.controller.kind == kind else ControllerSpec(kind))
    else:
        sc = ts.Scenario.paper(vehicle=VEHICLES[vehicle], duration=1.0 if kind in SLOW else 3.0,
                               disturbance=PaperDisturbance(start=0.5, end=2.0))
        if kind == "hitch_cascade":
            sc = sc.replace(path=ts.paths.StraightLine(speed=0.12).backwards(), duration=4.0)
        sc = sc.replace(controller=ControllerSpec(kind))
    fast = ts.simulate(sc, engine="fast")
    ref = ts.simulate(sc, engine="reference")
    assert_same_run(fast, ref, f"{kind} on {vehicle}")


@pytest.mark.parametrize("vehicle", ["active", "passive", "train2"])
def test_the_observer_kind_under_delay_and_limits_runs_the_same_in_both_engines(vehicle):
    """The ``dob`` kind's compiled parts together: the observer, its own limits with
    anti-windup, the move bounds and the delay predictor (a measurement 20 ms old)."""
    sc = ts.Scenario.paper(vehicle=VEHICLES[vehicle], duration=3.0,
                           disturbance=PaperDisturbance(start=0.5, end=2.0),
                           faults=Faults(measurement_delay=0.02, torque_limit=1.5,
                                         torque_rate_limit=40.0, u_noise_std=0.002),
                           controller=ControllerSpec("dob"))
    fast = ts.simulate(sc, engine="fast")
    ref = ts.simulate(sc, engine="reference")
    assert_same_run(fast, ref, f"dob, delay and limits, {vehicle}")
    assert ref.info["saturated"].any()  # the limits bound somewhere: anti-windup exercised


@pytest.mark.parametrize("kind", ["paper", "dob"])
def test_a_site_ends_both_engines_in_the_same_collision(kind):
    """The paper's MPC knows nothing of the aisle: it strikes the rack, at the same sample and
    with the same message in both engines."""
    sc = load_scenario(EXAMPLES / "aisle_90.toml").replace(controller=ControllerSpec(kind))
    fast = ts.simulate(sc, engine="fast")
    ref = ts.simulate(sc, engine="reference")
    assert ref.status == "collision", ref.message
    assert_same_run(fast, ref, f"{kind} in the aisle")


class Kanayama(_Kanayama):
    """A user's 10 Hz velocity law (Kanayama et al. 1990)."""

    def __init__(self):
        super().__init__(rate=0.1)


class TorquePD:
    """A user's torque law at 20 ms: the reference torque of a PD on the velocities."""

    output = "torque"
    rate = 0.02

    def reset(self, scenario):
        pass

    def step(self, obs):
        return np.clip(2.0 * (obs.ref.u - obs.u)[: obs.u.size], -3.0, 3.0)


@pytest.mark.parametrize("controller", [Kanayama, TorquePD])
@pytest.mark.parametrize("vehicle", ["active", "passive"])
def test_a_users_controller_runs_the_same_in_both_engines(controller, vehicle):
    sc = ts.Scenario.paper(vehicle=VEHICLES[vehicle], duration=3.0,
                           disturbance=PaperDisturbance(start=0.5, end=2.0),
                           faults=Faults(torque_rate_limit=50.0, measurement_delay=0.01))
    fast = ts.simulate(sc, controller(), engine="fast")
    ref = ts.simulate(sc, controller(), engine="reference")
    assert_same_run(fast, ref, f"{controller.__name__} on {vehicle}")


def test_the_default_and_the_papers_cascade_given_explicitly_run_alike():
    sc = ts.Scenario.paper(duration=2.0)
    a, b = ts.simulate(sc), ts.simulate(sc, ts.Cascade.paper(sc.controller.mpc, sc.controller.smc))
    assert a.engine == b.engine == "fast"
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)


def test_a_failing_users_controller_ends_both_engines_alike():
    class Breaks(Kanayama):
        def step(self, obs):
            if obs.t >= 0.5:
                raise RuntimeError("sensor lost")
            return super().step(obs)

    sc = ts.Scenario.paper(duration=2.0)
    fast, ref = (ts.simulate(sc, Breaks(), engine=e) for e in ("fast", "reference"))
    assert fast.status == ref.status == "controller_failed"
    assert fast.message == ref.message and "sensor lost" in fast.message
    assert fast.t.shape == ref.t.shape


def test_a_controller_without_reset_is_refused_in_one_line():
    class NoReset:
        output, rate = "velocity", 0.1

        def step(self, obs):
            return obs.ref.u

    with pytest.raises(ts.errors.SettingsError, match=r"NoReset has no method reset\(\)"):
        ts.simulate(ts.Scenario.paper(duration=1.0), NoReset())


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_what_a_controller_sees_is_read_only(engine):
    """The posture controller and the torque layer see the same measurement: a controller that
    writes into it fails, it does not change the torques silently."""

    class Meddles(Kanayama):
        def step(self, obs):
            obs.q[0] += 1.0
            return super().step(obs)

    res = ts.simulate(ts.Scenario.paper(duration=1.0), Meddles(), engine=engine)
    assert res.status == "controller_failed" and "read-only" in res.message


@dataclasses.dataclass(frozen=True)
class HeavierActive(ActiveVehicle):
    """A user's vehicle whose dynamics differ from the built-in's: a trailer twice as heavy in
    M̄, written only in ``reduced_matrices`` (no compiled form of its own)."""

    def reduced_matrices(self, q, u):
        M, C, N = super().reduced_matrices(q, u)
        return M * np.array([[1.0, 1, 2], [1, 1, 1], [2, 1, 2]]), C, N

    def rhs(self, q, u, tau, tau_d):
        return ts.model.VehicleModel.rhs(self, q, u, tau, tau_d)


def test_a_subclass_that_overrides_its_dynamics_runs_its_own_equations():
    model = HeavierActive()
    assert model.compiled_plant() is None and ActiveVehicle().compiled_plant() is not None
    sc = ts.Scenario.paper(vehicle=model, duration=1.0)
    res = ts.simulate(sc)
    assert res.engine == "reference"
    base = ts.simulate(ts.Scenario.paper(duration=1.0))
    assert np.abs(res.u - base.u).max() > 1e-4  # its own dynamics ran, not the built-in's
    with pytest.raises(ts.errors.SettingsError, match="no compiled dynamics"):
        ts.simulate(sc, engine="fast")


def test_a_subclass_with_other_sizes_gets_no_compiled_plant():
    @dataclasses.dataclass(frozen=True)
    class TwoInputs(ActiveVehicle):
        n_u = 2

    assert TwoInputs().compiled_plant() is None


# ------------------------------------------------------------------ the Gymnasium environments
def _gym():
    if CI:
        import gymnasium
    else:
        gymnasium = pytest.importorskip("gymnasium")
    import trailersim.gym  # noqa: F401

    return gymnasium


@pytest.mark.parametrize("action", ["velocity", "torque"])
def test_the_environments_drive_into_the_aisles_wall_alike_in_both_engines(action):
    """Straight on past the corner, the vehicle strikes the site: ``collision`` at the same
    sample in both engines and in :func:`trailersim.simulate` with the same commands."""
    gymnasium = _gym()
    sc = load_scenario(EXAMPLES / "aisle_90.toml").replace(controller=ControllerSpec("paper"))
    ends = {}
    for engine in ("fast", "reference"):
        env = gymnasium.make("trailersim/Tracking-v0", scenario=sc, engine=engine,
                             initial_noise=0.0, action=action, randomize_seed=False).unwrapped
        env.reset(seed=0)
        n = env.action_space.shape[0]
        act = np.zeros(n)
        act[0] = 0.6 if action == "velocity" else 0.1  # straight ahead
        if action == "torque":
            act[1] = 0.1
        while True:
            _, _, term, trunc, info = env.step(act)
            if term or trunc:
                break
        ends[engine] = (info["status"], info["t"], env.result())
    (sf, tf, rf), (sr, tr, rr) = ends["fast"], ends["reference"]
    assert sf == sr == "collision" and tf == tr
    np.testing.assert_allclose(rf.q, rr.q, rtol=0, atol=1e-9)
    pol = env.policy_controller(lambda x: act)
    sim = ts.simulate(sc, pol)
    assert sim.status == "collision" and float(sim.t[-1]) == tf
    np.testing.assert_allclose(sim.q, rf.q, rtol=0, atol=1e-9)


def test_the_environments_refuse_a_seed_flag_that_is_no_bool_and_report_a_float_return():
    gymnasium = _gym()
    import trailersim.gym as tg

    with pytest.raises(ts.errors.SettingsError, match="randomize_seed = 'no' is invalid"):
        tg.TrackingEnv(randomize_seed="no")
    env = gymnasium.make("trailersim/Tracking-v0", duration=0.3).unwrapped
    env.reset(seed=0)
    while True:
        *_, term, trunc, info = env.step(np.zeros(3))
        if term or trunc:
            break
    assert type(info["statistics"]["return"]) is float


def test_the_environments_run_trains_on_the_compiled_stepper():
    gymnasium = _gym()
    sc = ts.Scenario.paper(vehicle=TrainVehicle(trailers=2), duration=1.0)
    env = gymnasium.make("trailersim/Tracking-v0", scenario=sc, initial_noise=0.0).unwrapped
    assert env.engine == "fast"
    env.reset(seed=1)
    ref = gymnasium.make("trailersim/Tracking-v0", scenario=sc, initial_noise=0.0,
                         engine="reference").unwrapped
    ref.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(10):
        a = rng.uniform(-0.3, 0.3, env.action_space.shape)
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = ref.step(a)
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-7)
        assert r1 == pytest.approx(r2, abs=1e-9)
