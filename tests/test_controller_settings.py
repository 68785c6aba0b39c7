"""A controller's settings live with its kind; the run's grid is the scenario's.

The MPC and SMC settings are the controller spec's (``ControllerSpec.mpc`` / ``.smc``); a
scenario's ``mpc=`` / ``smc=`` and a file's ``[mpc]`` / ``[smc]`` tables fold into it, and reading
``Scenario.mpc`` / ``.smc`` is a deprecated view. The plant's grid is ``duration`` in whole plant
steps whatever the controller: an MPC's ``T`` changes only when the MPC is called.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import trailersim as ts
from trailersim.control.dob import DOBSettings
from trailersim.control.mpc import MPCSettings
from trailersim.control.registry import ControllerSpec, controller_from_spec
from trailersim.control.smc import SMCSettings
from trailersim.errors import SettingsError
from trailersim.files.scenario import load_scenario, scenario_from_dict, scenario_id
from trailersim.sim.disturbance import PaperDisturbance

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


class TenHertz:
    """A user's 10 Hz velocity law (Kanayama et al. 1990) over the scenario's SMC."""

    output = "velocity"
    rate = 0.1

    def reset(self, scenario):
        pass

    def step(self, obs):
        ex, ey, eth = obs.model.posture_error(obs.q, obs.ref.q)[:3]
        vr, wr = obs.ref.u[0], obs.ref.u[1]
        out = np.array(obs.ref.u, dtype=float)
        out[0] = vr * math.cos(eth) - 1.0 * ex
        out[1] = wr - vr * (8.0 * ey + 3.0 * math.sin(eth))
        return out


def _same(a, b, tol=1e-9):
    assert a.status == b.status, (a.message, b.message)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=tol)
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=tol)


# ------------------------------------------------------------------ the grid is the scenario's
def test_a_users_law_gets_the_scenarios_grid_whatever_the_mpcs_T():
    """Today's grid ended at whole MPC samples: with T = 0.37 s a 1-s run stopped at 0.74 s."""
    runs = [ts.simulate(ts.Scenario.paper(duration=1.0, mpc=MPCSettings(T=T)), TenHertz())
            for T in (0.1, 0.37)]
    for res in runs:
        assert res.status == "ok", res.message
        assert len(res.t) == 1001 and res.t[-1] == pytest.approx(1.0, abs=1e-12)
    _same(*runs, tol=0.0)  # the MPC's settings do not reach a run without the MPC


def test_the_dob_kind_runs_to_duration_with_a_T_that_does_not_divide_it():
    sc = ts.Scenario.paper(duration=1.0, disturbance=PaperDisturbance(start=0.2, end=0.8),
                           controller=ControllerSpec("dob", mpc=MPCSettings(T=0.37)))
    fast, ref = ts.simulate(sc, engine="fast"), ts.simulate(sc, engine="reference")
    assert fast.engine == "fast"
    assert len(fast.t) == 1001  # was 741: two whole samples of 0.37 s
    # the MPC is called at 0, 0.37 and 0.74 s; the last call covers the 0.26 s left
    np.testing.assert_allclose(fast.t_mpc, [0.0, 0.37, 0.74], atol=1e-12)
    _same(fast, ref)


def test_the_papers_kind_keeps_its_grid_and_simulates_a_last_partial_sample():
    whole = ts.simulate(ts.Scenario.paper(duration=1.0))
    assert len(whole.t) == 1001 and len(whole.t_mpc) == 10  # as before: no call at t = 1.0
    sc = ts.Scenario.paper(duration=1.05)
    fast, ref = ts.simulate(sc, engine="fast"), ts.simulate(sc, engine="reference")
    assert fast.engine == "fast" and len(fast.t) == 1051
    assert len(fast.t_mpc) == 11 and fast.t_mpc[-1] == pytest.approx(1.0)
    _same(fast, ref)
    np.testing.assert_array_equal(fast.q[:1001], whole.q)  # the first second is unchanged


def test_a_duration_shorter_than_the_mpcs_T_is_a_valid_run():
    res = ts.simulate(ts.Scenario.paper(duration=0.05))
    assert res.status == "ok" and len(res.t) == 51 and len(res.t_mpc) == 1
    with pytest.raises(SettingsError, match=r"Scenario.duration = 0.0001 s is invalid: .*one "
                                            r"plant step \(plant_step = 0.001 s\)"):
        ts.Scenario(duration=1e-4)


# ------------------------------------------------------------------ the settings are the kind's
def test_the_papers_settings_are_its_specs():
    mpc, smc = MPCSettings(Np=10), SMCSettings(known_disturbance=True)
    sc = ts.Scenario.paper(mpc=mpc, smc=smc, duration=1.0)
    assert sc.controller == ControllerSpec("paper", mpc=mpc, smc=smc)
    assert sc == ts.Scenario.paper(duration=1.0, controller=ControllerSpec("paper", mpc=mpc,
                                                                           smc=smc))
    cascade = controller_from_spec(sc.controller, sc)
    assert cascade.posture.settings is mpc and cascade.torque.settings is smc
    _same(ts.simulate(sc), ts.simulate(sc, ts.Cascade.paper(mpc, smc)), tol=0.0)
    assert ts.Scenario().controller == ControllerSpec("paper", mpc=MPCSettings(),
                                                      smc=SMCSettings())


def test_a_kind_without_the_mpc_refuses_it_in_its_spec_and_ignores_the_scenarios():
    with pytest.raises(SettingsError, match=r"ControllerSpec.mpc = MPCSettings\(.*is invalid: the "
                                            r"controller 'nmpc' has no LTV-MPC"):
        ControllerSpec("nmpc", mpc=MPCSettings())
    sc = ts.Scenario(mpc=MPCSettings(T=0.37), controller=ControllerSpec("nmpc"))
    assert sc.controller.mpc is None and sc.controller.smc == SMCSettings()
    with pytest.raises(SettingsError, match="ControllerSpec.smc = 3 is invalid: give SMCSettings"):
        ControllerSpec("paper", smc=3)


def test_a_new_controller_keeps_the_scenarios_mpc_and_smc_unless_it_gives_its_own():
    sc = ts.Scenario.paper(mpc=MPCSettings(Np=10), smc=SMCSettings(known_disturbance=True))
    dob = sc.replace(controller=ControllerSpec("dob"))  # today's idiom: the MPC is the file's
    assert dob.controller.mpc.Np == 10 and dob.controller.smc.known_disturbance
    own = sc.replace(controller=ControllerSpec("dob", mpc=MPCSettings()))
    assert own.controller.mpc == MPCSettings() and own.controller.smc.known_disturbance
    back = sc.replace(controller=ControllerSpec("nmpc")).replace(controller=ControllerSpec("dob"))
    assert back.controller.mpc == MPCSettings()  # the nmpc kind had no MPC to hand on
    assert sc.replace(mpc=MPCSettings(Np=12)).controller.mpc.Np == 12


def test_reading_the_old_fields_warns_and_names_the_new_place():
    sc = ts.Scenario.paper(mpc=MPCSettings(Np=10))
    with pytest.warns(DeprecationWarning, match=r"Scenario.mpc is deprecated: .*"
                                                r"scenario.controller.mpc"):
        assert sc.mpc is sc.controller.mpc
    with pytest.warns(DeprecationWarning, match=r"scenario.controller.smc"):
        assert sc.smc is sc.controller.smc
    with pytest.warns(DeprecationWarning):  # a kind without the MPC: the paper's defaults
        assert ts.Scenario(controller=ControllerSpec("nmpc")).mpc == MPCSettings()


def test_the_library_itself_reads_no_deprecated_field():
    sc = ts.Scenario.paper(duration=0.5, mpc=MPCSettings(Np=10))
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for kind in ("paper", "dob", "corridor"):
            assert ts.simulate(sc.replace(controller=ControllerSpec(kind))).status == "ok"
        assert ts.simulate(sc, TenHertz()).status == "ok"
        assert scenario_from_dict({"mpc": {"Np": 10}}).controller.mpc.Np == 10


def test_fail_mpc_at_is_an_option_of_the_papers_kind():
    sc = ts.Scenario.paper(duration=1.0)
    res = ts.simulate(sc, fail_mpc_at={3})
    assert list(np.flatnonzero(~res.qp_ok)) == [3]
    with pytest.raises(SettingsError, match=r"fail_mpc_at = \{3\} is invalid: it is an option of "
                                            r"the 'paper' controller, and the scenario's is 'dob'"):
        ts.simulate(sc.replace(controller=ControllerSpec("dob")), fail_mpc_at={3})


# ------------------------------------------------------------------ files load unchanged
def test_the_example_files_read_as_before():
    paper = load_scenario(EXAMPLES / "paper.toml")
    assert paper == ts.Scenario.paper()
    assert scenario_id(paper) == "1fe52be28f3b04d4"  # the id of trailersim before the move
    dob = load_scenario(EXAMPLES / "dob.toml")
    assert dob.controller == ControllerSpec("dob", DOBSettings(bandwidth=20.0))
    assert dob.controller.mpc == MPCSettings() and dob.controller.smc == SMCSettings()
    assert scenario_id(dob) == "3c0a1db88c00ac30"


def test_a_files_mpc_and_smc_tables_are_its_controllers():
    data = {"duration": 1.0, "mpc": {"Np": 10, "T": 0.05}, "smc": {"surface_gain": 20.0},
            "controller": {"kind": "dob", "bandwidth": 30.0}}
    sc = scenario_from_dict(data)
    assert sc.controller == ControllerSpec(
        "dob", DOBSettings(bandwidth=30.0), mpc=MPCSettings(Np=10, T=0.05),
        smc=SMCSettings(surface_gain=20.0))
    from trailersim.files.scenario import scenario_to_dict

    written = scenario_to_dict(sc)
    assert written["mpc"]["Np"] == 10 and written["smc"]["surface_gain"] == [20.0] * 3
    assert set(written["controller"]) == {"kind", "bandwidth", "know_limits", "know_delay",
                                          "move_margin"}
    assert scenario_from_dict(written) == sc
