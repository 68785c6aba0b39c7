"""Simulation: the scenario, the engines, the result.

:func:`simulate` runs a :class:`Scenario` with a controller (the paper's two-level controller of
Fig. 4 by default) and returns a :class:`SimulationResult`. Two engines compute the same runs:

- ``"fast"``: the compiled engine (:mod:`trailersim.sim.compiled`) — any controller, its outer
  part called in Python at its own rate, the plant and the torque layer compiled in between —
  for every vehicle with compiled dynamics (``model.compiled_plant()``: the built-ins);
- ``"reference"``: the readable loop — any vehicle model, any controller of the protocol
  (:mod:`trailersim.control.base`), every plant step in Python; the oracle the compiled engine
  is tested against to 1e-9.

Both are driven by the one loop of :mod:`trailersim.sim.loop`. ``engine="auto"`` (the default)
takes the compiled one whenever the vehicle has compiled dynamics; ``result.engine`` says which
ran.
"""

from __future__ import annotations

import time
import warnings

from trailersim.errors import SettingsError, TrailersimWarning
from trailersim.sim.result import CONTROLLER_RECORDS, SimulationResult, Status
from trailersim.sim.scenario import PAPER_INITIAL_ERROR, Scenario

__all__ = ["Scenario", "SimulationResult", "Status", "simulate", "ENGINES",
           "PAPER_INITIAL_ERROR", "CONTROLLER_RECORDS"]

ENGINES = ("auto", "fast", "reference")


def simulate(scenario: Scenario, controller=None, *, engine: str = "auto",
             fail_mpc_at: set[int] | None = None, progress=None) -> SimulationResult:
    """Run one closed-loop simulation of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        What to simulate.
    controller : object, optional
        Any controller of the protocol (:class:`~trailersim.control.base.Controller`: ``rate``,
        ``output``, ``reset(scenario)``, ``step(obs)``). A ``"velocity"`` controller is tracked
        by the scenario's torque layer (the paper's SMC with ``scenario.controller.smc``); a
        ``"torque"`` controller is applied directly. Default: the kind ``scenario.controller``
        names, built with its settings (:mod:`trailersim.control.registry`); for the default
        ``"paper"`` kind, ``Cascade.paper(spec.mpc, spec.smc)``.
    engine : {"auto", "fast", "reference"}
        "auto": "fast" (compiled) when the vehicle has compiled dynamics, else "reference"
        (readable). "fast" refuses a vehicle without them.
    fail_mpc_at : set of int, optional
        MPC step indices at which the QP is treated as failed, in addition to
        ``scenario.faults.qp_failures``, to exercise the fallback: an option of the scenario's
        ``"paper"`` kind, passed to its builder (``MPCPosture(fail_at=...)``); refused with
        another controller.
    progress : callable, optional
        ``progress(t, duration)``, called with the simulated time reached, at most about twice a
        second of wall time (and once at the end): for a progress bar on long runs.

    Returns
    -------
    SimulationResult
        The time series up to the end, or up to the failure (see ``status``). A numerical or a
        controller's failure never raises: it ends the run and is reported.

    Examples
    --------
    >>> import trailersim as ts
    >>> res = ts.simulate(ts.Scenario.paper(duration=1.0))
    >>> res.status, res.engine
    ('ok', 'fast')
    """
    if not isinstance(scenario, Scenario):
        raise SettingsError(f"scenario = {scenario!r} is invalid: give a trailersim.Scenario")
    if not isinstance(engine, str) or engine not in ENGINES:
        raise SettingsError(f"engine = {engine!r} is invalid: choose one of {ENGINES}")
    if controller is not None and fail_mpc_at:
        raise SettingsError(f"fail_mpc_at = {set(fail_mpc_at)} is invalid with a controller "
                            "given: give MPCPosture(fail_at=...) to your cascade instead")
    beyond = scenario.past_path_end
    note = ""
    if beyond > 1e-9:
        note = (f"Scenario.duration = {scenario.duration:g} s runs {beyond:.3g} s past the end of "
                f"its path ({scenario.path.duration:.6g} s): beyond it the reference follows the "
                f"path's own continuation ({_continuation(scenario.path)}); set duration = "
                "path.duration (\"path\" in a scenario file) to stop there")
        warnings.warn(TrailersimWarning(note), stacklevel=2)
    if progress is not None and not callable(progress):
        raise SettingsError(f"progress = {progress!r} is invalid: give a callable(t, duration)")
    result = _run(scenario, controller, engine, fail_mpc_at, _Throttled(progress, scenario))
    if note:
        result.message = f"{result.message}; note: {note}"
    return result


def _continuation(path) -> str:
    """How a path goes on past its end (docs of :mod:`trailersim.paths`), in a few words."""
    from trailersim.paths import Route, Waypoints

    inner = getattr(path, "path", path)  # a path driven in reverse gear continues as its own
    if isinstance(inner, (Route, Waypoints)):
        return "straight on along its last tangent"
    return f"the formula of the {type(inner).__name__.lower()} goes on"


class _Throttled:
    """``progress(t, duration)`` at most every 0.5 s of wall time (a no-op without one)."""

    def __init__(self, fn, scenario):
        self.fn, self.total, self.next = fn, scenario.duration, 0.0

    def __call__(self, t: float, final: bool = False) -> None:
        if self.fn is None:
            return
        now = time.perf_counter()
        if final or now >= self.next:
            self.next = now + 0.5
            self.fn(float(t), self.total)


def _run(scenario, controller, engine, fail_mpc_at, progress):
    from trailersim.control.base import check_methods
    from trailersim.control.cascade import Cascade, SlidingModeTorque
    from trailersim.control.registry import controller_from_spec
    from trailersim.control.smc import SMCSettings
    from trailersim.sim import loop

    spec = scenario.controller
    if controller is None:  # the scenario's own kind, built with its settings
        if fail_mpc_at and spec.kind != "paper":
            raise SettingsError(f"fail_mpc_at = {set(fail_mpc_at)} is invalid: it is an option "
                                f"of the 'paper' controller, and the scenario's is {spec.kind!r}")
        options = {"fail_at": set(fail_mpc_at)} if fail_mpc_at else {}
        controller = controller_from_spec(spec, scenario, **options)
        if controller is None:  # a kind whose builder defers to the paper's cascade
            controller = Cascade.paper(spec.mpc, spec.smc)
    check_methods(controller)  # before a reset is called on it (a user's object)
    if getattr(controller, "output", None) == "velocity":
        smc = spec.smc if spec.smc is not None else SMCSettings()
        controller = Cascade(controller, SlidingModeTorque(smc))
    try:
        return loop.run(scenario, controller, engine, progress)
    except Exception as exc:
        from trailersim.control.base import ControllerFailure

        if isinstance(exc, ControllerFailure):  # failed before the first step (in reset)
            raise SettingsError(exc.message) from None
        raise
