"""The closed loop: one driver for every controller, on either stepper.

:func:`run` resets the controller, asks it how it runs compiled
(``controller.compiled_for(model)``, :mod:`trailersim.control.compiled`) and drives the plant:

- **compiled** (``result.engine == "fast"``): the controller's outer part is called in Python at
  its own rate (a posture controller, a policy, a torque law; the paper's MPC as one fused
  compiled call per sample) and the plant, the actuator, the measurement and the torque layer
  advance between two calls in one compiled segment
  (:class:`~trailersim.sim.compiled.CompiledStepper`). A torque controller without a compiled
  form is called at its rate and its torque held, on the compiled plant;
- **readable** (``"reference"``): the whole controller in Python at its rate and every plant
  step in Python (:class:`~trailersim.sim.stepper.ReadableStepper`) — the oracle the tests hold
  the compiled engine to (to 1e-9).

The loop itself (:func:`drive`): at every call of the outer part (every ``steps_per_call`` plant
steps) it observes, calls, checks the command and advances the stepper to the next call; the
stepper's end checks end the run (jackknifed, collision, NaN, diverged). A controller that raises
:class:`~trailersim.control.base.ControllerFailure` ends the run with its status; any other
exception, or a non-finite command of the wrong size, with ``"controller_failed"``; Ctrl-C with
``"interrupted"``. The result keeps everything recorded up to that instant.
"""

from __future__ import annotations

import time

import numpy as np

from trailersim.control.base import ControllerFailure, check_controller
from trailersim.control.compiled import torque_plan
from trailersim.errors import SettingsError
from trailersim.sim.result import SimulationResult, Status
from trailersim.sim.setup import prepare
from trailersim.sim.stepper import ReadableStepper

__all__ = ["run", "run_loop", "drive"]


def _name(controller) -> str:
    r = repr(controller)
    return r if len(r) <= 80 and not r.startswith("<") else type(controller).__name__


def run(sc, controller, engine: str = "auto", progress=None) -> SimulationResult:
    """Run ``sc`` with the torque-output ``controller`` (see :func:`trailersim.simulate`) on the
    compiled engine when the vehicle has compiled dynamics and ``engine`` allows it."""
    controller.reset(sc)
    rs = prepare(sc)
    controller_steps = check_controller(controller, rs.h)  # plant steps per call
    if controller.output != "torque":
        raise ControllerFailure(Status.CONTROLLER_FAILED,
                                "the loop applies torques: compose a velocity controller with a "
                                "torque layer (trailersim.control.cascade.Cascade)")
    name = _name(controller)
    stepper = plan = None
    if engine != "reference":
        from trailersim.sim.compiled import CompiledStepper, compiled_plants

        if compiled_plants(rs) is not None:
            ask = getattr(controller, "compiled_for", None)
            plan = ask(rs.model) if callable(ask) else None
            if plan is None:
                plan = torque_plan(controller, controller_steps, name)
            stepper = CompiledStepper(sc, rs, plan.law, plan.layer, plan.predictor)
        elif engine == "fast":
            raise SettingsError(f"engine = 'fast' cannot run the vehicle {sc.vehicle_name!r}: it "
                                "has no compiled dynamics (use engine='auto' or 'reference')")
    if stepper is None:
        stepper = ReadableStepper(sc, rs)
        outer, steps_per_call, skip_final, call = controller, controller_steps, False, None
        check = _torque_check(rs.plant.n_tau, name)
    else:
        outer, steps_per_call, skip_final = plan.outer, plan.rate_steps, plan.skip_final
        call = (lambda j: stepper.fused_step(plan.fused)) if plan.fused is not None else None
        check = (_velocity_check(rs.plant.n_u, type(outer).__name__) if plan.layer is not None
                 else _torque_check(rs.plant.n_tau, name))
    whole = None
    if plan is not None and plan.fused is not None and hasattr(time, "CLOCK_MONOTONIC"):
        run_state = plan.fused.fused_run()
        if run_state is not None:
            def whole(j0, jstop):
                return stepper.run_fused(run_state, steps_per_call, j0, jstop, skip_final)
    status, message, compute_time = drive(stepper, outer, steps_per_call, check, name,
                                          skip_final=skip_final, call=call, progress=progress,
                                          whole=whole)
    n = stepper.last + 1
    try:
        if plan is None:
            info = dict(controller.info()) if callable(getattr(controller, "info", None)) else {}
        else:
            info = plan.info(stepper.records_of_layer(n))
        info = {k: _trim(v, n) for k, v in info.items()}
    except Exception as exc:  # records are a courtesy: never lose the run for them
        info = {"info_error": np.array([f"{type(exc).__name__}: {exc}"])}
    return stepper.result(status, message, info, plan.name if plan else name, compute_time)


def run_loop(sc, controller, progress=None) -> SimulationResult:
    """Run ``sc`` with ``controller`` (torque output) in the readable engine."""
    return run(sc, controller, "reference", progress)


#: Plant steps a whole-run compiled call covers before returning to Python (Ctrl-C): 10 s of the
#: default plant step, a few milliseconds; with a progress report, :data:`PROGRESS_CHUNK`.
WHOLE_CHUNK = 10_000
#: The same when a progress callback is given: it is called every simulated second.
PROGRESS_CHUNK = 1_000


def drive(stepper, outer, steps_per_call: int, check, name: str, *, skip_final: bool = False,
          call=None, progress=None, whole=None) -> tuple[str, str | None, float]:
    """Drive ``stepper`` with ``outer`` called every ``steps_per_call`` plant steps (the module
    docstring).

    ``check(cmd, t)`` validates a command (raising :class:`ControllerFailure`); ``call(j)``, if
    given, replaces observing and calling ``outer`` (a fused compiled step, checked by itself);
    ``skip_final``: no call at the run's last sample once one was made; ``whole(j0, jstop)``, if
    given, runs the controller and the plant together in compiled calls from ``j0`` towards
    ``jstop`` and returns ``(end status or None, next sample)``. Returns the status, its message
    (None: the stepper's own) and the compute time [s].
    """
    rs = stepper.rs
    N, t = rs.N, rs.t
    status, message = Status.OK, "completed"
    start = time.perf_counter()
    j0, called, cmd, next_progress = 0, False, None, 0
    chunk = WHOLE_CHUNK if progress is None else min(WHOLE_CHUNK, PROGRESS_CHUNK)
    try:
        while whole is not None and j0 < N:
            if progress is not None:
                progress(t[j0])
            try:
                end, j0 = whole(j0, min(j0 + chunk, N))
            except ControllerFailure as exc:
                status, message = exc.status, exc.message
                break
            if end is not None:
                if end != Status.OK:
                    status, message = end, None
                break
        while whole is None and j0 < N:
            final = j0 == N - 1
            if j0 % steps_per_call == 0 and not (final and skip_final and called):
                try:
                    if call is not None:
                        call(j0)
                    else:
                        obs = stepper.observation(j0)
                        cmd = np.asarray(outer.step(obs), dtype=float)
                        check(cmd, obs.t)
                except ControllerFailure as exc:
                    status, message = exc.status, exc.message
                    break
                except (KeyboardInterrupt, MemoryError):
                    raise
                except Exception as exc:  # a user's controller: a status, not a crash
                    status = Status.CONTROLLER_FAILED
                    message = (f"the controller {name} raised at t = {t[j0]:.3f} s: "
                               f"{type(exc).__name__}: {exc}")
                    break
                called = True
            if progress is not None and j0 >= next_progress:
                progress(t[j0])
                next_progress = j0 + 100
            j1 = N if final else min(j0 + steps_per_call, N - 1)
            end = stepper.advance(j0, j1, cmd)
            if end is not None:
                if end != Status.OK:
                    status, message = end, None
                break
            j0 = j1
        if progress is not None:  # (a Ctrl-C during the last report is one during the run)
            progress(t[max(stepper.last, 0)], final=True)
    except KeyboardInterrupt:
        status, message = Status.INTERRUPTED, None
    compute_time = time.perf_counter() - start
    return status, message, compute_time


def _torque_check(ntau: int, name: str):
    def check(cmd, t):
        if cmd.shape != (ntau,) or not np.all(np.isfinite(cmd)):
            raise ControllerFailure(Status.CONTROLLER_FAILED,
                                    f"the controller {name} returned {cmd!r} at t = {t:.3f} s: "
                                    f"expected {ntau} finite torques")
    return check


def _velocity_check(m: int, name: str):
    def check(cmd, t):
        if cmd.shape != (m,) or not np.all(np.isfinite(cmd)):
            raise ControllerFailure(Status.CONTROLLER_FAILED,
                                    f"{name}.step returned {cmd!r} at t = {t:.3f} s: expected {m} "
                                    "finite desired velocities")
    return check


def _trim(a, n: int):
    """Per-plant-step records (one row per sample called) cut to the ``n`` recorded samples."""
    a = np.asarray(a)
    return a[:n] if a.ndim >= 1 and a.shape[0] > n else a
