"""The plant of one run, advanced a plant step at a time: what the generic loop and the Gymnasium
environments (:mod:`trailersim.gym`) share.

A :class:`PlantStepper` holds the prepared run (:func:`~trailersim.sim.setup.prepare`), the
plant's state ``x = [q; u]``, the torque in force and the records. Every plant step ``j``:

1. :meth:`~PlantStepper.disturbance` samples the disturbance and projects it onto the model's
   coordinates (at the state of sample ``j``);
2. when the controller is called, :meth:`~PlantStepper.observation` gives what it sees (the
   scenario's sensor noise and delay applied) and :meth:`~PlantStepper.actuate` applies its
   torque within the actuator's limits (rate, then magnitude);
3. :meth:`~PlantStepper.advance` records sample ``j``, checks the jackknife limit (and, with a
   site, every block of :attr:`PlantStepper.COLLISION_BLOCK` samples and the last, whether a body
   overlaps an obstacle: :mod:`~trailersim.sim.collision`) and, unless
   ``j`` is the run's last sample, advances the plant one RK4 step
   (:func:`~trailersim.model.rk4_step`, torque and disturbance held), checking for a NaN state
   and for divergence.

The loop of :func:`~trailersim.sim.loop.run_loop` is exactly these calls; the equations are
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

__all__ = ["PlantStepper"]


class PlantStepper:
    """The plant of one run of ``sc``, stepped by its caller (see the module docstring).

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
        self.tau_prev = np.zeros(self.ntau)
        self.records = self.rs.records()
        self.last = -1
        self.collision = CollisionCheck.for_scenario(sc)  # None without a site
        self._unchecked = 0  # the first recorded sample not yet checked for a collision

    def disturbance(self, j: int) -> np.ndarray:
        """The disturbance of sample ``j`` in the model's coordinates, at the current state."""
        return self.plant.project_disturbance(self.x[: self.nq], self.rs.tau_d_all[j])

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

    def observation(self, j: int, tau_d: np.ndarray) -> Observation:
        """The :class:`~trailersim.control.base.Observation` of sample ``j`` (``tau_d``: its
        disturbance, :meth:`disturbance`)."""
        rs = self.rs
        qm, um = self.measured(j)
        return Observation(
            t=float(rs.t[j]), k=j, q=qm, u=um,
            ref=ReferenceSample(rs.q_ref[j], self.ur_model[j], self.udr_model[j],
                                rs.trailer_ref[j]),
            reference=rs.reference, model=self.model, disturbance=tau_d, dt=rs.h)

    def actuate(self, cmd: np.ndarray) -> None:
        """Apply the torque command ``cmd`` through the actuator: rate, then magnitude limits."""
        rs, h = self.rs, self.rs.h
        lo, hi = self.tau_prev - rs.rate_lim * h, self.tau_prev + rs.rate_lim * h
        self.tau = np.clip(np.clip(cmd, lo, hi), -rs.tau_lim, rs.tau_lim)

    #: Samples checked for a collision at once (vectorised): 100 ms at the default plant step.
    COLLISION_BLOCK = 100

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

    def advance(self, j: int, tau_d: np.ndarray) -> str | None:
        """Record sample ``j`` and step the plant to ``j + 1`` (none after the last sample).

        Returns
        -------
        str or None
            A :class:`~trailersim.sim.result.Status` that ends the run (``"jackknifed"``, with
            sample ``j`` recorded; ``"collision"``, the record cut at the first overlapping
            sample; ``"nan"``; ``"diverged"``), ``Status.OK`` after the run's last sample, or None
            to go on.
        """
        rs, sc, x, nq = self.rs, self.sc, self.x, self.nq
        Q, U, QE, TAU = self.records
        tau = self.tau
        self.tau_prev = tau
        QE[j] = self.plant.posture_error(x[:nq], rs.q_ref[j])
        Q[j], U[j], TAU[j] = x[:nq], x[nq:], tau
        self.last = j
        jackknifed = rs.jackknife_index(sc, Q, j, j + 1) == j
        due = jackknifed or j == rs.N - 1 or j + 1 - self._unchecked >= self.COLLISION_BLOCK
        if self.collision is not None and due and self.check_collision(j):
            return Status.COLLISION
        if jackknifed:
            return Status.JACKKNIFED
        if j == rs.N - 1:
            return Status.OK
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

    def result(self, status: str, message: str | None, info: dict, engine: str,
               controller: str, compute_time: float, n: int | None = None) -> SimulationResult:
        """The :class:`~trailersim.sim.result.SimulationResult` of the first ``n`` samples
        (default: all recorded, ``last + 1``)."""
        n = self.last + 1 if n is None else n
        return self.rs.result(self.sc, status, message, n, self.records, info, engine,
                              controller, compute_time)
