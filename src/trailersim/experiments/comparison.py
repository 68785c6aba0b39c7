"""Controllers side by side on one scenario: the rows behind ``trailersim compare``.

Every registered controller kind (:data:`trailersim.control.registry.CONTROLLERS`) runs the same
scenario; the kind the scenario names in its ``[controller]`` table runs with the settings given
there, every other kind with its defaults and the scenario's MPC and SMC settings where it builds
on them. One row per kind (:data:`COLUMNS`): status, the error
indices of eqs. 48–49 (IAE ef, er, em), the swept-path width, the largest torque, the
final-window RMS distances of P and K, and the posture layer's solve time per step (median and
99th percentile, from the controller's ``info()["solve_time"]`` or, for the MPC,
``qp_solve_time``).
"""

from __future__ import annotations

import math

import numpy as np

from trailersim.control.registry import CONTROLLERS, ControllerSpec
from trailersim.errors import SettingsError

__all__ = ["COLUMNS", "comparison_row", "compare_controllers", "parse_kinds", "check_kinds"]

#: The columns of ``comparison.csv``, in order (units in the names).
COLUMNS = ("controller", "status", "ef", "er", "em", "swept_width_m", "peak_torque_Nm",
           "final_rms_P_m", "final_rms_K_m", "solve_time_median_ms", "solve_time_p99_ms",
           "engine", "compute_time_s", "message")

FINAL_WINDOW_S = 10.0


def parse_kinds(text: str | None) -> list[str]:
    """``"a,b,c"`` → the registered kinds, in that order (None: every registered kind)."""
    if text is None:
        return list(CONTROLLERS)
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in CONTROLLERS]
    if not kinds or bad:
        raise SettingsError(
            f"--controllers {text!r} is invalid: give a comma-separated list of "
            + ", ".join(CONTROLLERS) + (f" (unknown: {', '.join(bad)})" if bad else ""))
    if len(set(kinds)) != len(kinds):
        raise SettingsError(f"--controllers {text!r} is invalid: a controller is named twice")
    return kinds


def check_kinds(scenario, kinds) -> None:
    """Refuse, before any run, a kind that is not made for the scenario's vehicle
    (``ControllerKind.applies_to``): it would fail only when its turn comes."""
    bad = [k for k in kinds if not CONTROLLERS[k].applies_to(scenario.model)]
    if bad:
        fits = [k for k, e in CONTROLLERS.items() if e.applies_to(scenario.model)]
        raise SettingsError(
            f"--controllers {','.join(kinds)!r} is invalid: {', '.join(bad)} "
            f"{'is' if len(bad) == 1 else 'are'} not made for the vehicle "
            f"{scenario.vehicle_name!r}; leave {'it' if len(bad) == 1 else 'them'} out "
            f"(made for it: {', '.join(fits)})")


def _solve_times(result) -> np.ndarray:
    for key in ("solve_time", "qp_solve_time"):
        a = result.info.get(key)
        if a is not None and np.size(a):
            a = np.asarray(a, dtype=float)
            return a[np.isfinite(a)]
    return np.empty(0)


def comparison_row(kind: str, result) -> dict:
    """The row of ``comparison.csv`` for ``result``, run by the controller ``kind``."""
    row: dict = {"controller": kind, "status": result.status, "engine": result.engine,
                 "compute_time_s": float(result.compute_time), "message": result.message}
    if result.t.size < 2:
        return row
    m = result.metrics(swept=False)  # the width of the offsets; no body envelopes
    t = result.t
    fw = t >= t[-1] - FINAL_WINDOW_S
    eP = np.hypot(*(result.q[:, :2] - result.q_ref[:, :2]).T)
    eK = np.hypot(*(result.trailer - result.trailer_ref).T)
    st = _solve_times(result) * 1e3
    row.update(
        ef=float(m["iae"]["ef"]), er=float(m["iae"]["er"]), em=float(m["iae"]["em"]),
        swept_width_m=float(m["swept_path_width_m"]),
        peak_torque_Nm=float(np.nanmax(np.abs(result.tau))),
        final_rms_P_m=float(np.sqrt(np.mean(eP[fw] ** 2))),
        final_rms_K_m=float(np.sqrt(np.mean(eK[fw] ** 2))),
        solve_time_median_ms=float(np.median(st)) if st.size else math.nan,
        solve_time_p99_ms=float(np.percentile(st, 99)) if st.size else math.nan,
    )
    return row


def compare_controllers(scenario, kinds=None, progress=None) -> list[tuple[dict, object]]:
    """Run ``scenario`` with each controller kind; ``[(row, result), ...]`` in the kinds' order.

    Parameters
    ----------
    scenario : Scenario
        Its ``controller`` names the kind whose settings are used; the others take their
        defaults, with the scenario's MPC and SMC settings where they build on them
        (:meth:`Scenario.replace <trailersim.Scenario.replace>` keeps them).
    kinds : list of str, optional
        Registered kinds (default: every kind made for the scenario's vehicle,
        ``ControllerKind.applies_to``); a kind not made for it is refused before any run.
    progress : callable, optional
        ``progress(kind)`` before each run.

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C, also when it reached a simulation (which then ends "interrupted"): no further
        kind runs.
    """
    from trailersim.sim import simulate

    if kinds is None:  # every kind made for this vehicle
        kinds = [k for k, e in CONTROLLERS.items() if e.applies_to(scenario.model)]
    kinds = list(kinds)
    check_kinds(scenario, kinds)
    out = []
    for kind in kinds:
        spec = scenario.controller if scenario.controller.kind == kind else ControllerSpec(kind)
        if progress is not None:
            progress(kind)
        result = simulate(scenario.replace(controller=spec))
        if result.status == "interrupted":  # Ctrl-C: stop here, run nothing more
            raise KeyboardInterrupt
        out.append((comparison_row(kind, result), result))
    return out
