"""What both engines prepare before a run: the time grid, the reference on it, the disturbance,
the sensor-noise draws, the initial state, and the records every run keeps."""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from trailersim._validate import per_entry

__all__ = ["RunSetup", "prepare", "reference_grid", "clear_reference_cache",
           "REF_CACHE_MAX_ENTRIES", "REF_CACHE_MAX_BYTES"]

#: Most references the cache keeps, and most bytes of their sampled arrays (an 80-s run at 1 ms
#: holds about 7.7 MB); the least recently used one goes first when either bound is passed.
REF_CACHE_MAX_ENTRIES = 16
REF_CACHE_MAX_BYTES = 256 * 2**20

_REF_CACHE: OrderedDict = OrderedDict()


def _reference_key(sc, t: np.ndarray):
    """What the reference on the grid ``t`` depends on: the path, the hitch lengths, the planner,
    the planned horizon (the run, plus the MPC's look-ahead when the hitch-angle limit reads the
    future reference) and the grid. Not the seed, the disturbance, the faults or the gains: runs
    that differ only in those share one plan. None when a part cannot be hashed."""
    horizon = sc.duration
    mpc = sc.controller.mpc
    if mpc is not None and mpc.hitch_angle_limit is not None:
        horizon += mpc.Np * mpc.T
    key = (sc.path, sc.model.hitch_lengths, sc.planner, horizon, t.size, sc.plant_step)
    try:
        hash(key)
    except TypeError:
        return None
    return key


def reference_grid(sc, t: np.ndarray):
    """The reference at the plant's time grid, planned once per distinct path, hitch lengths,
    planner, horizon and grid in this process and reused (the active and the passive run of an
    experiment, every run of a study that sweeps seeds, disturbances, faults or gains).

    The cache keeps at most :data:`REF_CACHE_MAX_ENTRIES` references and
    :data:`REF_CACHE_MAX_BYTES` of their arrays, least recently used first out. A reused plan is
    the same arrays the first run got, so a run gives the same numbers whether it planned its
    reference or reused it.

    Returns ``(reference, q_ref (N, n_q), u_ref (N, n_u'), u_dot_ref (N, n_u'),
    trailer_refs (N, n_trailers, 2))``, the arrays read-only; n_u' = n_trailers + 2, the planned
    velocities (a model's inputs are the first n_u of them).
    """
    key = _reference_key(sc, t)
    if key is not None and key in _REF_CACHE:
        _REF_CACHE.move_to_end(key)
        return _REF_CACHE[key]
    ref = sc.make_reference()
    r = ref.at(t)
    arrays = (ref, *(np.ascontiguousarray(a) for a in (r.q, r.u, r.u_dot, r.points)))
    for a in arrays[1:]:
        a.setflags(write=False)
    if key is not None:
        _REF_CACHE[key] = arrays
        _evict()
    return arrays


def _nbytes(entry) -> int:
    return sum(a.nbytes for a in entry[1:])


def _evict() -> None:
    """Drop the least recently used references until both bounds hold (the newest one stays,
    however large)."""
    total = sum(_nbytes(e) for e in _REF_CACHE.values())
    while len(_REF_CACHE) > 1 and (len(_REF_CACHE) > REF_CACHE_MAX_ENTRIES
                                   or total > REF_CACHE_MAX_BYTES):
        _, old = _REF_CACHE.popitem(last=False)
        total -= _nbytes(old)


def clear_reference_cache() -> None:
    """Forget every cached reference (the next run plans its own; benchmarks time the planner)."""
    _REF_CACHE.clear()


@dataclass
class RunSetup:
    """The prepared run (see :func:`prepare`)."""

    plant: object  # the plant's VehicleModel
    model: object  # the controller's VehicleModel (model mismatch, scaled masses)
    h: float  # plant step [s]
    N: int  # samples recorded, t = 0 … sc.n_steps h
    t: np.ndarray
    reference: object
    q_ref: np.ndarray
    u_ref: np.ndarray
    udot_ref: np.ndarray
    trailer_refs: np.ndarray  # (N, n_trailers, 2) every K_r
    tau_d_all: np.ndarray  # (N, 3) the specified disturbance
    NQ: np.ndarray  # (N, n_q) sensor noise on q
    NU: np.ndarray  # (N, n_u) sensor noise on u
    delay: int  # measurement delay in plant steps
    x0: np.ndarray  # initial state [q; u]
    tau_lim: np.ndarray
    rate_lim: np.ndarray

    @property
    def trailer_ref(self) -> np.ndarray:
        """(N, 2) the last cart's K_r, as ``plant.trailer_point`` (the paper's K for one)."""
        return self.trailer_refs[:, -1]

    def jackknife_index(self, sc, Q: np.ndarray, lo: int, hi: int) -> int:
        """The first sample j in ``[lo, hi)`` whose hitch angle |φ − θ| (wrapped to (−π, π])
        exceeds ``sc.jackknife_angle``, or −1 (always −1 when the limit is π: disabled)."""
        if not sc.jackknife_angle < math.pi or hi <= lo:
            return -1
        from trailersim.model import wrap_angle

        hitch = np.abs(wrap_angle(self.plant.hitch_angles(Q[lo:hi])))  # a train: every hitch
        over = np.max(hitch, axis=-1) > sc.jackknife_angle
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
            from trailersim.model import wrap_angle

            hitches = wrap_angle(np.asarray(self.plant.hitch_angles(Q[n - 1]), dtype=float))
            i = int(np.argmax(np.abs(hitches)))
            hitch = float(hitches[i])
            which = "φ − θ" if i == 0 else f"θ{i} − θ{i + 1}"
            message = (f"jackknifed: the hitch angle {which} = {math.degrees(hitch):.1f}° passed "
                       f"jackknife_angle = {math.degrees(sc.jackknife_angle):.1f}° at "
                       f"t = {self.t[n - 1]:.3f} s")
        if message is None and status == Status.COLLISION:
            from trailersim.sim.collision import CollisionCheck

            check = CollisionCheck.for_scenario(sc)
            if check is not None:
                message = check.message(Q[n - 1], float(self.t[n - 1]))
        if message is None:
            at = self.t[min(n, self.N - 1)] if status in (Status.NAN, Status.DIVERGED) else (
                self.t[max(n - 1, 0)])
            message = Status.explain(status, at, sc.divergence_bound)
        return SimulationResult(
            scenario=sc, status=status, message=message, t=self.t[:n], q=Q[:n], u=U[:n],
            q_ref=self.q_ref[:n], u_ref=self.u_ref[:n], trailer=self.plant.trailer_point(Q[:n]),
            trailer_ref=self.trailer_refs[:n, -1], qe=QE[:n], tau=TAU[:n], tau_d=self.tau_d_all[:n],
            info=info, engine=engine, controller=controller, compute_time=compute_time,
            _trailer_refs=self.trailer_refs[:n] if self.trailer_refs.shape[1] > 1 else None)


def prepare(sc) -> RunSetup:
    """Prepare ``sc`` (a validated Scenario) for either engine."""
    plant = sc.make_vehicle()
    model = sc.make_vehicle(sc.controller_params())
    m, nq = plant.n_u, plant.n_q
    h = sc.plant_step
    N = sc.n_steps + 1  # the scenario's grid, whatever the controller's rate
    t = np.arange(N) * h
    ref, q_ref, u_ref, udot_ref, trailer_refs = reference_grid(sc, t)
    tau_d_all = np.ascontiguousarray(sc.disturbance.sample(t, sc.seed))
    fl = sc.faults
    NQ = np.zeros((N, nq))
    NU = np.zeros((N, m))
    q_std, u_std = per_entry(fl.q_noise_std, nq), per_entry(fl.u_noise_std, m)  # §13.6
    if any(q_std) or any(u_std):  # its own seeded stream
        rng = np.random.default_rng([sc.seed, 1])
        NQ = rng.normal(size=(N, nq)) * q_std
        NU = rng.normal(size=(N, m)) * u_std
    delay = int(round(fl.measurement_delay / h))
    x0 = np.empty(nq + m)
    x0[:nq] = plant.from_posture_error(q_ref[0], per_entry(sc.initial_error, nq))  # §10.6
    x0[nq:] = plant.reference_inputs(u_ref[0]) if sc.initial_velocity == "reference" else 0.0
    tau_lim, rate_lim = fl.torque_limits(plant.n_tau)
    return RunSetup(plant, model, h, N, t, ref, q_ref, u_ref, udot_ref,
                    trailer_refs, tau_d_all, NQ, NU, delay, x0, tau_lim, rate_lim)
