"""The compiled segment (numba): the plant advanced from sample j0 to j1 under a held command,
with the torque layer, the actuator and the measurement inside.

Per plant step ``j`` (docs/model.md §2–3, §5–7, §10, §14), as the readable stepper
(:class:`~trailersim.sim.stepper.ReadableStepper`) does it with the Python objects:

1. the measurement: the state ``delay`` steps ago plus the sensor noise; with a predictor of
   ``D`` steps (:class:`~trailersim.control.aware.Predicted`), the state predicted over them;
2. the desired velocities from the held command (``law``): eq. 29 with ū held (the paper's
   posture controller), ``u_r + ū`` clipped (the nonlinear MPC), or the command itself;
3. the torque layer (``layer``): the sliding-mode law of eq. 33, the same with the disturbance
   observer's estimate (§14.1, its own limits and anti-windup), or none (the command is a torque,
   applied at ``j0`` and held);
4. the actuator's limits (rate, then magnitude), the records, one RK4 step of the plant, the
   NaN and divergence checks.

The laws are the compiled twins of :mod:`trailersim.control` (``desired``, ``SlidingModeLaw``,
``DisturbanceObserver``, ``Predicted``); the dynamics those of :mod:`trailersim.model.compiled`.
tests/test_engines.py holds every controller kind on every vehicle to the readable loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trailersim.control._mpc_kernels import build, mpc_build, mpc_build_train, mpc_solve
from trailersim.model.compiled import (
    force,
    project,
    reduced,
    rk4,
    torque,
    wrap,
)
from trailersim.sim.compiled._clock import monotonic

__all__ = ["OK", "NAN", "DIVERGED", "SOLVER_FAILED", "PAST_END", "LAW_EQ29", "LAW_OFFSET",
           "LAW_HELD", "run_segment", "run_fused", "mpc_prepare", "mpc_prepare_train", "measure"]

# status codes returned by run_segment (and run_fused: the MPC's own two)
OK, NAN, DIVERGED = 0, 1, 2
SOLVER_FAILED, PAST_END = 3, 4
# the desired-velocity laws (trailersim.control.compiled)
LAW_EQ29, LAW_OFFSET, LAW_HELD = 0, 1, 2


@njit(cache=True, inline="always", error_model="numpy")
def actuate(tau, tau_prev, m, h, has_rate, rate_lim, has_lim, tau_lim):
    """The actuator's limits on the commanded torque, in place: its rate (``±rate_lim`` from the
    last applied ``tau_prev`` over one step h), then its magnitude (``±tau_lim``); ``tau_prev``
    becomes the applied torque. Returns whether any limit bound (the SMC's anti-windup)."""
    saturated = False
    for i in range(m):
        if has_rate:
            lo = tau_prev[i] - rate_lim[i] * h
            hi = tau_prev[i] + rate_lim[i] * h
            if tau[i] < lo:
                tau[i] = lo
                saturated = True
            elif tau[i] > hi:
                tau[i] = hi
                saturated = True
        if has_lim:
            if tau[i] < -tau_lim[i]:
                tau[i] = -tau_lim[i]
                saturated = True
            elif tau[i] > tau_lim[i]:
                tau[i] = tau_lim[i]
                saturated = True
        tau_prev[i] = tau[i]
    return saturated


@njit(cache=True, inline="always", error_model="numpy")
def measure(j, x, Q, U, NQ, NU, delay, nq, nu, xm):
    """What the controllers see at sample j, ``xm = [q; u]``: the state ``delay`` steps ago plus
    noise (the current state when there is no delay, the initial one before the first recorded
    sample)."""
    jd = j - delay
    current = jd >= j or (jd < 0 and j == 0)
    jj = max(jd, 0)
    for i in range(nq):
        xm[i] = (x[i] if current else Q[jj, i]) + NQ[j, i]
    for i in range(nu):
        xm[nq + i] = (x[nq + i] if current else U[jj, i]) + NU[j, i]


@njit(cache=True, error_model="numpy")
def run_segment(train, head, j0, j1, tail, smc, dob, pred):
    """Plant steps j0 … j1−1 (and the final sample if j1 − 1 == jlast) under the held command
    ``held`` (module docstring).

    The optional parts are arguments, None when absent, and numba compiles only the parts a
    run has (it drops the branches their types rule out): ``train`` the plant's group (None: the
    one-trailer closed forms, :mod:`trailersim.model.compiled`); ``smc`` the sliding-mode layer
    ``(gphi, gsig, gk, ucdot_mode, known, antiwindup, integ, UC, UB, SURF)`` (None: the command
    is a torque, applied at ``j0`` and held); ``dob`` the observer layer's ``(alpha, own_lim,
    own_rate, own_prev, state, applied, EST, SAT)`` on top of it. The predictor's
    ``pred = (D, ring, psum)`` is always given (``D = 0``: none), a branch rather than a variant:
    its code is small, and every variant is a compilation of its own.

    ``head``: ``(fp, kp, Nbar_p, fm, km, Nbar_m, Ninv_m, ws)``, the plant's compiled form, the
    controller's model's and their scratch arrays (:func:`trailersim.model.compiled.workspace`);
    ``tail``: the run's arrays and settings, in the order unpacked below. State updated in
    place: ``x = [q; u]``, ``integ`` (∫ε of the PI surfaces), ``tau_prev`` (the applied
    torque), ``own_prev`` (the observer layer's last output), the observer's ``state`` (``[τ̂d
    (n_u), x of the last observed measurement, seen]``), ``applied`` (the layer's outputs, a
    ring of D + 1), ``ring``/``psum`` (the predictor's steps, a ring of D, and their sum).

    Returns
    -------
    (status, j, hitch) : the status code, the last recorded index and the largest raw hitch angle
        |α_i − α_(i+1)| recorded in the segment (the jackknife check's screen).
    """
    fp, kp, Nbar_p, fm, km, Nbar_m, Ninv_m, ws = head
    (jlast, h, x, held, law, cos_min, umin, umax, tau_prev,
     has_lim, tau_lim, has_rate, rate_lim, delay, NQ, NU,
     q_ref, cs_ref, u_ref, udot_ref, taud, Q, U, QE, TAU, bound) = tail
    k1, k2, k3, k4, tmp, Mb, cu, rhs, W = ws
    nq = Q.shape[1]
    m = U.shape[1]
    nt = TAU.shape[1]
    nx = nq + m
    xm = np.empty(nx)  # measured
    xp = np.empty(nx)  # the predictor's step
    mid = np.empty(nx)
    uc = np.zeros(m)
    ucd = np.zeros(m)
    eps = np.zeros(m)
    s = np.zeros(m)
    a = np.zeros(m)
    F = np.zeros(m)
    tau = np.zeros(max(nt, 3))
    out = np.zeros(m)  # the layer's output (before the actuator)
    td = np.zeros(max(m, 3))
    D, ring, psum = pred
    lag = D if D > 0 else 0
    # what the layer sees: the measurement, or the measurement predicted over the delay
    xc = np.empty(nx) if D > 0 else xm
    hitch = 0.0
    for j in range(j0, j1):
        # --- measurement: delayed, noisy (the true state is recorded in Q, U) -------------
        measure(j, x, Q, U, NQ, NU, delay, nq, m, xm)
        if D > 0:
            for i in range(nx):
                xc[i] = xm[i] + psum[i]
        # --- posture error (eq. 17) of the true state, for the record ---------------------
        cr = cs_ref[j, 0]
        sr = cs_ref[j, 1]
        dx = x[0] - q_ref[j, 0]
        dy = x[1] - q_ref[j, 1]
        QE[j, 0] = cr * dx + sr * dy
        QE[j, 1] = -sr * dx + cr * dy
        for i in range(2, nq):
            QE[j, i] = wrap(x[i] - q_ref[j, i])
        # --- the disturbance acting on the plant, in its reduced coordinates -------------
        project(train, fp, kp, x, taud, j, td)
        if smc is not None:
            gphi, gsig, gk, ucdot_mode, known, antiwindup, integ, UC, UB, SURF = smc
            # --- desired velocities from the held command and their derivative -----------
            if law == LAW_EQ29:  # eq. 29, guarded (docs/model.md §10.7), u̇c by §10.2
                ephi = wrap(xc[2] - q_ref[j, 2])
                ce = math.cos(ephi)
                c = ce
                if abs(c) < cos_min:
                    c = math.copysign(cos_min, c)
                uc[0] = (held[0] + u_ref[j, 0]) / c
                for i in range(1, m):
                    uc[i] = held[i] + u_ref[j, i]
                if ucdot_mode == 2:
                    for i in range(m):
                        ucd[i] = 0.0
                else:
                    for i in range(1, m):
                        ucd[i] = udot_ref[j, i]
                    if ucdot_mode == 1 or abs(ce) < cos_min:
                        ucd[0] = udot_ref[j, 0] / (1.0 if ucdot_mode == 1 else c)
                    else:
                        ucd[0] = (udot_ref[j, 0] * ce + (held[0] + u_ref[j, 0])
                                  * math.sin(ephi) * (xc[nq + 1] - u_ref[j, 1])) / (ce * ce)
            elif law == LAW_OFFSET:  # u_r + ū within the input bounds, u̇c = u̇_r
                for i in range(m):
                    v = u_ref[j, i] + held[i]
                    uc[i] = min(max(v, umin[i]), umax[i])
                    ucd[i] = 0.0 if ucdot_mode == 2 else udot_ref[j, i]
            else:  # the command held, u̇c = 0
                for i in range(m):
                    uc[i] = held[i]
                    ucd[i] = 0.0
            # --- the disturbance observer (docs/model.md §14.1) ---------------------------
            if dob is not None:
                alpha, own_lim, own_rate, own_prev, state, applied, EST, SAT = dob
                nring = applied.shape[0]
                io = j - 1 - lag  # the call whose torque led to this measurement
                if io >= -1:
                    if state[m + nx] > 0.0:
                        for i in range(nx):
                            mid[i] = 0.5 * (state[m + i] + xm[i])
                        reduced(train, fm, km, mid, nq, Mb, cu, W)
                        for i in range(m):
                            nt_i = 0.0
                            if io >= 0:
                                for c2 in range(nt):
                                    nt_i += Nbar_m[i, c2] * applied[io % nring, c2]
                            acc = 0.0
                            for c2 in range(m):
                                acc += Mb[i, c2] * (xm[nq + c2] - state[m + nq + c2])
                            implied = nt_i - cu[i] - acc / h
                            state[i] = state[i] + alpha * (implied - state[i])
                    for i in range(nx):
                        state[m + i] = xm[i]
                    state[m + nx] = 1.0
            # --- the sliding-mode law (eq. 33) on what the layer sees ----------------------
            for i in range(m):
                eps[i] = uc[i] - xc[nq + i]
                s[i] = eps[i] + gphi[i] * integ[i]
                a[i] = ucd[i] + gphi[i] * eps[i] + gsig[i] * math.tanh(s[i]) + gk[i] * s[i]
            force(train, fm, km, xc, nq, a, F, Mb, cu, W)
            if dob is not None:
                for i in range(m):
                    F[i] += dob[4][i]  # the observer's estimate τ̂d
            elif known:
                for i in range(m):
                    F[i] += td[i]
            torque(train, fm, km, Ninv_m, F, tau)
            saturated = False
            if dob is not None:  # its own limits (rate, then magnitude), anti-windup
                alpha, own_lim, own_rate, own_prev, state, applied, EST, SAT = dob
                for i in range(nt):
                    v = min(max(tau[i], own_prev[i] - own_rate[i] * h),
                            own_prev[i] + own_rate[i] * h)
                    v = min(max(v, -own_lim[i]), own_lim[i])
                    if v != tau[i]:
                        saturated = True
                    tau[i] = v
                    own_prev[i] = v
                    applied[j % applied.shape[0], i] = v
                SAT[j] = 1.0 if saturated else 0.0
                for i in range(m):
                    EST[j, i] = state[i]
            if D > 0:  # the predictor steps with the layer's output (before the
                for i in range(nt):  # actuator)
                    out[i] = tau[i]
            bound_ = actuate(tau, tau_prev, nt, h, has_rate, rate_lim, has_lim, tau_lim)
            if dob is None:
                saturated = antiwindup and bound_
                if D > 0 and antiwindup:  # its own clip is the actuator's
                    for i in range(nt):
                        out[i] = tau[i]
            if not saturated:
                for i in range(m):
                    integ[i] += eps[i] * h
            for i in range(m):
                UC[j, i] = uc[i]
                UB[j, i] = held[i]
                SURF[j, i] = s[i]
        else:  # a torque command, applied through the actuator at j0 and held
            if j == j0:
                for i in range(nt):
                    tau[i] = held[i]
                actuate(tau, tau_prev, nt, h, has_rate, rate_lim, has_lim, tau_lim)
            else:
                for i in range(nt):
                    tau[i] = tau_prev[i]
            if D > 0:
                for i in range(nt):
                    out[i] = tau[i]
        # --- records -------------------------------------------------------------------
        for i in range(nq):
            Q[j, i] = x[i]
        for i in range(m):
            U[j, i] = x[nq + i]
        for i in range(nt):
            TAU[j, i] = tau[i]
        for i in range(nq - 3):
            hv = abs(x[2 + i] - x[3 + i])
            if hv > hitch:
                hitch = hv
        # --- the predictor: one step of the controller's model from what it saw ----------
        if D > 0:
            for i in range(nx):
                xp[i] = xc[i]
            for i in range(m):
                F[i] = 0.0
            if dob is not None:
                for i in range(m):
                    F[i] = dob[4][i]
            rk4(train, fm, km, Nbar_m, xp, nq, out, F, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W)
            slot = j % D
            for i in range(nx):
                delta = xp[i] - xc[i]
                psum[i] = psum[i] + delta
                if j + 1 > D:
                    psum[i] = psum[i] - ring[slot, i]
                ring[slot, i] = delta
        if j == jlast:
            return OK, j, hitch
        # --- plant ---------------------------------------------------------------------
        rk4(train, fp, kp, Nbar_p, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W)
        for i in range(nx):
            if not math.isfinite(x[i]):
                return NAN, j, hitch
        if math.hypot(x[0] - q_ref[j + 1, 0], x[1] - q_ref[j + 1, 1]) > bound:
            return DIVERGED, j, hitch
    return OK, j1 - 1, hitch


@njit(cache=True, error_model="numpy")
def run_fused(train, head, j0, jstop, tail, smc, dob, pred, mpc):
    """The run from sample ``j0`` with the paper's MPC inside: at every MPC sample the
    measurement, eq. 17, the QP (eq. 27), DAQP's C entry and the fallback (as
    :meth:`MPCPosture.step <trailersim.control.cascade.MPCPosture.step>` on the compiled
    workspace), then the segment to the next sample with ū held (:func:`run_segment`).

    Returns to Python after the first segment that needs it: an end (NaN, divergence), a
    hitch screen beyond ``jk`` (the exact jackknife check is Python's), a collision check due
    (``due``: the last sample at which none is), the run's last sample, or ``jstop`` reached;
    before a segment, when the solver failed too often (``SOLVER_FAILED``) or the MPC is past
    its steps (``PAST_END``).

    ``mpc``: ``(spc, skip_final, jk, due, settings, qp, state, records, clock)`` unpacked below.

    Returns
    -------
    (status, start, last, hitch, flag) : the code, the start and last sample of the last
        segment, its hitch screen, the last QP's exit flag.
    """
    (spc, skip_final, jk, due, Np, Nc, T, Qd, Rd, rho, umin, umax, H, f, bl, bu, G, E,
     ptrs, result, z, sense, dlo, dhi,
     ubar, counters, fails, called, plan, plan_state, dubar,
     R_dubar, R_ok, R_status, R_iter, R_time, R_slack, R_fb, max_failures, clock_id, ts) = mpc
    # what the measurement and the QP need of ``tail`` (its order: _segment's unpacking)
    jlast, x, held, delay, NQ, NU = tail[0], tail[2], tail[3], tail[13], tail[14], tail[15]
    q_ref, u_ref, Q, U = tail[16], tail[18], tail[21], tail[22]
    N = jlast + 1
    m = ubar.size
    n_mpc = fails.size
    qe = np.empty(m + 1)
    flag = 1
    while True:
        final = j0 == N - 1
        if j0 % spc == 0 and not (final and skip_final and called[0]):
            k = counters[0]
            if k >= n_mpc:
                return PAST_END, j0, j0 - 1, 0.0, flag
            t0 = monotonic(clock_id, ts)
            _posture_error(j0, x, Q, U, NQ, NU, delay, q_ref, qe)
            build(train, u_ref[j0, 0], u_ref[j0, 1], qe, ubar, m + 1, m, Np, Nc, T, Qd, Rd, rho,
                  umin, umax, H, f, bl, bu, G, E)
            ok, flag, iterations, slack, fb = mpc_solve(ptrs, result, z, sense, fails[k], ubar,
                                                        dubar, plan, plan_state, dlo, dhi, umin,
                                                        umax)
            for i in range(m):
                R_dubar[k, i] = dubar[i]
            R_ok[k] = ok
            R_status[k] = flag
            R_iter[k] = iterations
            R_slack[k] = slack
            R_fb[k] = fb
            R_time[k] = monotonic(clock_id, ts) - t0
            counters[0] = k + 1
            counters[1] = 0 if ok else counters[1] + 1
            called[0] = True
            if counters[1] > max_failures:
                return SOLVER_FAILED, j0, j0 - 1, 0.0, flag
        for i in range(m):
            held[i] = ubar[i]
        j1 = N if final else min(j0 + spc, N - 1)
        code, last, hitch = run_segment(train, head, j0, j1, tail, smc, dob, pred)
        if code != OK or hitch > jk or last >= due or last == jlast or j1 >= jstop:
            return code, j0, last, hitch, flag
        j0 = j1


@njit(cache=True, error_model="numpy")
def _posture_error(j, x, Q, U, NQ, NU, delay, q_ref, qe):
    """The measured posture error at sample j (eq. 17), ``qe`` of n = n_u + 1 entries."""
    nq = Q.shape[1]
    m = U.shape[1]
    xm = np.empty(nq + m)
    measure(j, x, Q, U, NQ, NU, delay, nq, m, xm)
    cr = math.cos(q_ref[j, 2])
    sr = math.sin(q_ref[j, 2])
    dx = xm[0] - q_ref[j, 0]
    dy = xm[1] - q_ref[j, 1]
    qe[0] = cr * dx + sr * dy
    qe[1] = -sr * dx + cr * dy
    for i in range(2, qe.size):
        qe[i] = wrap(xm[i] - q_ref[j, i])


@njit(cache=True, error_model="numpy")
def mpc_prepare(j, x, Q, U, NQ, NU, delay, q_ref, u_ref, ubar, Np, Nc, T, Qd, Rd, rho,
                umin, umax, H, f, bl, bu, G, E):
    """Measure at sample j, form the posture error (eq. 17) and build the MPC's QP (eq. 27) into
    its workspace, for the paper's vehicles (the error state of n = n_u + 1 ≤ 4 entries)."""
    m = U.shape[1]
    qe = np.empty(m + 1)
    _posture_error(j, x, Q, U, NQ, NU, delay, q_ref, qe)
    mpc_build(u_ref[j, 0], u_ref[j, 1], qe, ubar, m + 1, m, Np, Nc, T, Qd, Rd, rho, umin, umax,
              H, f, bl, bu, G, E)


@njit(cache=True, error_model="numpy")
def mpc_prepare_train(j, x, Q, U, NQ, NU, delay, q_ref, u_ref, ubar, Np, Nc, T, Qd, Rd, rho,
                      umin, umax, H, f, bl, bu, G, E):
    """:func:`mpc_prepare` for an error state of any size (every heading of a train)."""
    m = U.shape[1]
    qe = np.empty(m + 1)
    _posture_error(j, x, Q, U, NQ, NU, delay, q_ref, qe)
    mpc_build_train(u_ref[j, 0], u_ref[j, 1], qe, ubar, m + 1, m, Np, Nc, T, Qd, Rd, rho, umin,
                    umax, H, f, bl, bu, G, E)
