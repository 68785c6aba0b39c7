"""The plant of one run advanced under a held command: the one stepping contract.

A stepper holds the prepared run (:func:`~trailersim.sim.setup.prepare`), the plant's state
``x = [q; u]``, the torque in force and the records. :meth:`Stepper.advance` advances the plant
from sample ``j0`` to ``j1`` (exclusive; ``j1 = N`` takes the run's last sample) under a held
command and returns an end status or None; :meth:`Stepper.observation` is what a controller sees
at a sample (the scenario's sensor noise and delay applied). Two implementations:

- :class:`ReadableStepper` (here): every plant step in Python — the disturbance projected by the
  model, a Python torque layer (or the command itself as the torque, applied at ``j0`` and held),
  the actuator's limits (rate, then magnitude), the record, one RK4 step
  (:func:`~trailersim.model.rk4_step`). It is the oracle the tests hold the other to.
- :class:`~trailersim.sim.compiled.CompiledStepper`: the same segment in one compiled call,
  the torque layer included.

The end checks are written once (:meth:`Stepper.ends`) and used by both, by
:func:`trailersim.simulate`, the Gymnasium environments and the batch engines: a hitch angle
beyond ``scenario.jackknife_angle`` (``"jackknifed"``, the record cut at the first sample past
it), with a site a body overlapping an obstacle (``"collision"``, checked every
:attr:`Stepper.COLLISION_BLOCK` samples and at the end, the record cut at the first overlapping
sample; :mod:`~trailersim.sim.collision`), a NaN state and divergence. The equations are
docs/model.md §2–3 (plant) and §10 (the choices of the simulation).
"""

from __future__ import annotations

import math

import numpy as np

from trailersim.control.base import Observation, ReferenceSample
from trailersim.model import rk4_step
from trailersim.sim.collision import CollisionCheck
from trailersim.sim.result import SimulationResult, Status
from trailersim.sim.setup import RunSetup, prepare

__all__ = ["Stepper", "ReadableStepper"]


class Stepper:
    """What both steppers share (see the module docstring).

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    rs : RunSetup, optional
        Its prepared run (default: :func:`~trailersim.sim.setup.prepare` of ``sc``).

    Attributes
    ----------
    x : ndarray, shape (n_q + n_u,)
        The plant's state at the next sample to record, ``[q; u]``.
    tau : ndarray, shape (n_tau,)
        The torque in force [N m] (after the actuator's limits).
    records : tuple of ndarray
        ``(Q, U, QE, TAU)`` of every sample (rows up to :attr:`last` are filled).
    last : int
        The last recorded sample (−1 before the first).
    """

    #: Samples checked for a collision at once (vectorised): 100 ms at the default plant step.
    COLLISION_BLOCK = 100

    #: The engine's name in results.
    engine = ""

    def __init__(self, sc, rs: RunSetup | None = None) -> None:
        self.sc = sc
        self.rs = rs if rs is not None else prepare(sc)
        plant = self.rs.plant
        self.plant, self.model = plant, self.rs.model
        self.nq, self.ntau = plant.n_q, plant.n_tau
        self.ur_model = plant.reference_inputs(self.rs.u_ref)
        self.udr_model = plant.reference_inputs(self.rs.udot_ref)
        self.x = self.rs.x0.copy()
        self.tau = np.zeros(self.ntau)
        self.records = self.rs.records()
        self.last = -1
        self.collision = CollisionCheck.for_scenario(sc)  # None without a site
        self._unchecked = 0  # the first recorded sample not yet checked for a collision
        self._jk = sc.jackknife_angle if sc.jackknife_angle < math.pi else None
        self._td = (-1, None)

    # ------------------------------------------------------------------ what is seen
    def disturbance(self, j: int) -> np.ndarray:
        """The disturbance of sample ``j`` in the model's coordinates, at the current state."""
        if self._td[0] != j:
            td = self.plant.project_disturbance(self.x[: self.nq], self.rs.tau_d_all[j])
            td.setflags(write=False)
            self._td = (j, td)
        return self._td[1]

    def measured(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """What a controller sees at sample ``j``: the state ``delay`` steps ago, plus noise (the
        current state without delay, the initial one before the first recorded sample)."""
        rs, x, nq = self.rs, self.x, self.nq
        Q, U = self.records[0], self.records[1]
        jd = j - rs.delay
        if jd >= j or (jd < 0 and j == 0):
            base_q, base_u = x[:nq], x[nq:]
        else:
            base_q, base_u = Q[max(jd, 0)], U[max(jd, 0)]
        return base_q + rs.NQ[j], base_u + rs.NU[j]

    def observation(self, j: int) -> Observation:
        """The :class:`~trailersim.control.base.Observation` of sample ``j``; its arrays are
        read-only (the posture controller and the torque layer see the same measurement)."""
        rs = self.rs
        qm, um = self.measured(j)
        qm.setflags(write=False)
        um.setflags(write=False)
        return Observation(
            t=float(rs.t[j]), k=j, q=qm, u=um,
            ref=ReferenceSample(rs.q_ref[j], self.ur_model[j], self.udr_model[j],
                                rs.trailer_ref[j]),
            reference=rs.reference, model=self.model, disturbance=self.disturbance(j),
            dt=rs.h)

    # ------------------------------------------------------------------ the contract
    def advance(self, j0: int, j1: int, command) -> str | None:
        """Advance from sample ``j0`` to ``j1`` under ``command`` (module docstring)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ the end checks
    def check_collision(self, j: int) -> bool:
        """Check the recorded samples up to ``j`` not yet checked; on an overlap, cut the record
        at its first sample (:attr:`last`) and return True."""
        if self.collision is None or j < self._unchecked:
            return False
        jc = self.collision.first(self.records[0], self._unchecked, j + 1)
        self._unchecked = j + 1
        if jc < 0:
            return False
        self.last = jc
        return True

    def ends(self, lo: int, hi: int, failed: str | None = None,
             hitch: float = math.inf) -> str | None:
        """The end checks after samples ``lo … hi`` were recorded (``hi`` the last): a jackknife
        among them (the record cut at the first sample past the limit), a collision when a block
        is due, the numerical failure ``failed`` of the step after ``hi``, the run's last sample.
        ``hitch``: the largest raw hitch angle among them, when known (a screen: the wrapped
        angle is never larger). Returns the status that ends the run, or None."""
        rs = self.rs
        jk = -1
        if self._jk is not None and hitch > self._jk:
            jk = rs.jackknife_index(self.sc, self.records[0], lo, hi + 1)
        end = jk if jk >= 0 else hi
        due = jk >= 0 or end == rs.N - 1 or end + 1 - self._unchecked >= self.COLLISION_BLOCK
        if self.collision is not None and due and self.check_collision(end):
            return Status.COLLISION
        if jk >= 0:
            self.last = jk
            return Status.JACKKNIFED
        self.last = hi
        if failed is not None:
            return failed
        if hi == rs.N - 1:
            return Status.OK
        return None

    def result(self, status: str, message: str | None, info: dict, controller: str,
               compute_time: float, n: int | None = None) -> SimulationResult:
        """The :class:`~trailersim.sim.result.SimulationResult` of the first ``n`` samples
        (default: all recorded, ``last + 1``)."""
        n = self.last + 1 if n is None else n
        return self.rs.result(self.sc, status, message, n, self.records, info, self.engine,
                              controller, compute_time)


class ReadableStepper(Stepper):
    """Every plant step in Python (the module docstring), the readable engine.

    Parameters
    ----------
    sc, rs
        As :class:`Stepper`.
    layer : callable, optional
        ``layer(obs, command) -> torque``, called every plant step (a torque layer tracking a
        held velocity command); None: the command is the torque, applied at ``j0`` and held.
    """

    engine = "reference"

    def __init__(self, sc, rs: RunSetup | None = None, layer=None) -> None:
        super().__init__(sc, rs)
        self.layer = layer
        self.tau_prev = np.zeros(self.ntau)

    def actuate(self, cmd: np.ndarray) -> None:
        """Apply the torque command ``cmd`` through the actuator: rate, then magnitude limits."""
        rs, h = self.rs, self.rs.h
        lo, hi = self.tau_prev - rs.rate_lim * h, self.tau_prev + rs.rate_lim * h
        self.tau = np.clip(np.clip(cmd, lo, hi), -rs.tau_lim, rs.tau_lim)

    def advance(self, j0: int, j1: int, command) -> str | None:
        for j in range(j0, j1):
            if self.layer is not None:
                self.actuate(self.layer(self.observation(j), command))
            elif j == j0:
                self.actuate(np.asarray(command, dtype=float))
            end = self.step(j)
            if end is not None:
                return end
        return None

    def step(self, j: int) -> str | None:
        """Record sample ``j``, check the ends, and step the plant to ``j + 1``."""
        rs, sc, x, nq = self.rs, self.sc, self.x, self.nq
        tau_d = self.disturbance(j)
        Q, U, QE, TAU = self.records
        tau = self.tau
        self.tau_prev = tau
        QE[j] = self.plant.posture_error(x[:nq], rs.q_ref[j])
        Q[j], U[j], TAU[j] = x[:nq], x[nq:], tau
        end = self.ends(j, j)
        if end is not None:
            return end
        try:
            with np.errstate(all="ignore"):
                qn, un = rk4_step(self.plant, x[:nq], x[nq:], tau, tau_d, rs.h)
        except (ValueError, OverflowError):  # math.cos(inf) and the like: a NaN state
            return Status.NAN
        self.x = x = np.concatenate([qn, un])
        if not np.all(np.isfinite(x)):
            return Status.NAN
        if math.hypot(x[0] - rs.q_ref[j + 1, 0], x[1] - rs.q_ref[j + 1, 1]) > (
                sc.divergence_bound):
            return Status.DIVERGED
        return None
