"""The doors of the open architecture: your own controller, your own vehicle model, one loop."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import trailersim as ts
from trailersim.control.base import ControllerFailure
from trailersim.errors import SettingsError
from trailersim.model import VEHICLES, ActiveVehicle, PassiveVehicle, register_vehicle
from trailersim.sim import Scenario, simulate

SHORT = dict(duration=6.0)


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _example(name: str):
    """Import an example script as a module (registered, so its classes pickle by reference)."""
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


#: Kanayama's kinematic law, as examples/custom_controller.py writes it
Kanayama = _example("custom_controller").Kanayama


class Kinematic(Kanayama):
    """The example's law, counting its calls and keeping its commands."""

    def __init__(self, rate=0.01, **gains):
        super().__init__(rate=rate, **gains)
        self.calls = 0

    def reset(self, scenario):
        super().reset(scenario)
        self.calls = 0
        self.commands = []

    def command(self, obs):
        return Kanayama.step(self, obs)

    def step(self, obs):
        self.calls += 1
        cmd = self.command(obs)
        self.commands.append(cmd)
        return cmd


class ComputedTorque(Kinematic):
    """Torque output: the kinematic law's velocities reached by computed torque on the model,
    τ = N̄⁻¹ (M̄ k (uc − u) + C̄ u)."""

    output = "torque"

    def __init__(self, gain=20.0, **kw):
        super().__init__(rate=0.001, **kw)
        self.gain = gain

    def step(self, obs):
        self.calls += 1
        uc = self.command(obs)
        M, C, N = obs.model.reduced_matrices(obs.q, obs.u)
        tau = np.linalg.solve(N, M @ (self.gain * (uc - obs.u)) + C @ obs.u)
        self.commands.append(tau)
        return tau


def _final_position_error(res):
    return float(np.hypot(*(res.q[-1, :2] - res.q_ref[-1, :2])))


@pytest.mark.parametrize("vehicle", ["active", "passive"])
def test_a_velocity_controller_runs_under_the_torque_layer(vehicle):
    ctrl = Kinematic()
    res = simulate(Scenario.paper(vehicle=vehicle, **SHORT), controller=ctrl)
    assert res.status == "ok" and res.engine == "fast"  # its outer part in Python
    assert "Kinematic" in res.controller
    assert ctrl.calls == 600  # every 10 ms over 6 s; no new command at the final instant
    # the torque layer tracked the held commands: uc is the command, constant over 10 steps
    uc = res.info["uc"]
    assert uc.shape == res.u.shape
    np.testing.assert_array_equal(uc[:10], np.repeat(ctrl.commands[0][None], 10, axis=0))
    np.testing.assert_array_equal(uc[10], ctrl.commands[1])
    assert "surface" in res.info and "qp_ok" not in res.info  # no MPC ran
    assert _final_position_error(res) < 0.01  # from a 0.45 m initial error
    m = res.metrics()
    assert "qp" not in m and "em_smc" in m


def test_a_torque_controller_is_applied_directly():
    ctrl = ComputedTorque()
    res = simulate(Scenario.paper(**SHORT), controller=ctrl)
    assert res.status == "ok" and res.engine == "fast"  # its outer part in Python
    np.testing.assert_array_equal(res.tau, np.array(ctrl.commands))  # no limits: as commanded
    assert _final_position_error(res) < 0.01
    assert "uc" not in res.info and "em_smc" not in res.metrics()
    with pytest.raises(AttributeError, match="records no 'ubar'"):
        res.ubar  # noqa: B018


def test_actuator_limits_apply_to_any_controller():
    faults = ts.Faults(torque_limit=(0.05, 0.05, 0.01))
    ctrl = ComputedTorque()
    res = simulate(Scenario.paper(faults=faults, duration=1.0), controller=ctrl)
    assert np.all(np.abs(res.tau) <= np.array([0.05, 0.05, 0.01]) + 1e-15)
    assert np.any(np.abs(np.array(ctrl.commands)[:, 0]) > 0.05)  # it asked for more


def test_the_default_controller_is_the_paper_cascade_on_either_engine():
    sc = Scenario.paper(duration=2.0)
    fast = simulate(sc)
    spec = sc.controller
    explicit = simulate(sc, controller=ts.Cascade.paper(spec.mpc, spec.smc))
    readable = simulate(sc, controller=ts.Cascade.paper(spec.mpc, spec.smc), engine="reference")
    assert fast.engine == explicit.engine == "fast" and readable.engine == "reference"
    for f in ("q", "u", "tau", "uc", "ubar", "dubar"):
        np.testing.assert_array_equal(getattr(explicit, f), getattr(fast, f))
        np.testing.assert_allclose(getattr(readable, f), getattr(fast, f), rtol=0, atol=1e-9)


@pytest.mark.parametrize("cls", [ActiveVehicle, PassiveVehicle])
def test_a_model_instance_gives_the_same_run_as_its_name(cls):
    params = ts.VehicleParams.paper().replace(m2=3.0, d=0.6)
    by_name = Scenario.paper(vehicle=cls.name, params=params, **SHORT)
    by_model = Scenario.paper(vehicle=cls(params), **SHORT)
    assert by_model.params == params and by_model.model == by_name.model
    for engine in ("fast", "reference"):
        a, b = simulate(by_name, engine=engine), simulate(by_model, engine=engine)
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.tau, b.tau)


@dataclasses.dataclass(frozen=True)
class SlowCart(ActiveVehicle):
    """The active vehicle without a compiled form: only the readable loop can run it."""

    name: ClassVar[str] = "slow_cart"

    def compiled_plant(self):
        return None


def test_a_model_without_a_kernel_runs_in_the_generic_loop():
    sc = Scenario.paper(vehicle=SlowCart(), duration=2.0)
    res = simulate(sc)
    assert res.engine == "reference" and res.vehicle == "slow_cart"
    ref = simulate(Scenario.paper(duration=2.0), engine="fast")
    np.testing.assert_allclose(res.q, ref.q, rtol=0, atol=1e-9)  # same dynamics, other loop
    with pytest.raises(SettingsError, match="no compiled dynamics"):
        simulate(sc, engine="fast")


def test_a_registered_vehicle_is_usable_by_name_and_in_files(tmp_path):
    from trailersim.files import dump_scenario, load_scenario

    with pytest.raises(Exception, match="not registered"):
        dump_scenario(Scenario.paper(vehicle=SlowCart(), duration=1.0), tmp_path / "a.toml")
    register_vehicle(SlowCart)
    try:
        sc = Scenario.paper(vehicle="slow_cart", duration=1.0)
        assert isinstance(sc.model, SlowCart)
        dump_scenario(Scenario.paper(vehicle=SlowCart(), duration=1.0), tmp_path / "b.toml")
        assert load_scenario(tmp_path / "b.toml") == sc
        with pytest.raises(SettingsError, match="taken by SlowCart"):
            register_vehicle(type("Other", (SlowCart,), {}), name="slow_cart")
    finally:
        VEHICLES.pop("slow_cart", None)


def test_params_and_vehicle_instance_must_agree():
    with pytest.raises(SettingsError, match="Scenario.params differs"):
        Scenario(vehicle=ActiveVehicle(), params=ts.VehicleParams.paper().replace(d=0.6))
    sc = Scenario(vehicle=ActiveVehicle())
    p = ts.VehicleParams.paper().replace(d=0.6)
    assert sc.replace(params=p).vehicle.params == p  # new params go into the model
    assert sc.replace(vehicle=ActiveVehicle(p)).params == p  # a new model brings its own


class Raises(Kinematic):
    def step(self, obs):
        if obs.t >= 1.0:
            raise RuntimeError("lost the plot")
        return super().step(obs)


class ReturnsNaN(Kinematic):
    def step(self, obs):
        return np.full(3, np.nan) if obs.t >= 0.5 else super().step(obs)


class GivesUp(Kinematic):
    def step(self, obs):
        if obs.t >= 0.3:
            raise ControllerFailure("infeasible", "no plan through the obstacle")
        return super().step(obs)


@pytest.mark.parametrize("ctrl, status, t_end, words", [
    (Raises(), "controller_failed", 0.999, "RuntimeError: lost the plot"),
    (ReturnsNaN(), "controller_failed", 0.499, "finite desired velocities"),
    (GivesUp(), "infeasible", 0.299, "no plan through the obstacle"),
])
def test_a_failing_controller_ends_the_run_keeping_what_ran(ctrl, status, t_end, words):
    res = simulate(Scenario.paper(duration=3.0), controller=ctrl)
    assert res.status == status and words in res.message
    assert res.t[-1] == pytest.approx(t_end, abs=1e-9)
    assert np.all(np.isfinite(res.q)) and res.q.shape[0] == res.t.size
    assert res.info["uc"].shape[0] == res.t.size


class BadTorque(ComputedTorque):
    def step(self, obs):
        return np.zeros(2)  # wrong size


def test_a_torque_of_the_wrong_shape_is_a_status():
    res = simulate(Scenario.paper(duration=1.0), controller=BadTorque())
    assert res.status == "controller_failed" and "expected 3 finite torques" in res.message
    assert res.t.size == 0


@pytest.mark.parametrize("mutate, words", [
    (lambda c: setattr(c, "output", "force"), "output = 'force' is invalid"),
    (lambda c: setattr(c, "rate", 0.0015), "rate = 0.0015 s is invalid"),
    (lambda c: setattr(c, "rate", -1), "rate = -1 s is invalid"),
])
def test_a_malformed_controller_is_refused_before_the_run(mutate, words):
    ctrl = Kinematic()
    mutate(ctrl)
    with pytest.raises(SettingsError, match=words):
        simulate(Scenario.paper(duration=1.0), controller=ctrl)


def test_the_compiled_engine_runs_a_custom_controller_and_refuses_a_bad_engine():
    res = simulate(Scenario.paper(duration=1.0), controller=Kinematic(), engine="fast")
    assert res.engine == "fast" and res.status == "ok"
    with pytest.raises(SettingsError, match="engine = 'quick' is invalid"):
        simulate(Scenario.paper(duration=1.0), engine="quick")


def test_the_same_controller_object_runs_twice_identically():
    ctrl = Kinematic()
    a = simulate(Scenario.paper(duration=1.0), controller=ctrl)
    b = simulate(Scenario.paper(duration=1.0), controller=ctrl)
    np.testing.assert_array_equal(a.q, b.q)


@pytest.mark.parametrize("engine, cls", [("serial", Kinematic), ("processes", Kinematic),
                                         ("processes", ComputedTorque)])
def test_a_user_controller_runs_through_a_study(engine, cls, tmp_path):
    from trailersim.batch import study_from_dict

    study = study_from_dict({
        "name": "kinematic-seeds", "base": {"duration": 2.0},
        "sweep": {"mode": "grid", "axis": [{"field": "seed", "values": [0, 1]}]},
    })
    table = ts.run_study(study, engine=engine, controller=cls(), progress=False,
                         workers=2, out=tmp_path / "out")
    assert list(table["status"]) == ["ok", "ok"]
    assert table["controller"].str.contains(cls.__name__).all()
    assert "qp.solves" not in table.columns  # no MPC ran
    # each row is the run simulate gives with that controller
    ref = simulate(Scenario.paper(duration=2.0, seed=1), controller=cls())
    assert table.loc[table["seed"] == 1, "iae.er"].item() == pytest.approx(
        ref.metrics()["iae"]["er"], rel=1e-12)
    default = ts.run_study(study, engine="serial", progress=False)
    assert set(default["run_id"]).isdisjoint(table["run_id"])  # never mixed on resume


def test_an_unpicklable_controller_is_refused_before_a_parallel_study():
    from trailersim.batch import study_from_dict

    class Local(Kinematic):  # defined in a function: the spawned workers cannot import it
        pass

    study = study_from_dict({"name": "x", "base": {"duration": 1.0},
                             "sweep": {"mode": "grid",
                                       "axis": [{"field": "seed", "values": [0]}]}})
    with pytest.raises(SettingsError, match="cannot be sent to the processes engine"):
        ts.run_study(study, engine="processes", controller=Local(), progress=False)
