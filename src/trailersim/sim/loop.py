"""The generic closed loop (the readable engine): any vehicle model, any controller.

Every plant step ``h`` (1 ms by default):

1. the controller sees an :class:`~trailersim.control.base.Observation` — the measured
   configuration and velocities (the scenario's sensor noise and delay applied), the reference —
   and, every ``controller.rate``, returns its command (held in between);
2. the actuator applies the torque within the scenario's limits (rate, then magnitude);
3. the disturbance is sampled and projected onto the model's coordinates;
4. the sample is recorded; a hitch angle |φ − θ| beyond ``scenario.jackknife_angle`` ends the
   run (status ``"jackknifed"``, the sample kept);
5. the plant ``M̄ u̇ + C̄ u + τd = N̄ τ``, ``q̇ = S u`` advances one RK4 step
   (:func:`~trailersim.model.rk4_step`), torque and disturbance held over the step.

A velocity-output controller is composed with the scenario's torque layer
(:class:`~trailersim.control.cascade.Cascade`), so the loop itself only ever applies torques.
A numerical failure (a NaN state, P beyond ``divergence_bound``) or a failing controller ends the
run: the result keeps everything recorded up to that instant and says why in ``status``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from trailersim.control.base import (
    ControllerFailure,
    Observation,
    ReferenceSample,
    check_controller,
)
from trailersim.model import rk4_step
from trailersim.sim.result import SimulationResult, Status
from trailersim.sim.setup import prepare

__all__ = ["run_loop"]


def _name(controller) -> str:
    r = repr(controller)
    return r if len(r) <= 80 and not r.startswith("<") else type(controller).__name__


def run_loop(sc, controller, progress=None) -> SimulationResult:
    """Run ``sc`` with ``controller`` (torque output; see :func:`trailersim.simulate`)."""
    rs = prepare(sc)
    plant, model = rs.plant, rs.model
    nq, ntau = plant.n_q, plant.n_tau
    h, N, t = rs.h, rs.N, rs.t
    q_ref, u_ref, udot_ref = rs.q_ref, rs.u_ref, rs.udot_ref
    trailer_ref = rs.trailer_refs[:, -1]  # K_r of the last cart, as plant.trailer_point
    ur_model = plant.reference_inputs(u_ref)
    udr_model = plant.reference_inputs(udot_ref)
    controller.reset(sc)
    Kc = check_controller(controller, h)
    if controller.output != "torque":
        raise ControllerFailure(Status.CONTROLLER_FAILED,
                                "the loop applies torques: compose a velocity controller with a "
                                "torque layer (trailersim.control.cascade.Cascade)")

    x = rs.x0.copy()
    tau = np.zeros(ntau)
    tau_prev = np.zeros(ntau)
    Q, U, QE, TAU = rs.records()

    def measured(j: int) -> tuple[np.ndarray, np.ndarray]:
        """What the controller sees at sample j: the state ``delay`` steps ago, plus noise."""
        jd = j - rs.delay
        if jd >= j or (jd < 0 and j == 0):
            base_q, base_u = x[:nq], x[nq:]
        else:
            base_q, base_u = Q[max(jd, 0)], U[max(jd, 0)]
        return base_q + rs.NQ[j], base_u + rs.NU[j]

    status, message = Status.OK, "completed"
    last = -1
    start = time.perf_counter()
    try:
        for j in range(N):
            tau_d = plant.project_disturbance(x[:nq], rs.tau_d_all[j])
            if progress is not None and j % 100 == 0:
                progress(t[j])
            if j % Kc == 0:
                qm, um = measured(j)
                obs = Observation(
                    t=float(t[j]), k=j, q=qm, u=um,
                    ref=ReferenceSample(q_ref[j], ur_model[j], udr_model[j], trailer_ref[j]),
                    reference=rs.reference, model=model, disturbance=tau_d, dt=h)
                try:
                    cmd = np.asarray(controller.step(obs), dtype=float)
                except ControllerFailure as exc:
                    status, message = exc.status, exc.message
                    break
                except (KeyboardInterrupt, MemoryError):
                    raise
                except Exception as exc:  # a user's controller: a status, not a crash
                    status = Status.CONTROLLER_FAILED
                    message = (f"the controller {_name(controller)} raised at t = {t[j]:.3f} s: "
                               f"{type(exc).__name__}: {exc}")
                    break
                if cmd.shape != (ntau,) or not np.all(np.isfinite(cmd)):
                    status = Status.CONTROLLER_FAILED
                    message = (f"the controller {_name(controller)} returned {cmd!r} at "
                               f"t = {t[j]:.3f} s: expected {ntau} finite torques")
                    break
                # the actuator: rate, then magnitude limits
                lo, hi = tau_prev - rs.rate_lim * h, tau_prev + rs.rate_lim * h
                tau = np.clip(np.clip(cmd, lo, hi), -rs.tau_lim, rs.tau_lim)
            tau_prev = tau
            QE[j] = plant.posture_error(x[:nq], q_ref[j])
            Q[j], U[j], TAU[j] = x[:nq], x[nq:], tau
            last = j
            if rs.jackknife_index(sc, Q, j, j + 1) == j:
                status, message = Status.JACKKNIFED, None
                break
            if j == N - 1:
                break
            try:
                with np.errstate(all="ignore"):
                    qn, un = rk4_step(plant, x[:nq], x[nq:], tau, tau_d, h)
            except (ValueError, OverflowError):  # math.cos(inf) and the like: a NaN state
                status, message = Status.NAN, None
                break
            x = np.concatenate([qn, un])
            if not np.all(np.isfinite(x)):
                status, message = Status.NAN, None
                break
            if math.hypot(x[0] - q_ref[j + 1, 0], x[1] - q_ref[j + 1, 1]) > sc.divergence_bound:
                status, message = Status.DIVERGED, None
                break
    except KeyboardInterrupt:
        status, message = Status.INTERRUPTED, None
    compute_time = time.perf_counter() - start
    if progress is not None:
        progress(t[max(last, 0)], final=True)

    n = last + 1
    info = {}
    if callable(getattr(controller, "info", None)):
        try:
            info = {k: _trim(v, n) for k, v in dict(controller.info()).items()}
        except Exception as exc:  # records are a courtesy: never lose the run for them
            info = {"info_error": np.array([f"{type(exc).__name__}: {exc}"])}
    return rs.result(sc, status, message, n, (Q, U, QE, TAU), info, "reference",
                     _name(controller), compute_time)


def _trim(a, n: int):
    """Per-plant-step records (one row per sample called) cut to the ``n`` recorded samples."""
    a = np.asarray(a)
    return a[:n] if a.ndim >= 1 and a.shape[0] > n else a
