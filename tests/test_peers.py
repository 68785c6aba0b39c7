"""The benchmark's peers: the same MPC in cvxpy and do-mpc gives the same moves as ours.

The peers are in the test extra (``pip install '.[test]'``). Without them these tests skip on a
developer's machine, but fail in CI (``CI=true``, as GitHub Actions and most CI services set it),
so that a broken install cannot pass for a green run.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import subprocess
import sys

import numpy as np
import pytest

from trailersim.bench.peers import compare_peers, mpc_inputs_from_result
from trailersim.control.mpc import LTVMPC, MPCSettings
from trailersim.errors import SettingsError
from trailersim.sim import Scenario, simulate

TOL = 1e-5  # same formulation: moves agree to this (measured ~1e-9 cvxpy, ~2e-7 do-mpc)
IN_CI = os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def require(module: str):
    """Import a peer's package: skip without it locally, fail without it in CI."""
    if IN_CI:
        try:
            return importlib.import_module(module)
        except ImportError as exc:
            pytest.fail(f"{module} is missing in CI ({exc}): the test extra must install it, "
                        "pip install '.[test]'")
    return pytest.importorskip(module)


@pytest.fixture(scope="module")
def paper_run():
    """The first 5 s of the paper's run: 50 MPC steps, the first ones on the Δū bounds."""
    result = simulate(Scenario.paper(duration=5.0))
    assert result.status == "ok"
    return result


@pytest.fixture(scope="module")
def steps(paper_run):
    return mpc_inputs_from_result(paper_run)


def _passive_cases(count=20, seed=0):
    rng = np.random.default_rng(seed)  # large errors: the Δū and ū bounds are hit
    return [
        (rng.uniform(-1, 1, 3) * [0.5, 0.5, 0.6], rng.uniform(-0.8, 0.8, 2),
         float(rng.uniform(0.05, 0.3)), float(rng.uniform(-0.5, 0.5)))
        for _ in range(count)
    ]


def test_reconstructed_inputs_reproduce_the_runs_moves(paper_run, steps):
    """Feeding the reconstructed (qe, ū(t−1), vr, w1r) to a fresh controller gives result.dubar
    (bit-exact with the run's own QP build; the readable and compiled builds differ by ~1e-13)."""
    assert len(steps) == len(paper_run.dubar) == 50
    np.testing.assert_array_equal(steps[0][1], np.zeros(3))  # ū(−1) = 0
    mpc = LTVMPC(paper_run.scenario.controller.mpc, model="active")
    moves = np.array([mpc.step(*s).dubar for s in steps])
    np.testing.assert_allclose(moves, paper_run.dubar, rtol=0, atol=1e-12)
    # an off-by-one in the reconstruction is caught by the helper's own replay check
    shifted = dataclasses.replace(
        paper_run, info={**paper_run.info, "dubar": np.roll(paper_run.dubar, 1, axis=0)})
    with pytest.raises(ValueError, match="cannot be replayed"):
        mpc_inputs_from_result(shifted)


def test_the_run_starts_on_the_move_bounds(paper_run):
    """The comparison covers active constraints: the first move sits on the Δū bounds."""
    s = MPCSettings.paper()
    first = paper_run.dubar[0]
    on_bound = np.isclose(first, s.dubar_min, atol=1e-9) | np.isclose(first, s.dubar_max, atol=1e-9)
    assert on_bound.sum() >= 2


def test_cvxpy_gives_our_moves(steps):
    require("cvxpy")
    from trailersim.bench.peers import CvxpyMPC

    assert CvxpyMPC().problem.is_dpp()
    res = compare_peers(steps, peers=("cvxpy",))
    cv = res["cvxpy"]
    assert cv["available"] and cv["failures"] == 0 and cv["n_steps"] == 50
    assert cv["max_move_diff"] < TOL
    for who in ("cvxpy", "ours"):
        assert 0 < res[who]["mpc_step_us_median"] <= res[who]["mpc_step_us_p99"]
    assert cv["ratio_interleaved"] > 0 and cv["ratio_isolated"] > 0 and cv["setup_s"] > 0
    alone = res["ours"]["isolated"]
    assert 0 < alone["mpc_step_us_median"] <= alone["mpc_step_us_p99"]
    assert cv["ratio_isolated"] == pytest.approx(
        cv["isolated"]["mpc_step_us_median"] / alone["mpc_step_us_median"])


def test_cvxpy_soft_bounds_and_passive_vehicle(steps):
    """Soft ū bounds (ε active: ū(t−1) outside tight bounds) and the passive vehicle."""
    require("cvxpy")
    soft = MPCSettings(soft_ubar_bounds=True, ubar_min=-0.3, ubar_max=0.3)
    res = compare_peers(steps, soft, peers=("cvxpy",), max_steps=20, isolated=False)
    assert res["cvxpy"]["max_move_diff"] < TOL
    res = compare_peers(_passive_cases(), kind="passive", peers=("cvxpy",), isolated=False)
    assert res["cvxpy"]["max_move_diff"] < TOL


def test_do_mpc_gives_our_moves(steps):
    """With the control horizon emulated exactly (move mask), do-mpc solves our QP: 1e-5."""
    require("do_mpc")
    res = compare_peers(steps, peers=("do_mpc",))
    dm = res["do_mpc"]
    assert dm["available"] and dm["failures"] == 0
    assert dm["max_move_diff"] < TOL
    assert 0 < dm["mpc_step_us_median"] <= dm["mpc_step_us_p99"]
    passive = compare_peers(_passive_cases(10), kind="passive", peers=("do_mpc",), isolated=False)
    assert passive["do_mpc"]["max_move_diff"] < TOL


def test_do_mpc_native_horizon_is_a_different_problem(steps):
    """do-mpc's own formulation (a move at each of the Np steps) differs: measured ~3e-3."""
    require("do_mpc")
    res = compare_peers(steps, peers=("do_mpc",), max_steps=20, isolated=False,
                        peer_options={"do_mpc": {"emulate_control_horizon": False}})
    assert 1e-4 < res["do_mpc"]["max_move_diff"] < 5e-2


def test_max_steps_subsamples_evenly(steps):
    res = compare_peers(steps, peers=(), max_steps=7)
    assert res["ours"]["n_steps"] == 7
    with pytest.raises(ValueError):
        compare_peers(steps, peers=("acados",))


def test_missing_peer_is_reported_not_raised(steps, monkeypatch):
    monkeypatch.setitem(sys.modules, "cvxpy", None)  # import cvxpy -> ImportError
    res = compare_peers(steps, peers=("cvxpy",), max_steps=3)
    assert res["cvxpy"]["available"] is False
    assert "not installed" in res["cvxpy"]["reason"]
    assert res["ours"]["n_steps"] == 3


def test_require_fails_in_ci_and_skips_elsewhere(monkeypatch):
    monkeypatch.setitem(sys.modules, "no_such_peer", None)  # import -> ImportError
    monkeypatch.setattr(sys.modules[__name__], "IN_CI", True)
    with pytest.raises(pytest.fail.Exception, match="missing in CI"):
        require("no_such_peer")
    monkeypatch.setattr(sys.modules[__name__], "IN_CI", False)
    with pytest.raises(pytest.skip.Exception):
        require("no_such_peer")


def test_peers_are_not_imported_with_the_module():
    code = ("import sys, trailersim.bench.peers; "
            "print(sorted(m for m in ('cvxpy', 'do_mpc', 'casadi') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_peers_refuse_what_they_do_not_implement():
    require("cvxpy")
    require("do_mpc")
    from trailersim.bench.peers import CvxpyMPC, DoMPC

    hitch = MPCSettings(hitch_angle_limit=1.0)
    with pytest.raises(SettingsError, match="hitch_angle_limit"):
        CvxpyMPC(hitch)
    with pytest.raises(SettingsError, match="hitch_angle_limit"):
        DoMPC(hitch)
    with pytest.raises(SettingsError, match="soft_ubar_bounds"):
        DoMPC(MPCSettings(soft_ubar_bounds=True))
