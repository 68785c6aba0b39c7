"""What a controller tells the compiled engine about itself: the parts it can run compiled.

The engine asks a controller ``controller.compiled_for(model)`` (after ``reset``) for a
:class:`CompiledPlan`, or None; a controller without the method, or that answers None, still runs
on the compiled plant when its output is a torque: it is called at its own ``rate`` and its
torque held in between (:func:`torque_plan`). A plan splits the controller into

- the **outer** part, called in Python at its own rate (a posture controller, a policy, a
  user's law) — or, for the paper's MPC, a fused compiled step (``fused``);
- the **desired law** (:class:`DesiredLaw`): how the held command becomes the desired velocities
  at every plant step (eq. 29 with ū held; ``u_r + ū``; the command itself);
- the **torque layer** (:class:`TorqueLayer`): the sliding-mode law of eq. 33, with the
  disturbance observer or not, its limits and anti-windup;
- the **predictor** over a known measurement delay (D plant steps, 0: none).

Each part is the compiled twin of a Python object (``MPCPosture.desired``, ``SlidingModeTorque``,
``DOBTorque``, ``Predicted``); an object answers only while it runs its own class's equations (a
subclass that overrides them is run in Python, slower, until it supplies its own compiled form).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

__all__ = ["DesiredLaw", "TorqueLayer", "CompiledPlan", "FusedRun", "torque_plan", "runs_own"]

#: ``DesiredLaw.kind``
EQ29, OFFSET, HELD = "eq29", "offset", "held"
#: ``TorqueLayer.kind``
SMC, DOB = "smc", "dob"
#: ``TorqueLayer.ucdot`` codes
UCDOT_CODES = {"exact": 0, "reference": 1, "none": 2}


def runs_own(obj, cls: type, *names: str) -> bool:
    """``obj`` runs ``cls``'s own methods ``names`` (no subclass overrides them)."""
    return isinstance(obj, cls) and all(
        getattr(type(obj), n, None) is getattr(cls, n, None) for n in names)


@dataclass(frozen=True)
class DesiredLaw:
    """How the held command becomes the desired velocities ``uc``, ``u̇c`` at every plant step.

    Attributes
    ----------
    kind : {"eq29", "offset", "held"}
        ``"eq29"``: eq. 29 with ū held and u̇c by the torque layer's rule (docs/model.md §10.2);
        ``"offset"``: ``uc = clip(u_r + ū, umin, umax)``, ``u̇c = u̇_r``; ``"held"``: ``uc`` =
        the command, ``u̇c = 0``.
    held : callable or None
        ``held() -> ū`` after the outer call (``"eq29"``, ``"offset"``); None: the command.
    umin, umax : ndarray or None
        The input bounds of ``"offset"`` (None: unbounded).
    records_ubar : bool
        The controller's ``info()`` has ``ubar`` per plant step.
    """

    kind: str
    held: Callable[[], np.ndarray] | None = None
    umin: np.ndarray | None = None
    umax: np.ndarray | None = None
    records_ubar: bool = True


@dataclass(frozen=True)
class TorqueLayer:
    """A torque layer's compiled form: the sliding-mode law (eq. 33), its gains per input
    (φ, σ, k), the rule for u̇c, and

    - ``kind = "smc"``: the true disturbance in the law when ``known``; ``antiwindup``: the PI
      integral frozen while the actuator's limits bind (the limits known to the controller);
    - ``kind = "dob"``: the observer's estimate in the law (lag ``alpha`` per plant step), its own
      limits ``own_limit``, ``own_rate`` [N m, N m/s] (inf: none) with anti-windup.
    """

    kind: str
    gains: tuple[np.ndarray, np.ndarray, np.ndarray]
    ucdot: str = "exact"
    known: bool = False
    antiwindup: bool = False
    alpha: float = 0.0
    own_limit: np.ndarray | None = None
    own_rate: np.ndarray | None = None


@dataclass
class FusedRun:
    """A fused MPC posture controller as the arrays a compiled run updates in place: the whole
    run, its MPC steps included, in compiled calls (``MPCPosture.fused_run``).

    Attributes
    ----------
    posture : object
        The controller (its ``mpc`` workspace, ``max_failures``, ``solver_failure(t, flag)``,
        ``past_end()``, ``fused_done(run)``).
    qp : NativeQP
        DAQP's C entry on the MPC's workspace (:mod:`trailersim.control._daqp_native`).
    ubar : ndarray, (m,)
        The held ū (the posture's own array).
    counters : ndarray of int64, (2,)
        ``[k, consecutive]``: the next MPC step, the failed solves in a row.
    fails : ndarray of bool, (n_mpc,)
        The steps at which the QP is treated as failed.
    dubar, ok, status, iterations, solve_time, slack : ndarray
        The per-step records (the posture's).
    fallback : ndarray of int8, (n_mpc,)
        The move taken at each step (``_mpc_kernels.FALLBACKS``).
    """

    posture: Any
    qp: Any
    ubar: np.ndarray
    counters: np.ndarray
    fails: np.ndarray
    dubar: np.ndarray
    ok: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    solve_time: np.ndarray
    slack: np.ndarray
    fallback: np.ndarray


@dataclass
class CompiledPlan:
    """How the compiled engine runs one controller (module docstring).

    Attributes
    ----------
    outer : controller
        Called in Python every ``rate_steps`` plant steps with an observation: a velocity-output
        posture (with ``law`` and ``layer``) or a torque-output controller (no ``layer``).
    rate_steps : int
        The outer part's period in plant steps.
    law, layer : DesiredLaw, TorqueLayer or None
        None for a torque-output outer (its torque held through the actuator).
    predictor : int
        Steps of measurement delay predicted over (0: none).
    fused : object or None
        An outer whose step runs as one compiled call per sample (the paper's MPC): it has
        ``mpc`` (the :class:`~trailersim.control.mpc.LTVMPC` with its workspace),
        ``ubar`` and ``step_prepared(t, t0)``.
    skip_final : bool
        The outer is not called at the run's last sample (a plan needs none there).
    name : str
        The controller's name in the result.
    info : callable
        ``info(records) -> dict``: the controller's records, given the engine's per-step records
        ``{"uc", "ubar", "surface", "tau_d_hat", "saturated"}`` (each trimmed to the run).
    """

    outer: Any
    rate_steps: int
    law: DesiredLaw | None = None
    layer: TorqueLayer | None = None
    predictor: int = 0
    fused: Any = None
    skip_final: bool = False
    name: str = ""
    info: Callable[[dict], dict] = field(default=lambda records: {})

    def with_predictor(self, steps: int) -> CompiledPlan:
        """The same plan on the state predicted over ``steps`` plant steps (no fused step: it
        measures inside the compiled call)."""
        return replace(self, predictor=int(steps), fused=None if steps else self.fused)


def _info_of(controller) -> dict:
    fn = getattr(controller, "info", None)
    if not callable(fn):
        return {}
    return dict(fn())


def torque_plan(controller, rate_steps: int, name: str) -> CompiledPlan:
    """The plan of any torque-output controller: called at its rate, its torque held."""
    return CompiledPlan(outer=controller, rate_steps=rate_steps, name=name,
                        info=lambda records: _info_of(controller))
