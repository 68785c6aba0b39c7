"""What both engines prepare before a run: the time grid, the reference on it, the disturbance,
the sensor-noise draws, the initial state, and the records every run keeps."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RunSetup", "prepare", "reference_grid"]

_REF_CACHE: dict = {}


def reference_grid(sc, t: np.ndarray):
    """The reference at the plant's time grid; cached per (path, d, planner, horizon, grid), since
    the active and the passive run of an experiment share it.

    Returns ``(reference, q_ref (N, 4), u_ref (N, 3), u_dot_ref (N, 3), trailer_ref (N, 2))``,
    the arrays read-only.
    """
    try:
        key = (sc.path, sc.params.d, sc.planner, sc.duration, sc.mpc.hitch_angle_limit is not None,
               sc.mpc.Np * sc.mpc.T, t.size, sc.plant_step)
        hash(key)
    except TypeError:
        key = None
    if key is not None and key in _REF_CACHE:
        return _REF_CACHE[key]
    ref = sc.make_reference()
    r = ref.at(t)
    arrays = (
        ref,
        np.ascontiguousarray(np.column_stack([r.x, r.y, r.phi, r.theta])),
        np.ascontiguousarray(np.column_stack([r.v, r.w1, r.w2])),
        np.ascontiguousarray(np.column_stack([r.v_dot, r.w1_dot, r.w2_dot])),
        np.ascontiguousarray(np.column_stack([r.x2, r.y2])),
    )
    for a in arrays[1:]:
        a.setflags(write=False)
    if key is not None:
        if len(_REF_CACHE) > 8:
            _REF_CACHE.clear()
        _REF_CACHE[key] = arrays
    return arrays


@dataclass
class RunSetup:
    """The prepared run (see :func:`prepare`)."""

    plant: object  # the plant's VehicleModel
    model: object  # the controller's VehicleModel (model mismatch, scaled masses)
    h: float  # plant step [s]
    K: int  # plant steps per MPC sample (T / h)
    n_mpc: int  # MPC samples in the run
    N: int  # samples recorded, t = 0 … n_mpc T
    t: np.ndarray
    reference: object
    q_ref: np.ndarray
    u_ref: np.ndarray
    udot_ref: np.ndarray
    trailer_ref: np.ndarray
    tau_d_all: np.ndarray  # (N, 3) the specified disturbance
    NQ: np.ndarray  # (N, n_q) sensor noise on q
    NU: np.ndarray  # (N, n_u) sensor noise on u
    delay: int  # measurement delay in plant steps
    x0: np.ndarray  # initial state [q; u]
    tau_lim: np.ndarray
    rate_lim: np.ndarray

    def jackknife_index(self, sc, Q: np.ndarray, lo: int, hi: int) -> int:
        """The first sample j in ``[lo, hi)`` whose hitch angle |φ − θ| (wrapped to (−π, π])
        exceeds ``sc.jackknife_angle``, or −1 (always −1 when the limit is π: disabled)."""
        if not sc.jackknife_angle < math.pi or hi <= lo:
            return -1
        from trailersim.model import wrap_angle

        over = np.abs(wrap_angle(self.plant.hitch_angle(Q[lo:hi]))) > sc.jackknife_angle
        k = int(np.argmax(over))
        return lo + k if over[k] else -1

    def records(self) -> tuple[np.ndarray, ...]:
        """Empty records of every sample, ``(Q, U, QE, TAU)``: configuration, velocities, posture
        error, applied torque."""
        p, N = self.plant, self.N
        return (np.empty((N, p.n_q)), np.empty((N, p.n_u)), np.empty((N, p.n_q)),
                np.empty((N, p.n_tau)))

    def result(self, sc, status: str, message: str | None, n: int, records, info: dict,
               engine: str, controller: str, compute_time: float):
        """The :class:`~trailersim.sim.result.SimulationResult` of the first ``n`` samples;
        ``records`` is ``(Q, U, QE, TAU)``; ``message`` None: the status's own explanation at
        the end of the record (the first sample not recorded, for a numerical failure)."""
        from trailersim.sim.result import SimulationResult, Status

        Q, U, QE, TAU = records
        if message is None and status == Status.JACKKNIFED:
            hitch = float(self.plant.hitch_angle(Q[n - 1]))
            message = (f"jackknifed: the hitch angle φ − θ = {math.degrees(hitch):.1f}° passed "
                       f"jackknife_angle = {math.degrees(sc.jackknife_angle):.1f}° at "
                       f"t = {self.t[n - 1]:.3f} s")
        if message is None:
            at = self.t[min(n, self.N - 1)] if status in (Status.NAN, Status.DIVERGED) else (
                self.t[max(n - 1, 0)])
            message = Status.explain(status, at, sc.divergence_bound)
        return SimulationResult(
            scenario=sc, status=status, message=message, t=self.t[:n], q=Q[:n], u=U[:n],
            q_ref=self.q_ref[:n], u_ref=self.u_ref[:n], trailer=self.plant.trailer_point(Q[:n]),
            trailer_ref=self.trailer_ref[:n], qe=QE[:n], tau=TAU[:n], tau_d=self.tau_d_all[:n],
            info=info, engine=engine, controller=controller, compute_time=compute_time)


def prepare(sc) -> RunSetup:
    """Prepare ``sc`` (a validated Scenario) for either engine."""
    plant = sc.make_vehicle()
    model = sc.make_vehicle(sc.controller_params())
    m, nq = plant.n_u, plant.n_q
    h = sc.plant_step
    T = sc.mpc.T
    K = int(round(T / h))
    n_mpc = int(math.floor(sc.duration / T + 1e-9))
    N = n_mpc * K + 1
    t = np.arange(N) * h
    ref, q_ref, u_ref, udot_ref, trailer_ref = reference_grid(sc, t)
    tau_d_all = np.ascontiguousarray(sc.disturbance.sample(t, sc.seed))
    fl = sc.faults
    NQ = np.zeros((N, nq))
    NU = np.zeros((N, m))
    if any(fl.q_noise_std) or any(fl.u_noise_std[:m]):  # its own seeded stream
        rng = np.random.default_rng([sc.seed, 1])
        NQ = rng.normal(size=(N, nq)) * np.asarray(fl.q_noise_std)
        NU = rng.normal(size=(N, m)) * np.asarray(fl.u_noise_std[:m])
    delay = int(round(fl.measurement_delay / h))
    x0 = np.empty(nq + m)
    x0[:nq] = plant.from_posture_error(q_ref[0], sc.initial_error)  # docs/model.md §10.6
    x0[nq:] = plant.reference_inputs(u_ref[0]) if sc.initial_velocity == "reference" else 0.0
    tau_lim = np.asarray(fl.torque_limit[:m] if fl.torque_limit else np.full(m, np.inf))
    rate_lim = np.asarray(fl.torque_rate_limit[:m] if fl.torque_rate_limit
                          else np.full(m, np.inf))
    return RunSetup(plant, model, h, K, n_mpc, N, t, ref, q_ref, u_ref, udot_ref, trailer_ref,
                    tau_d_all, NQ, NU, delay, x0, tau_lim, rate_lim)
