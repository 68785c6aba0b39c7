"""The robustness study behind ``trailersim robustness``: a documented grid of faults.

Every case is the paper's experiment (active articulation, 80 s, the disturbance of eq. 47
unknown to the controller) with one fault — or a combination — injected, on two paths: the
paper's lotus and a figure eight (Gerono, half-width 2 m, 80 s; tightest turn 0.42 m). The grid
(:func:`default_cases`):

- ``nominal``: no fault;
- ``mass×s``: the controller's masses and inertias are the plant's × s (0.5, 0.8, 1.2, 2.0);
- ``noise×k``: Gaussian sensor noise, σ = k × (2 mm, 2 mm, 0.01 rad, 0.01 rad) on q and
  k × 0.01 on u (k = 1, 5);
- ``delay Δ``: every measurement Δ late (20, 50, 100, 200 ms);
- ``τmax L``: torque saturation at L N m on every actuator (0.5, 0.2, 0.1), told / not told;
- ``rate R``: torque rate limit R N m/s (5, 1);
- ``dist×k``: eq. 47 scaled by k (3, 10); ``dist long``: eq. 47 over 10–70 s; ``dist step``:
  a step of [0.3, 0.05, 0.05] from 30 s; ``dist sine``: a 0.5 rad/s sinusoid of amplitude
  [0.2, 0.05, 0.05];
- ``qp fail p``: each QP fails with probability p (0.1, 0.3, 0.6), bridged by the fallback;
- ``combined``: mass×1.2, noise×1, delay 20 ms, τmax 0.5 N m (told), dist×3.

Every case can be run by several controllers (``default_cases(controllers=("paper", "dob"))``,
the kinds of :data:`trailersim.control.registry.CONTROLLERS`): the controller is then a column of
the table. The ``"dob"`` controller is designed with the scenario's actuator limits and
measurement delay (docs/controllers.md), so "untold" in a case's name refers to the paper's
controller.

Per case: the run's status; **converged** — the run completed and, over its last 10 s, the RMS
distance of P from its reference is below 1 cm and that of K below 2 cm
(:data:`CONVERGED_P_M`, :data:`CONVERGED_K_M`); the final-window RMS and the peak (after 20 s)
errors of tractor and trailer; ū-bound violations (steps where |ū| exceeds its bound);
saturation (the fraction of samples at a torque limit); QP failures and fallbacks; the trailer
index er (∫|e| dt). A case that fails is a finding, reported in the table, never hidden.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from trailersim.control.mpc_settings import MPCSettings
from trailersim.control.registry import ControllerSpec
from trailersim.paths import FigureEight, Lotus
from trailersim.sim import Scenario, simulate
from trailersim.sim.disturbance import PaperDisturbance, Scaled, Sinusoid, Step
from trailersim.sim.faults import Faults

__all__ = ["Case", "default_cases", "run_case", "run_robustness", "format_table",
           "CONVERGED_P_M", "CONVERGED_K_M"]

CONVERGED_P_M = 0.01
CONVERGED_K_M = 0.02
FINAL_WINDOW_S = 10.0
TRANSIENT_S = 20.0


@dataclass(frozen=True)
class Case:
    """One case of the grid: a name, the path's name, the scenario (whose ``controller`` runs
    it), and the controller's kind."""

    name: str
    path: str
    scenario: Scenario
    controller: str = "paper"


def _fault_grid() -> list[tuple[str, dict]]:
    noise = lambda k: Faults(q_noise_std=(0.002 * k, 0.002 * k, 0.01 * k, 0.01 * k),  # noqa: E731
                             u_noise_std=0.01 * k)
    grid: list[tuple[str, dict]] = [("nominal", {})]
    grid += [(f"mass×{s:g}", {"faults": Faults(model_mass_scale=s)}) for s in (0.5, 0.8, 1.2, 2.0)]
    grid += [(f"noise×{k}", {"faults": noise(k)}) for k in (1, 5)]
    grid += [(f"delay {1000 * d:.0f} ms", {"faults": Faults(measurement_delay=d)})
             for d in (0.02, 0.05, 0.1, 0.2)]
    for lim in (0.5, 0.2, 0.1):
        for told in (True, False):
            grid.append((f"τmax {lim:g} {'told' if told else 'untold'}",
                         {"faults": Faults(torque_limit=lim, limits_known=told)}))
    grid += [(f"rate {r:g} N m/s", {"faults": Faults(torque_rate_limit=r)}) for r in (5.0, 1.0)]
    grid += [(f"dist×{k}", {"disturbance": Scaled(PaperDisturbance(), k)}) for k in (3, 10)]
    grid += [
        ("dist long", {"disturbance": PaperDisturbance(start=10.0, end=70.0)}),
        ("dist step", {"disturbance": Step((0.3, 0.05, 0.05), time=30.0)}),
        ("dist sine", {"disturbance": Sinusoid((0.2, 0.05, 0.05), omega=0.5)}),
    ]
    grid += [(f"qp fail {p:g}", {"faults": Faults(qp_failure_rate=p)}) for p in (0.1, 0.3, 0.6)]
    grid.append(("combined", {
        "faults": Faults(model_mass_scale=1.2, q_noise_std=(0.002, 0.002, 0.01, 0.01),
                         u_noise_std=0.01, measurement_delay=0.02, torque_limit=0.5,
                         limits_known=True),
        "disturbance": Scaled(PaperDisturbance(), 3.0),
    }))
    return grid


def default_cases(duration: float = 80.0, controllers=("paper",)) -> list[Case]:
    """The documented grid on the lotus and on a figure eight (see the module docstring), run by
    each of ``controllers`` (registered kinds, with their default settings)."""
    paths = {"lotus": Lotus(), "figure-eight": FigureEight(size=2.0, period=80.0)}
    specs = [ControllerSpec(k) for k in controllers]
    cases = []
    for spec in specs:
        for pname, path in paths.items():
            base = Scenario.paper(path=path, duration=duration, controller=spec)
            for name, changes in _fault_grid():
                cases.append(Case(name, pname, base.replace(**changes), spec.kind))
    return cases


def run_case(case: Case) -> dict:
    """Simulate one case and measure it; never raises for a failed run (it is a row)."""
    sc = case.scenario
    row: dict = {"case": case.name, "path": case.path, "controller": case.controller}
    try:
        res = simulate(sc)
    except Exception as exc:  # a refused scenario is a finding too
        row.update(status="error", message=f"{type(exc).__name__}: {exc}", converged=False)
        return row
    if res.status == "interrupted":  # Ctrl-C reached the simulation: stop the grid here
        raise KeyboardInterrupt
    t = res.t
    eP = np.hypot(res.q[:, 0] - res.q_ref[:, 0], res.q[:, 1] - res.q_ref[:, 1])
    eK = np.hypot(res.trailer[:, 0] - res.trailer_ref[:, 0],
                  res.trailer[:, 1] - res.trailer_ref[:, 1])
    complete = res.ok
    fw = t >= t[-1] - FINAL_WINDOW_S
    late = t >= min(TRANSIENT_S, t[-1])
    rmsP = float(np.sqrt(np.mean(eP[fw] ** 2)))
    rmsK = float(np.sqrt(np.mean(eK[fw] ** 2)))
    m = res.ubar.shape[1]
    mpc = sc.controller.mpc if sc.controller.mpc is not None else MPCSettings()
    lo = np.asarray(mpc.ubar_min[:m]) - 1e-9
    hi = np.asarray(mpc.ubar_max[:m]) + 1e-9
    violations = int(np.sum(np.any((res.ubar < lo) | (res.ubar > hi), axis=1)))
    lim = sc.faults.torque_limit
    sat = float(np.mean(np.any(np.abs(res.tau) >= np.asarray(lim[:m]) - 1e-12, axis=1))) \
        if lim else 0.0
    # the grid reads the indices and offsets only: no swept-path analysis (0.3 s a case)
    metrics = res.metrics(transient=TRANSIENT_S, swept=False) if t.size > 1 else None
    row.update(
        status=res.status,
        message=res.message,
        t_end_s=float(t[-1]),
        converged=bool(complete and rmsP < CONVERGED_P_M and rmsK < CONVERGED_K_M),
        final_rms_P_m=rmsP,
        final_rms_K_m=rmsK,
        peak_P_m=float(eP[late].max()) if late.any() else float("nan"),
        peak_K_m=float(eK[late].max()) if late.any() else float("nan"),
        ubar_violations=violations,
        saturated_fraction=sat,
        peak_torque_Nm=float(np.nanmax(np.abs(res.tau))),
        qp_failures=int(np.sum(~res.qp_ok)),
        fallbacks=int(np.sum(res.qp_fallback != "")),
        er_iae=float(metrics["iae"]["er"]) if metrics else float("nan"),
        swept_path_width_m=float(metrics["swept_path_width_m"]) if metrics else float("nan"),
    )
    return row


def run_robustness(cases: list[Case] | None = None, workers: int | None = None,
                   progress=None) -> list[dict]:
    """Run the cases (default: :func:`default_cases`) on the batch engines (local processes, or
    in this process with ``workers=1``); rows in case order."""
    from trailersim.batch.engines import run_processes, run_serial
    from trailersim.batch.runner import MAX_WORKERS
    from trailersim.errors import SettingsError

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= MAX_WORKERS):
        raise SettingsError(f"workers = {workers!r} is invalid: must be an integer from 1 to "
                            f"{MAX_WORKERS} (MAX_WORKERS); one process per core is the fastest")
    cases = default_cases() if cases is None else cases
    workers = workers or os.cpu_count() or 1
    items = list(enumerate(cases))
    if workers == 1:
        results = run_serial(items, func=_run_numbered)
    else:
        results = run_processes(items, workers, func=_run_numbered, failed=_numbered_failure)
    rows: list = [None] * len(cases)
    for done, (i, row) in enumerate(results, start=1):
        rows[i] = row
        if progress:
            progress(done, len(cases))
    return rows


def _run_numbered(item: tuple[int, Case]) -> tuple[int, dict]:
    """:func:`run_case` of ``(position, case)``, for the engines (which yield in completion
    order)."""
    i, case = item
    return i, run_case(case)


def _numbered_failure(item: tuple[int, Case], status: str, message: str) -> tuple[int, dict]:
    """The row of a case whose worker process died or raised."""
    i, case = item
    return i, {"case": case.name, "path": case.path, "controller": case.controller,
               "status": status, "message": message, "converged": False}


def format_table(rows: list[dict]) -> str:
    """The robustness table for the terminal."""
    head = (f"  {'controller':10s} {'path':12s} {'case':20s} {'status':13s} {'conv':4s} "
            f"{'P rms':>8s} {'K rms':>8s} {'P peak':>8s} {'K peak':>8s} {'sat':>5s} {'fb':>4s} "
            f"{'er':>8s}")
    kinds = sorted({r.get("controller", "paper") for r in rows})
    lines = [f"Robustness of the controllers {', '.join(kinds)} (active articulation, "
             "disturbance unknown)",
             f"converged: completed, and the last {FINAL_WINDOW_S:g} s RMS distance of P < "
             f"{100 * CONVERGED_P_M:g} cm and of K < {100 * CONVERGED_K_M:g} cm; peaks after "
             f"{TRANSIENT_S:g} s; errors in m", "", head]

    def f(x, w=8, p=4):
        return f"{x:{w}.{p}f}" if isinstance(x, float) and math.isfinite(x) else f"{'—':>{w}s}"

    for r in rows:
        lines.append(
            f"  {r.get('controller', 'paper'):10s} {r['path']:12s} {r['case']:20s} "
            f"{r['status']:13s} {'yes' if r.get('converged') else 'NO':4s} "
            f"{f(r.get('final_rms_P_m'))} "
            f"{f(r.get('final_rms_K_m'))} {f(r.get('peak_P_m'))} {f(r.get('peak_K_m'))} "
            f"{f(r.get('saturated_fraction'), 5, 2)} {r.get('fallbacks', 0):4d} "
            f"{f(r.get('er_iae'), 8, 1)}"
        )
    n_ok = sum(1 for r in rows if r.get("converged"))
    lines.append("")
    lines.append(f"{n_ok} of {len(rows)} cases converged.")
    for r in rows:
        if not r.get("converged"):
            lines.append(f"  not converged: {r.get('controller', 'paper')} / {r['path']} / "
                         f"{r['case']}: {r['status']} — "
                         f"{r.get('message', '')}")
    return "\n".join(lines)
