"""Robustness: faults, the study, atomic writes and interruptions (docs/robustness.md)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

from trailersim import _atomic as tio
from trailersim.cli import main
from trailersim.experiments.robustness import (
    CONVERGED_K_M,
    CONVERGED_P_M,
    Case,
    default_cases,
    run_case,
)
from trailersim.sim import Scenario, loop, simulate
from trailersim.sim.compiled import CompiledStepper
from trailersim.sim.faults import Faults


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_twenty_percent_mass_mismatch_still_converges(scale):
    """±20 % on every mass and inertia of the controller's model, disturbance unknown: the paper's
    experiment converges (last 10 s RMS distance of P < 1 cm, of K < 2 cm)."""
    sc = Scenario.paper(faults=Faults(model_mass_scale=scale))
    row = run_case(Case(f"mass×{scale}", "lotus", sc))
    assert row["status"] == "ok"
    assert row["final_rms_P_m"] < CONVERGED_P_M and row["final_rms_K_m"] < CONVERGED_K_M
    assert row["converged"]


def test_model_mismatch_reaches_the_controller_only():
    sc = Scenario.paper(duration=2.0, faults=Faults(model_mass_scale=1.2))
    assert sc.controller_params().m1 == pytest.approx(1.2 * sc.params.m1)
    assert sc.controller_params().d == sc.params.d  # geometry untouched
    a, b = simulate(sc), simulate(sc.replace(faults=Faults()))
    np.testing.assert_array_equal(a.q_ref, b.q_ref)
    assert not np.allclose(a.tau, b.tau)


def test_torque_limits_hold_and_rate_limits_hold():
    lim, rate = 0.3, 20.0
    sc = Scenario.paper(duration=3.0, faults=Faults(torque_limit=lim, torque_rate_limit=rate))
    res = simulate(sc)
    assert np.max(np.abs(res.tau)) <= lim + 1e-12
    assert np.max(np.abs(np.diff(res.tau, axis=0))) <= rate * sc.plant_step + 1e-12
    assert np.mean(np.abs(res.tau) >= lim - 1e-12) > 0  # the limit is actually reached


def test_measurement_delay_shifts_what_the_controller_sees():
    """With a delay of D and no noise, the SMC's error uses u from D ago: the first MPC move at
    t = 0 sees the initial state whatever D, and runs with different D differ later."""
    base = Scenario.paper(duration=2.0)
    r0 = simulate(base)
    r1 = simulate(base.replace(faults=Faults(measurement_delay=0.05)))
    np.testing.assert_allclose(r0.dubar[0], r1.dubar[0])
    assert not np.allclose(r0.u, r1.u)


def test_noise_is_seeded():
    sc = Scenario.paper(duration=2.0, faults=Faults(q_noise_std=0.01, u_noise_std=0.01))
    a, b, c = simulate(sc), simulate(sc), simulate(sc.replace(seed=3))
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)


def test_random_qp_failures_are_counted_and_bridged():
    sc = Scenario.paper(duration=10.0, faults=Faults(qp_failure_rate=0.3))
    res = simulate(sc)
    assert res.ok
    failures = int(np.sum(~res.qp_ok))
    assert 10 < failures < 60  # ~30 of 100
    assert failures == res.metrics()["qp"]["fallbacks"]


def test_bad_faults_are_refused():
    from trailersim.errors import SettingsError

    for kw, field in [({"model_mass_scale": 0}, "model_mass_scale"),
                      ({"q_noise_std": (1, 2)}, "q_noise_std"),
                      ({"measurement_delay": -0.1}, "measurement_delay"),
                      ({"torque_limit": 0.0}, "torque_limit"),
                      ({"qp_failure_rate": 1.0}, "qp_failure_rate"),
                      ({"qp_failures": (-1,)}, "qp_failures")]:
        with pytest.raises(SettingsError, match=field):
            Faults(**kw)


def test_the_grid_is_documented_and_complete():
    cases = default_cases(duration=1.0)
    names = {c.name for c in cases}
    assert {"nominal", "mass×0.8", "mass×1.2", "noise×1", "delay 50 ms", "τmax 0.2 told",
            "dist×3", "qp fail 0.3", "combined"} <= names
    assert {c.path for c in cases} == {"lotus", "figure-eight"}


def test_robustness_cli_writes_table_csv_json_and_figure(tmp_path):
    out = tmp_path / "rob"
    result = CliRunner().invoke(main, ["robustness", "--out", str(out), "--duration", "2",
                                       "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert "cases converged" in result.output
    data = json.loads((out / "robustness.json").read_text())
    assert len(data["cases"]) == len(default_cases(duration=2.0))
    assert data["run"]["version"]
    assert (out / "robustness.csv").read_text().startswith("case,path,")
    assert (out / "robustness_summary.png").stat().st_size > 10_000


def test_atomic_writer_leaves_old_file_on_interruption(tmp_path, monkeypatch):
    target = tmp_path / "metrics.json"
    tio.atomic_write_text(target, "old content\n")

    def boom(_fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(KeyboardInterrupt):
        tio.atomic_write_text(target, "new content that never lands\n" * 1000)
    assert target.read_text() == "old content\n"
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]  # no temporary left


def test_interrupted_simulation_keeps_the_completed_part(monkeypatch):
    calls = {"n": 0}
    real = CompiledStepper.run_fused

    def interrupt_at_20(self, *a, **k):  # Ctrl-C at the 20th MPC sample: one sample per call
        calls["n"] += 1
        if calls["n"] == 20:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(loop, "WHOLE_CHUNK", 100)
    monkeypatch.setattr(CompiledStepper, "run_fused", interrupt_at_20)
    res = simulate(Scenario.paper(duration=5.0))
    assert res.status == "interrupted" and "interrupted" in res.message
    assert res.t[-1] == pytest.approx(1.899, abs=1e-9)  # 19 segments of 100 plant steps done
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.tau))


def test_interrupted_paper_command_writes_nothing(tmp_path, monkeypatch):
    import trailersim.experiments.paper as paper

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(paper, "run_paper", interrupted)
    result = CliRunner().invoke(main, ["paper", "--out", str(tmp_path / "o")])
    assert result.exit_code == 130
    assert not (tmp_path / "o").exists()
