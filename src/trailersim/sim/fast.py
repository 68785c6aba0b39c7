"""The fast engine: the paper's controller on a built-in vehicle, in compiled kernels.

The plant (RK4), the measurement, eq. 29 and the SMC (eq. 33) run as one compiled segment per
MPC sample (``_kernels.run_segment``); for the paper's QP formulation the measurement, eq. 17 and
the QP build are one compiled call per MPC step (``_kernels.mpc_prepare``) and DAQP is called
directly. It computes what the generic loop (:mod:`trailersim.sim.loop`) computes with
``Cascade(MPCPosture, SlidingModeTorque)`` — tested to 1e-9 in tests/test_fast.py. Trains
(``model.kernel`` 2 and 3, docs/model.md §13) run the same loop on the kernels of
:mod:`trailersim._train_kernels`, generic in N (tests/test_fast_train.py).

The jackknife limit (``Scenario.jackknife_angle``; a train: every hitch) is checked here in
Python, not in the kernels: on the last sample of every segment, and once over the whole record
at the end (for an excursion
beyond the limit that came back within a segment); the record is cut at the first sample beyond
it, as the generic loop cuts it. With a site, the samples of every segment are checked for a body
overlapping an obstacle in Python too (:mod:`trailersim.sim.collision`): status ``"collision"``,
the record cut at the first overlapping sample.
"""

from __future__ import annotations

import math
import time

import numpy as np

from trailersim import _kernels, _train_kernels
from trailersim._validate import per_entry
from trailersim.control.cascade import COS_MIN, mpc_failure_steps
from trailersim.control.mpc import MPCController
from trailersim.sim.collision import CollisionCheck
from trailersim.sim.result import SimulationResult, Status
from trailersim.sim.setup import prepare

__all__ = ["eligible", "run_fast"]

TWO_PI = 2.0 * math.pi

_UCDOT_MODES = {"exact": 0, "reference": 1, "none": 2}


def eligible(scenario, controller) -> bool:
    """The fast engine runs the default controller on a vehicle with a compiled kernel."""
    return controller is None and scenario.model.kernel is not None


def _beyond(q, limit: float) -> bool:
    """Some hitch angle of the train's configuration ``q`` is beyond ``limit`` (wrapped)."""
    q = q.tolist()
    return max(abs(math.remainder(a - b, TWO_PI)) for a, b in zip(q[2:-1], q[3:])) > limit


def run_fast(sc, fail_mpc_at=(), progress=None) -> SimulationResult:
    """Run ``sc`` with the paper's controller in the compiled kernels."""
    rs = prepare(sc)
    plant, model = rs.plant, rs.model
    active = plant.kernel == 0
    train = plant.kernel in (2, 3)
    passive_train = plant.kernel == 3
    m, nq = plant.n_u, plant.n_q
    h, K, n_mpc, N, t = rs.h, rs.K, rs.n_mpc, rs.N, rs.t
    q_ref, u_ref, udot_ref, tau_d_all = rs.q_ref, rs.u_ref, rs.udot_ref, rs.tau_d_all
    NQ, NU, delay = rs.NQ, rs.NU, rs.delay
    T = sc.mpc.T
    fl = sc.faults
    hitch_limit = sc.mpc.hitch_angle_limit is not None
    if hitch_limit:
        tf = (np.arange(n_mpc)[:, None] + np.arange(1, sc.mpc.Np + 1)[None, :]) * T
        rf = rs.reference.at(tf.ravel())
        hitch_future = (rf.hitches.reshape(*tf.shape, -1) if train
                        else (rf.phi - rf.theta).reshape(tf.shape))
    fails = mpc_failure_steps(sc, n_mpc, fail_mpc_at)
    mpc = MPCController(sc.mpc, kind=plant, fast=True)

    x = rs.x0.copy()
    ubar = np.zeros(m)  # ū(−1) = 0
    tau_prev = np.zeros(m)
    integ = np.zeros(m)
    Q, U, QE, TAU = rs.records()
    UC, UB, SURF = (np.empty((N, m)) for _ in range(3))  # the cascade's records
    dub = np.full((n_mpc, m), np.nan)
    qp_ok = np.zeros(n_mpc, dtype=bool)
    qp_status = np.zeros(n_mpc, dtype=np.int64)
    qp_it = np.zeros(n_mpc, dtype=np.int64)
    qp_time = np.full(n_mpc, np.nan)
    qp_slack = np.full(n_mpc, np.nan)
    qp_fb = np.full(n_mpc, "", dtype=object)

    s_ = sc.smc
    ucdot_mode = _UCDOT_MODES[s_.ucdot]
    if train:  # packed bodies, N̄ (constant, eq. 8) of the plant and N̄⁻¹ of the controller
        kp, km = _train_kernels.pack(plant), _train_kernels.pack(model)
        Nbar_p = np.ascontiguousarray(plant.reduced_matrices(np.zeros(nq), np.zeros(m))[2])
        Nbar_inv = np.linalg.inv(model.reduced_matrices(np.zeros(nq), np.zeros(m))[2])
        gains_t = [per_entry(g, m) for g in (s_.surface_gain, s_.switching_gain,
                                             s_.reaching_gain)]
    else:
        kp = np.asarray(plant._k, dtype=float)
        km = np.asarray(model._k, dtype=float)
        gains = np.array([*s_.surface_gain, *s_.switching_gain, *s_.reaching_gain])
        tau_lim3 = np.concatenate([rs.tau_lim, np.full(3 - m, np.inf)])
        rate_lim3 = np.concatenate([rs.rate_lim, np.full(3 - m, np.inf)])
    cs_ref = np.column_stack([np.cos(q_ref[:, 2]), np.sin(q_ref[:, 2])])

    def measured_error(j: int):
        jd = j - delay
        if jd >= j or (jd < 0 and j == 0):
            base_q = x[:nq]
        else:
            base_q = Q[max(jd, 0)]
        return np.array(plant.posture_error(base_q + NQ[j], q_ref[j]))[: m + 1]

    jk_lim = sc.jackknife_angle if sc.jackknife_angle < math.pi else None
    collide = CollisionCheck.for_scenario(sc)  # None without a site: the paper's run unchanged
    fused = mpc._compiled and sc.mpc.solver == "daqp"
    ws = mpc.workspace() if fused else None
    status, message = Status.OK, "completed"
    consecutive = 0
    last = -1
    k_done = 0
    start = time.perf_counter()
    try:
        for k in range(n_mpc + 1):
            j0 = k * K
            if k < n_mpc:
                if fused:  # measurement, eq. 17 and the QP build in one compiled call
                    t_step = time.perf_counter()
                    if train:
                        _train_kernels.mpc_prepare(
                            j0, x, Q, U, NQ, NU, delay, q_ref, u_ref, ubar, sc.mpc.Np, sc.mpc.Nc,
                            T, ws["Qd"], ws["Rd"], sc.mpc.rho, ws["umin"], ws["umax"], ws["H"],
                            ws["f"], ws["bl"], ws["bu"], ws["G"], ws["E"])
                    else:
                        _kernels.mpc_prepare(active, j0, x, Q, U, NQ, NU, delay, q_ref, u_ref,
                                             ubar, sc.mpc.Np, sc.mpc.Nc, T, ws["Qd"], ws["Rd"],
                                             sc.mpc.rho, ws["umin"], ws["umax"], ws["H"],
                                             ws["f"], ws["bl"], ws["bu"], ws["G"], ws["E"])
                    step = mpc.step_prepared(ubar, t_step, force_failure=k in fails)
                else:
                    step = mpc.step(measured_error(j0), ubar, float(u_ref[j0, 0]),
                                    float(u_ref[j0, 1]),
                                    hitch_future[k] if hitch_limit else None,
                                    force_failure=k in fails)
                ubar[:] = step.ubar
                dub[k] = step.dubar
                qp_ok[k], qp_status[k] = step.ok, step.status
                qp_it[k], qp_time[k] = step.iterations, step.solve_time
                qp_slack[k], qp_fb[k] = step.slack, step.fallback
                k_done = k + 1
                consecutive = 0 if step.ok else consecutive + 1
                if consecutive > sc.mpc.Nc + 5:  # the shifted plan lasts Nc − 1 steps, then hold
                    status = Status.SOLVER_FAILED
                    message = (
                        f"the QP solver failed {consecutive} times in a row (last flag "
                        f"{step.status}) at t = {t[j0]:.2f} s; the fallback (shifted plan, "
                        "then hold) cannot bridge longer"
                    )
                    break
                j1 = j0 + K
            else:
                j1 = j0 + 1  # the final sample
            if progress is not None:
                progress(t[j0])
            if train:
                code, last = _train_kernels.run_segment(
                    passive_train, j0, j1, N - 1, h, x, ubar, integ, tau_prev, kp, Nbar_p, km,
                    Nbar_inv, *gains_t, ucdot_mode, s_.known_disturbance, COS_MIN,
                    fl.torque_limit is not None, rs.tau_lim, fl.torque_rate_limit is not None,
                    rs.rate_lim, fl.limits_known, delay, NQ, NU, q_ref, cs_ref, u_ref, udot_ref,
                    tau_d_all, Q, U, UC, UB, TAU, SURF, QE, sc.divergence_bound)
            else:
                code, last = _kernels.run_segment(
                    active, j0, j1, N - 1, h, x, ubar, False, integ, tau_prev, kp, km, gains,
                    ucdot_mode, s_.known_disturbance, COS_MIN, fl.torque_limit is not None,
                    tau_lim3, fl.torque_rate_limit is not None, rate_lim3, fl.limits_known,
                    delay, NQ, NU, q_ref, cs_ref, u_ref, udot_ref, tau_d_all, Q, U, UC, UB,
                    TAU, SURF, QE, sc.divergence_bound)
            if code != _kernels.OK:
                status, message = {_kernels.NAN: Status.NAN,
                                   _kernels.DIVERGED: Status.DIVERGED}[code], None
                break
            if collide is not None:
                jc = collide.first(Q, j0, last + 1)
                if jc >= 0:
                    status, message, last = Status.COLLISION, None, jc
                    break
            if jk_lim is not None and (
                    abs(math.remainder(Q[last, 2] - Q[last, 3], TWO_PI)) > jk_lim if not train
                    else _beyond(Q[last], jk_lim)):
                break  # jackknifed: the record is cut at the first sample beyond it below
    except KeyboardInterrupt:  # ``last`` ends the last completed segment: all of it is recorded
        status, message = Status.INTERRUPTED, None
    compute_time = time.perf_counter() - start
    if progress is not None:
        progress(t[max(last, 0)], final=True)

    n = last + 1
    # (|wrap(a)| <= |a|: the wrapped check only when the raw hitch angle comes near the limit)
    jk = -1 if jk_lim is None or not np.max(np.abs(Q[:n, 2:-1] - Q[:n, 3:])) > jk_lim else (
        rs.jackknife_index(sc, Q, 0, n))
    if jk >= 0:
        status, message, n = Status.JACKKNIFED, None, jk + 1
    kk = min(k_done, (n - 1) // K + 1)  # the MPC steps taken up to the last sample kept
    info = {
        "uc": UC[:n], "ubar": UB[:n], "surface": SURF[:n], "t_mpc": np.arange(kk) * T,
        "dubar": dub[:kk], "qp_ok": qp_ok[:kk], "qp_status": qp_status[:kk],
        "qp_iterations": qp_it[:kk], "qp_solve_time": qp_time[:kk], "qp_slack": qp_slack[:kk],
        "qp_fallback": qp_fb[:kk],
    }
    return rs.result(sc, status, message, n, (Q, U, QE, TAU), info, "fast",
                     "Cascade(MPCPosture, SlidingModeTorque)", compute_time)
