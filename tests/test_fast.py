"""The fast engine (compiled kernels) against the readable reference path: same trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _helpers import check_compiled_qp_build
from trailersim.control.mpc import MPCSettings
from trailersim.control.smc import SMCSettings
from trailersim.paths import Circle, Lotus, StraightLine
from trailersim.sim import Scenario, simulate
from trailersim.sim.disturbance import PaperDisturbance, Sinusoid
from trailersim.sim.faults import Faults

FIELDS = ("q", "u", "uc", "ubar", "tau", "qe", "surface", "dubar", "natural_theta")

VARIANTS = {
    "paper-active": dict(),
    "paper-passive": dict(vehicle="passive"),
    "known-disturbance": dict(smc=SMCSettings(known_disturbance=True)),
    "ucdot-reference": dict(smc=SMCSettings(ucdot="reference")),
    "ucdot-none-passive": dict(vehicle="passive", smc=SMCSettings(ucdot="none")),
    "at-rest-exact-planner": dict(initial_velocity="rest", planner="exact"),
    "noise-delay": dict(faults=Faults(q_noise_std=(0.002, 0.002, 0.01, 0.01),
                                      u_noise_std=0.01, measurement_delay=0.02)),
    # the weak hitch motor lets the trailer swing to 92° under the push: the jackknife check is
    # off here (π) to compare the whole run; test_jackknife_cuts_both_engines_alike keeps it on
    "limits-told": dict(faults=Faults(torque_limit=(0.3, 0.3, 0.05), torque_rate_limit=20.0,
                                      limits_known=True), jackknife_angle=math.pi),
    # (the tractor spins round under the push, folding the hitch: the jackknife check is off)
    "limits-untold-passive": dict(vehicle="passive", faults=Faults(torque_limit=0.2),
                                  jackknife_angle=math.pi),
    "mismatch": dict(faults=Faults(model_mass_scale=1.2),
                     disturbance=Sinusoid((0.1, 0.02, 0.02), omega=2.0)),
    "hitch-angle-limit": dict(mpc=MPCSettings(hitch_angle_limit=0.3)),
    "known-disturbance-passive": dict(vehicle="passive", smc=SMCSettings(known_disturbance=True)),
    "reverse-gear": dict(path=Lotus().backwards()),
    "reverse-gear-exact-passive": dict(vehicle="passive", path=Lotus().backwards(),
                                       planner="exact"),
    "circle-soft-bounds": dict(path=Circle(radius=1.0, speed=0.15),
                               mpc=MPCSettings(soft_ubar_bounds=True, ubar_max=(0.2, 1.2, 1.2))),
}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_fast_engine_matches_reference_engine(name):
    sc = Scenario.paper(duration=3.0, disturbance=PaperDisturbance(start=0.5, end=2.0))
    sc = sc.replace(**VARIANTS[name])
    fast = simulate(sc, engine="fast")
    ref = simulate(sc, engine="reference")
    assert fast.status == ref.status == "ok"
    assert fast.t.shape == ref.t.shape
    for f in FIELDS:
        a, b = getattr(fast, f), getattr(ref, f)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=f"{name}: {f}")
    np.testing.assert_array_equal(fast.qp_ok, ref.qp_ok)


@pytest.mark.parametrize("vehicle, variant", [("active", "limits-told"),
                                              ("passive", "reversing")])
def test_jackknife_cuts_both_engines_alike(vehicle, variant):
    """A hitch angle beyond Scenario.jackknife_angle (90°) ends the run as "jackknifed" at the
    same sample in both engines: forwards under a push with a weak hitch motor, and the passive
    trailer reversing under the paper's controller (which ignores the hitch angle)."""
    sc = Scenario.paper(vehicle=vehicle, duration=3.0,
                        disturbance=PaperDisturbance(start=0.5, end=2.0))
    if variant == "reversing":
        sc = sc.replace(path=StraightLine(speed=0.12).backwards(), duration=12.0)
    else:
        sc = sc.replace(faults=VARIANTS[variant]["faults"])
    fast = simulate(sc, engine="fast")
    ref = simulate(sc, engine="reference")
    assert fast.status == ref.status == "jackknifed", (fast.message, ref.message)
    assert fast.message == ref.message and "jackknife_angle" in fast.message
    assert fast.t.shape == ref.t.shape and fast.t[-1] < sc.duration
    hitch = np.abs(fast.model.hitch_angle(fast.q))
    assert hitch[-1] > sc.jackknife_angle >= hitch[:-1].max()  # cut at the first sample past
    for f in FIELDS:
        np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=0, atol=1e-9,
                                   err_msg=f"{variant}: {f}")
    np.testing.assert_array_equal(fast.qp_ok, ref.qp_ok)


def test_fast_engine_matches_reference_over_the_whole_paper_run():
    sc = Scenario.paper(duration=40.0)
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    for f in ("q", "u", "tau"):
        np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=0, atol=1e-8)
    mf, mr = fast.metrics(), ref.metrics()
    for reading in ("signed_area", "iae"):
        for k, v in mr[reading].items():
            assert mf[reading][k] == pytest.approx(v, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("kind", ["active", "passive"])
def test_compiled_qp_build_equals_numpy_build(kind):
    check_compiled_qp_build(kind, seed=11, draws=100)
