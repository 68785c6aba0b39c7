"""The generic closed loop (the readable engine): any vehicle model, any controller.

Every plant step ``h`` (1 ms by default):

1. the controller sees an :class:`~trailersim.control.base.Observation` — the measured
   configuration and velocities (the scenario's sensor noise and delay applied), the reference —
   and, every ``controller.rate``, returns its command (held in between);
2. the actuator applies the torque within the scenario's limits (rate, then magnitude);
3. the disturbance is sampled and projected onto the model's coordinates;
4. the sample is recorded; a hitch angle |φ − θ| beyond ``scenario.jackknife_angle`` ends the
   run (status ``"jackknifed"``, the sample kept), and with a site a body overlapping an
   obstacle (status ``"collision"``, checked in blocks, the record cut at the first overlapping
   sample; :mod:`~trailersim.sim.collision`);
5. the plant ``M̄ u̇ + C̄ u + τd = N̄ τ``, ``q̇ = S u`` advances one RK4 step
   (:func:`~trailersim.model.rk4_step`), torque and disturbance held over the step.

Steps 1–5 are the calls of a :class:`~trailersim.sim.stepper.PlantStepper`, which the Gymnasium
environments (:mod:`trailersim.gym`) step the same way.

A velocity-output controller is composed with the scenario's torque layer
(:class:`~trailersim.control.cascade.Cascade`), so the loop itself only ever applies torques.
A numerical failure (a NaN state, P beyond ``divergence_bound``) or a failing controller ends the
run: the result keeps everything recorded up to that instant and says why in ``status``.
"""

from __future__ import annotations

import time

import numpy as np

from trailersim.control.base import ControllerFailure, check_controller
from trailersim.sim.result import SimulationResult, Status
from trailersim.sim.stepper import PlantStepper

__all__ = ["run_loop"]


def _name(controller) -> str:
    r = repr(controller)
    return r if len(r) <= 80 and not r.startswith("<") else type(controller).__name__


def run_loop(sc, controller, progress=None) -> SimulationResult:
    """Run ``sc`` with ``controller`` (torque output; see :func:`trailersim.simulate`)."""
    st = PlantStepper(sc)
    rs = st.rs
    N, t = rs.N, rs.t
    ntau = st.ntau
    controller.reset(sc)
    Kc = check_controller(controller, rs.h)
    if controller.output != "torque":
        raise ControllerFailure(Status.CONTROLLER_FAILED,
                                "the loop applies torques: compose a velocity controller with a "
                                "torque layer (trailersim.control.cascade.Cascade)")

    status, message = Status.OK, "completed"
    start = time.perf_counter()
    try:
        for j in range(N):
            tau_d = st.disturbance(j)
            if progress is not None and j % 100 == 0:
                progress(t[j])
            if j % Kc == 0:
                obs = st.observation(j, tau_d)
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
                st.actuate(cmd)
            end = st.advance(j, tau_d)
            if end is not None:
                if end != Status.OK:
                    status, message = end, None
                break
    except KeyboardInterrupt:
        status, message = Status.INTERRUPTED, None
    compute_time = time.perf_counter() - start
    if progress is not None:
        progress(t[max(st.last, 0)], final=True)

    n = st.last + 1
    info = {}
    if callable(getattr(controller, "info", None)):
        try:
            info = {k: _trim(v, n) for k, v in dict(controller.info()).items()}
        except Exception as exc:  # records are a courtesy: never lose the run for them
            info = {"info_error": np.array([f"{type(exc).__name__}: {exc}"])}
    return st.result(status, message, info, "reference", _name(controller), compute_time)


def _trim(a, n: int):
    """Per-plant-step records (one row per sample called) cut to the ``n`` recorded samples."""
    a = np.asarray(a)
    return a[:n] if a.ndim >= 1 and a.shape[0] > n else a
