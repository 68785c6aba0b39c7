"""The compiled engine on trains (trailersim.model._train_kernels) against the readable loop:
same runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _helpers import check_compiled_qp_build
from trailersim.control import _mpc_kernels
from trailersim.control.mpc import MPCSettings
from trailersim.model import PassiveTrainVehicle, TrailerParams, TrainVehicle, _train_kernels
from trailersim.paths import StraightLine
from trailersim.sim import Scenario, simulate
from trailersim.sim.disturbance import PaperDisturbance
from trailersim.sim.faults import Faults

FIELDS = ("q", "u", "uc", "ubar", "tau", "qe", "surface", "dubar")

# (the faults' run is shorter: the generic loop costs ~1 s per simulated second for a train.
# The torque limits, binding from the start, spin the active tractor (|w1| > 10 rad/s, as they
# spin the paper's vehicle) and swing the carts past 90° within 1.5 s: the jackknife check is off
# here to compare the whole run, ENDS keeps it on; the rounding differences of the two engines,
# amplified by the spin, reach 3e-9 on values of 11 rad/s: compared to 1e-9 relative too)
FAULTS = dict(faults=Faults(q_noise_std=(0.002, 0.002, 0.01, 0.01), u_noise_std=0.01,
                            measurement_delay=0.02, torque_limit=(0.6, 0.6, 0.2),
                            torque_rate_limit=30.0, limits_known=True), duration=1.5,
              jackknife_angle=math.pi)

# the weak hitch motors swing the carts past 90° under the push; reversing fast, the passive
# carts fold; the motors too weak to follow lose the reference (divergence_bound 0.5 m)
ENDS = {
    ("active", 3, "jackknifed"): dict(faults=Faults(torque_limit=(0.3, 0.3, 0.05),
                                                    torque_rate_limit=20.0, limits_known=True)),
    ("passive", 2, "jackknifed"): dict(path=StraightLine(speed=0.3).backwards(), duration=3.0),
    ("active", 2, "diverged"): dict(faults=Faults(torque_limit=0.02), divergence_bound=0.5),
    ("passive", 3, "diverged"): dict(faults=Faults(torque_limit=0.02), divergence_bound=0.5),
}


def _scenario(vehicle, n, duration=3.0, **changes):
    sc = Scenario.paper(vehicle=vehicle, trailers=n, duration=duration,
                        disturbance=PaperDisturbance(start=0.5, end=2.0))
    return sc.replace(**changes)


def _assert_same(fast, ref, what, rtol=0.0):
    assert fast.engine == "fast" and ref.engine == "reference"
    assert fast.status == ref.status, (what, fast.message, ref.message)
    assert fast.message == ref.message
    assert fast.t.shape == ref.t.shape
    for f in FIELDS:
        np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=rtol, atol=1e-9,
                                   err_msg=f"{what}: {f}")
    np.testing.assert_array_equal(fast.qp_ok, ref.qp_ok)


@pytest.mark.parametrize("variant", ["paper", "faults"])
@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("vehicle", ["active", "passive"])
def test_fast_train_matches_the_generic_loop(vehicle, n, variant):
    sc = _scenario(vehicle, n, **(FAULTS if variant == "faults" else {}))
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    assert fast.status == "ok"
    assert fast.q.shape == (fast.t.size, n + 3)
    if variant == "faults":  # the limits bind (else the test would not test them)
        assert np.any(np.abs(fast.tau) >= sc.faults.torque_limits(fast.tau.shape[1])[0] - 1e-12)
    _assert_same(fast, ref, f"{vehicle} N={n} {variant}", rtol=1e-9 if variant == "faults" else 0)


def test_fast_train_with_the_hitch_angle_limit_matches_the_generic_loop():
    """The MPC bounding every predicted hitch angle (the QP built in NumPy, not fused)."""
    sc = _scenario("active", 2, duration=2.0, mpc=MPCSettings(hitch_angle_limit=0.3))
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    assert fast.status == "ok"
    plain = simulate(sc.replace(mpc=MPCSettings()))
    assert np.max(np.abs(plain.dubar - fast.dubar)) > 1e-3  # the limit binds
    _assert_same(fast, ref, "hitch-angle limit")


@pytest.mark.parametrize("vehicle, n, status", sorted(ENDS))
def test_fast_train_ends_runs_as_the_generic_loop(vehicle, n, status):
    """A jackknifed (any hitch past 90°) or diverged train ends at the same sample, with the same
    message, in both engines."""
    sc = _scenario(vehicle, n, **ENDS[vehicle, n, status])
    fast, ref = simulate(sc), simulate(sc, engine="reference")
    assert fast.status == status
    assert fast.t[-1] < sc.duration
    _assert_same(fast, ref, f"{vehicle} N={n} {status}")


def test_one_cart_train_equals_the_paper_vehicle_on_the_fast_engine():
    """TrainVehicle(trailers=1) on the train kernels runs the paper's vehicle of the one-trailer
    kernels (two implementations of the same model, docs/model.md §13)."""
    for sc in (Scenario.paper(duration=10.0),
               Scenario.paper(duration=3.0, jackknife_angle=math.pi, faults=Faults(
                   torque_limit=(0.3, 0.3, 0.05), torque_rate_limit=20.0, limits_known=True))):
        train = simulate(sc.replace(vehicle=TrainVehicle(trailers=1)))
        paper = simulate(sc)
        assert train.engine == paper.engine == "fast" and train.status == paper.status == "ok"
        for f in ("q", "u", "tau", "surface"):
            np.testing.assert_allclose(getattr(train, f), getattr(paper, f), rtol=0, atol=1e-9)


@pytest.mark.parametrize("cls", [TrainVehicle, PassiveTrainVehicle])
def test_kernel_reduced_terms_equal_the_model(cls):
    """M̄ and C̄ u of the kernels equal the model's reduced_matrices (eq. 8) at random states,
    for carts that differ from one another."""
    rng = np.random.default_rng(7)
    for n in (1, 2, 4, 7):
        carts = [TrailerParams.paper().replace(d=rng.uniform(0.2, 0.8), a=rng.uniform(0, 0.15),
                                               m2=rng.uniform(0.3, 3.0), J2=rng.uniform(1e-3, 0.1))
                 for _ in range(n)]
        veh = cls(trailers=carts)
        k = _train_kernels.pack(veh)
        m = veh.n_u
        Mb, cu = np.empty((m, m)), np.empty(m)
        W = np.empty((_train_kernels.ROWS, n + 2))
        for _ in range(20):
            q, u = rng.normal(size=veh.n_q), rng.normal(size=m)
            _train_kernels.reduced_terms(cls is PassiveTrainVehicle, k, np.concatenate([q, u]),
                                         veh.n_q, Mb, cu, W)
            M, C, _ = veh.reduced_matrices(q, u)
            np.testing.assert_allclose(Mb, M, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(cu, C @ u, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 5])
def test_compiled_train_qp_build_equals_numpy_build(n):
    check_compiled_qp_build(TrainVehicle(trailers=n), seed=n, draws=30)


@pytest.mark.parametrize("n", [3, 4])
def test_train_qp_build_equals_the_paper_vehicles_build(n):
    """For the paper's error states (n = 3, 4) the generic build gives the one-trailer one."""
    rng = np.random.default_rng(3)
    m, S = n - 1, MPCSettings()
    Qd, Rd = np.full(n, 100.0), np.ones(m)
    umin, umax = -np.ones(m), np.ones(m)
    qe, up = rng.normal(size=n), rng.normal(size=m)
    outs = []
    for build in (_mpc_kernels.mpc_build, _mpc_kernels.mpc_build_train):
        nz = S.Nc * m
        H, f = np.full((nz + 1, nz + 1), np.nan), np.empty(nz + 1)
        bl, bu = np.empty(nz), np.empty(nz)
        build(0.12, -0.4, qe, up, n, m, S.Np, S.Nc, S.T, Qd, Rd, S.rho, umin, umax, H, f, bl,
              bu, np.zeros((S.Np, n, m)), np.zeros((S.Np, n)))
        outs.append((H, f, bl, bu))
    for a, b in zip(*outs):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
