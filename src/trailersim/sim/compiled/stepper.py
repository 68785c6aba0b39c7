"""The compiled stepper: :meth:`~trailersim.sim.stepper.Stepper.advance` as one compiled call
per segment (:func:`~trailersim.sim.compiled.kernels.run_segment`), the end checks shared with
the readable stepper."""

from __future__ import annotations

import time

import numpy as np

from trailersim.control import compiled as cc
from trailersim.control.aware import Measurement, PredictedObservation
from trailersim.control.cascade import COS_MIN
from trailersim.errors import SettingsError
from trailersim.model.compiled import workspace
from trailersim.sim.compiled import kernels as kn
from trailersim.sim.result import Status
from trailersim.sim.setup import RunSetup
from trailersim.sim.stepper import Stepper

__all__ = ["CompiledStepper", "compiled_plants"]

_LAWS = {cc.EQ29: kn.LAW_EQ29, cc.OFFSET: kn.LAW_OFFSET, cc.HELD: kn.LAW_HELD}
_CODES = {kn.NAN: Status.NAN, kn.DIVERGED: Status.DIVERGED}


def compiled_plants(rs: RunSetup):
    """The compiled forms of the run's plant and of the controller's model, or None when either
    has none (the readable stepper then runs it)."""
    pp = rs.plant.compiled_plant()
    pm = rs.model.compiled_plant() if pp is not None else None
    if pp is None or pm is None:
        return None
    return pp, pm


class CompiledStepper(Stepper):
    """The plant, the actuator, the measurement and the torque layer of ``law``/``layer`` in one
    compiled call per :meth:`advance`.

    Parameters
    ----------
    sc, rs
        As :class:`~trailersim.sim.stepper.Stepper`.
    law, layer : DesiredLaw, TorqueLayer, optional
        The compiled desired law and torque layer (:mod:`trailersim.control.compiled`): the
        command of :meth:`advance` is then what the law holds (its ``held()``, or the velocity
        command); without them the command is a torque, applied at ``j0`` and held.
    predictor : int
        Plant steps of measurement delay that the layer's observation is predicted over.
    """

    engine = "fast"

    def __init__(self, sc, rs: RunSetup | None = None, law=None, layer=None,
                 predictor: int = 0) -> None:
        super().__init__(sc, rs)
        rs = self.rs
        plants = compiled_plants(rs)
        if plants is None:
            raise SettingsError(f"the vehicle {sc.vehicle_name!r} has no compiled dynamics: use "
                                "engine='reference'")
        pp, pm = plants
        m, nq, nt, N = pp.n_u, pp.n_q, pp.n_tau, rs.N
        if (pm.n_q, pm.n_u, pm.n_tau) != (nq, m, nt):
            raise SettingsError("the controller's model and the plant differ in size: use "
                                "engine='reference'")
        self.law, self.layer, self.D = law, layer, int(predictor)
        self._ws_of, self._ws = None, None  # the fused MPC's workspace (fused_step)
        self._fused_args = None  # (run, the fused kernel's mpc argument) of run_fused
        fl = sc.faults
        inf = np.full(m, np.inf)
        self.UC, self.UB, self.SURF, self.EST = (np.empty((N, m)) for _ in range(4))
        self.SAT = np.zeros(N)
        self.held = np.zeros(max(m, nt))
        D = self.D
        self.psum = np.zeros(nq + m)
        self.dob = np.zeros(m + nq + m + 1)
        lawc, umin, umax = kn.LAW_HELD, -inf, inf
        smc = dob = None  # the optional parts of the segment (kernels._segment)
        if layer is not None:
            gains = tuple(np.ascontiguousarray(g[:m], dtype=float) for g in layer.gains)
            smc = (*gains, cc.UCDOT_CODES[layer.ucdot], bool(layer.known),
                   bool(layer.antiwindup), np.zeros(m), self.UC, self.UB, self.SURF)
            if layer.kind == cc.DOB:
                own_lim = inf if layer.own_limit is None else np.asarray(layer.own_limit,
                                                                          float)[:m]
                own_rate = inf if layer.own_rate is None else np.asarray(layer.own_rate,
                                                                         float)[:m]
                dob = (float(layer.alpha), own_lim, own_rate, np.zeros(nt), self.dob,
                       np.zeros((D + 1, nt)), self.EST, self.SAT)
            elif layer.kind != cc.SMC:
                raise SettingsError(f"the compiled engine has no torque layer {layer.kind!r}")
            lawc = _LAWS[law.kind]
            umin = -inf if law.umin is None else np.asarray(law.umin, float)
            umax = inf if law.umax is None else np.asarray(law.umax, float)
        self._smc, self._dob = smc, dob
        # the predictor's (steps, ring, sum): always there, D = 0 without one (a branch, not a
        # variant of its own: the code is small, the compilations are not)
        self._pred = (D, np.zeros((max(D, 1), nq + m)), self.psum)
        Q, U, QE, TAU = self.records
        cs_ref = _cos_sin(rs.q_ref)
        if pm.group != pp.group:
            raise SettingsError("the controller's model and the plant have different compiled "
                                "dynamics: use engine='reference'")
        self._train = pp.train_marker
        self._head = (pp.family, pp.k, pp.Nbar, pm.family, pm.k, pm.Nbar, pm.Nbar_inv,
                      workspace(pp))
        self._tail = (
            N - 1, rs.h, self.x, self.held, lawc, COS_MIN, umin, umax, np.zeros(nt),
            fl.torque_limit is not None, rs.tau_lim, fl.torque_rate_limit is not None,
            rs.rate_lim, rs.delay, rs.NQ, rs.NU, rs.q_ref, cs_ref, rs.u_ref, rs.udot_ref,
            rs.tau_d_all, Q, U, QE, TAU, sc.divergence_bound)

    def observation(self, j: int):
        """What the controller sees at sample ``j``; with a predictor, the state predicted over
        the delay (a :class:`~trailersim.control.aware.PredictedObservation`)."""
        obs = super().observation(j)
        if self.D == 0:
            return obs
        nq = self.nq
        xp = np.concatenate([obs.q, obs.u]) + self.psum
        xp.setflags(write=False)
        return PredictedObservation(
            t=obs.t, k=obs.k, q=xp[:nq], u=xp[nq:], ref=obs.ref, reference=obs.reference,
            model=obs.model, disturbance=obs.disturbance, dt=obs.dt,
            measured=Measurement(obs.q, obs.u, self.D))

    def advance(self, j0: int, j1: int, command) -> str | None:
        law = self.law
        if law is not None and law.held is not None:
            self.held[: self.rs.plant.n_u] = law.held()
        else:
            c = np.asarray(command, dtype=float)
            self.held[: c.size] = c
        code, last, hitch = kn.run_segment(self._train, self._head, j0, j1, self._tail,
                                           self._smc, self._dob, self._pred)
        self.tau = self.records[3][last].copy()
        return self.ends(j0, last, _CODES.get(code), hitch)

    def run_fused(self, run, spc: int, j0: int, jstop: int,
                  skip_final: bool) -> tuple[str | None, int]:
        """The run from sample ``j0`` towards ``jstop`` with the fused MPC ``run`` (a
        :class:`~trailersim.control.compiled.FusedRun`) inside the compiled call: its MPC steps
        every ``spc`` plant steps, the segments in between. Returns the end status (or None) and
        the next sample; the MPC's state and records are the posture's again on return. Raises the
        posture's :class:`~trailersim.control.base.ControllerFailure` when it fails."""
        rs = self.rs
        args = self._fused_args
        if args is None or args[0] is not run:
            args = self._fused_args = (run, self._mpc_tuple(run, spc, skip_final))
        mpc = args[1]
        due = (rs.N if self.collision is None
               else self._unchecked + self.COLLISION_BLOCK - 1)
        mpc = mpc[:3] + (due,) + mpc[4:]
        code, start, last, hitch, flag = kn.run_fused(self._train, self._head, j0, jstop,
                                                      self._tail, self._smc, self._dob,
                                                      self._pred, mpc)
        posture = run.posture
        posture.fused_done(run)
        if last >= 0:
            self.tau = self.records[3][last].copy()
        if code == kn.SOLVER_FAILED or code == kn.PAST_END:
            self.last = start - 1
            raise (posture.solver_failure(float(rs.t[start]), int(flag))
                   if code == kn.SOLVER_FAILED else posture.past_end())
        return self.ends(start, last, _CODES.get(code), hitch), last + 1

    def _mpc_tuple(self, run, spc: int, skip_final: bool) -> tuple:
        """The fused kernel's ``mpc`` argument (:func:`~trailersim.sim.compiled.kernels._fused`)
        but for its collision slot, set per call."""
        mpc = run.posture.mpc
        ws = mpc.workspace()
        s = mpc.settings
        qp = run.qp
        jk = self._jk if self._jk is not None else np.inf
        return (int(spc), bool(skip_final), float(jk), 0, s.Np, s.Nc, s.T, ws["Qd"], ws["Rd"],
                s.rho, ws["umin"], ws["umax"], ws["H"], ws["f"], ws["bl"], ws["bu"], ws["G"],
                ws["E"],
                qp.ptrs, qp.result, qp.x, qp.sense, ws["dlo"], ws["dhi"],
                run.ubar, run.counters, run.fails, np.zeros(1, np.bool_), ws["plan"],
                ws["plan_state"], ws["dubar"], run.dubar, run.ok, run.status, run.iterations,
                run.solve_time, run.slack, run.fallback, int(run.posture.max_failures),
                time.CLOCK_MONOTONIC, np.zeros(2, np.int64))

    def records_of_layer(self, n: int) -> dict:
        """The per-step records of the compiled torque layer, trimmed to ``n`` samples."""
        return {"uc": self.UC[:n], "ubar": self.UB[:n], "surface": self.SURF[:n],
                "tau_d_hat": self.EST[:n], "saturated": self.SAT[:n] > 0.5}

    def fused_step(self, posture) -> None:
        """One step of the fused MPC ``posture`` at the next sample: the measurement, eq. 17
        and the QP build in one compiled call, then DAQP (:meth:`MPCPosture.step_prepared`)."""
        rs, j = self.rs, self.last + 1
        if self._ws_of is not posture.mpc:  # looked up once per run, not per sample
            self._ws_of, self._ws = posture.mpc, posture.mpc.workspace()
        ws = self._ws
        s = posture.settings
        Q, U = self.records[0], self.records[1]
        t0 = time.perf_counter()
        prepare = kn.mpc_prepare if posture.mpc.n <= 4 else kn.mpc_prepare_train
        prepare(j, self.x, Q, U, rs.NQ, rs.NU, rs.delay, rs.q_ref, rs.u_ref,
                       posture.ubar, s.Np, s.Nc, s.T, ws["Qd"], ws["Rd"], s.rho, ws["umin"],
                       ws["umax"], ws["H"], ws["f"], ws["bl"], ws["bu"], ws["G"], ws["E"])
        posture.step_prepared(float(rs.t[j]), t0)


_CS_CACHE: dict = {}


def _cos_sin(q_ref: np.ndarray) -> np.ndarray:
    """``[cos φr, sin φr]`` of the reference, kept while the reference is the same array (the
    setup caches it across runs)."""
    key = id(q_ref)
    hit = _CS_CACHE.get(key)
    if hit is not None and hit[0] is q_ref:
        return hit[1]
    cs = np.column_stack([np.cos(q_ref[:, 2]), np.sin(q_ref[:, 2])])
    if len(_CS_CACHE) > 8:
        _CS_CACHE.clear()
    _CS_CACHE[key] = (q_ref, cs)
    return cs
