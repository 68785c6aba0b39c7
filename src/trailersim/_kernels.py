"""Compiled kernels of the fast simulation engine (numba).

These are the same equations as the readable reference path — :mod:`trailersim.model`
(``reduced_matrices``, ``rhs``, :func:`~trailersim.model.rk4_step`),
:class:`~trailersim.control.smc.SMCController` and :meth:`MPCController.build_qp` — written as
scalar loops that numba compiles. ``tests/test_fast.py`` checks that the fast engine reproduces
the reference engine's trajectories to tight tolerance; keep the two in step when editing either.

Constants are packed into arrays: ``k = [m0, A, Iφ, Iθ, m1 l, b, r, d]`` (see
``trailersim.model``); torque-controller gains ``g = [φ1, φ2, φ3, σ1, σ2, σ3, k1, k2, k3]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# status codes returned by run_segment
OK, NAN, DIVERGED = 0, 1, 2

TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always", error_model="numpy")
def _wrap(a):
    w = (a + math.pi) % TWO_PI - math.pi
    if w == -math.pi:
        w = math.pi
    return w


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
def _rhs(active, k, q0, q1, q2, q3, v, w1, w2, t0, t1, t2, d0, d1, d2, out):
    """Plant right-hand side (eqs. 3 and 9); writes [ẋ1, ẏ1, φ̇, θ̇, v̇, ẇ1, (ẇ2)] into out."""
    m0, A, Iphi, Ith, m1l, b, r, d = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7]
    s = math.sin(q2 - q3)
    c = math.cos(q2 - q3)
    out[0] = v * math.cos(q2)
    out[1] = v * math.sin(q2)
    out[2] = w1
    if active:
        f0 = (t0 + t1) / r + m1l * w1 * w1 - A * c * w2 * w2 - d0
        f1 = b * (t0 - t1) / r - t2 - m1l * w1 * v - d1
        f2 = t2 + A * c * w1 * v - d2
        beta = m0 * Ith - A * A * s * s
        out[3] = w2
        out[4] = (Ith * f0 + A * s * f2) / beta
        out[5] = f1 / Iphi
        out[6] = (A * s * f0 + m0 * f2) / beta
    else:
        thd = v * s / d
        f0 = (t0 + t1) / r - (Ith / d - 2.0 * A) * s * c * (w1 - thd) / d * v + m1l * w1 * w1 - d0
        f1 = b * (t0 - t1) / r - m1l * w1 * v - d1
        out[3] = thd
        out[4] = f0 / (m0 + (Ith / (d * d) - 2.0 * A / d) * s * s)
        out[5] = f1 / Iphi


@njit(cache=True, error_model="numpy")
def rk4(active, k, x, tau, td, h, k1, k2, k3, k4, tmp):
    """One RK4 step of the plant state x = [q; u] in place, τ and τd held."""
    n = x.size
    w2 = x[6] if active else 0.0
    _rhs(active, k, x[0], x[1], x[2], x[3], x[4], x[5], w2, tau[0], tau[1], tau[2],
         td[0], td[1], td[2], k1)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    _rhs(active, k, tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], tmp[6] if active else 0.0,
         tau[0], tau[1], tau[2], td[0], td[1], td[2], k2)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    _rhs(active, k, tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], tmp[6] if active else 0.0,
         tau[0], tau[1], tau[2], td[0], td[1], td[2], k3)
    for i in range(n):
        tmp[i] = x[i] + h * k3[i]
    _rhs(active, k, tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], tmp[6] if active else 0.0,
         tau[0], tau[1], tau[2], td[0], td[1], td[2], k4)
    for i in range(n):
        x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, inline="always", error_model="numpy")
def _measure(j, x, Q, U, NQ, NU, delay, nx, qm, um):
    """What the controllers see at sample j: the state ``delay`` steps ago plus noise (the
    current state when there is no delay, the initial one before the first recorded sample)."""
    jd = j - delay
    for i in range(nx):
        if jd >= j or (jd < 0 and j == 0):
            base = x[i]
        elif i < 4:
            base = Q[max(jd, 0), i]
        else:
            base = U[max(jd, 0), i - 4]
        if i < 4:
            qm[i] = base + NQ[j, i]
        else:
            um[i - 4] = base + NU[j, i - 4]


@njit(cache=True, error_model="numpy")
def run_segment(
    active, j0, j1, jlast, h, x, ubar, held, integ, tau_prev,
    kp, km, g, ucdot_mode, known, cos_min,
    has_lim, tau_lim, has_rate, rate_lim, limits_known, delay, NQ, NU,
    q_ref, cs_ref, u_ref, udot_ref, taud,
    Q, U, UC, UB, TAU, SURF, QE, bound,
):
    """Plant steps j0 … j1−1 (and the final sample if j1 − 1 == jlast) with ū held.

    Per step: measurement (delay, noise), eq. 29, u̇c, SMC torque (eq. 33) with the model
    constants ``km``, actuator limits, records, then one RK4 step of the plant (``kp``).
    With ``held`` true, ``ubar`` is not the MPC's ū but the desired velocities ``uc`` themselves,
    held over the segment with ``u̇c = 0`` (a velocity command of a policy,
    :mod:`trailersim.gym`: the cascade of a posture controller without ``desired``).
    State ``x = [q; u]``, ``integ`` (∫ε) and ``tau_prev`` are updated in place.

    Returns
    -------
    (status, j) : the status code and the last recorded index.
    """
    m = 3 if active else 2
    nx = 4 + m
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    tmp = np.empty(nx)
    qm = np.empty(4)
    um = np.empty(3)
    uc = np.zeros(3)
    ucd = np.zeros(3)
    eps = np.zeros(3)
    s = np.zeros(3)
    a = np.zeros(3)
    tau = np.zeros(3)
    td = np.zeros(3)
    m0, A, Iphi, Ith, m1l, b, r, d = km[0], km[1], km[2], km[3], km[4], km[5], km[6], km[7]
    dplant = kp[7]
    for j in range(j0, j1):
        # --- measurement: delayed, noisy (the true state is recorded in Q, U) -------------
        _measure(j, x, Q, U, NQ, NU, delay, nx, qm, um)
        # --- posture error (eq. 17), true for the record, measured for the controller ----
        cr = cs_ref[j, 0]  # cos φr, sin φr (precomputed)
        sr = cs_ref[j, 1]
        dx = x[0] - q_ref[j, 0]
        dy = x[1] - q_ref[j, 1]
        QE[j, 0] = cr * dx + sr * dy
        QE[j, 1] = -sr * dx + cr * dy
        QE[j, 2] = _wrap(x[2] - q_ref[j, 2])
        QE[j, 3] = _wrap(x[3] - q_ref[j, 3])
        ephi = _wrap(qm[2] - q_ref[j, 2])
        # --- desired velocities (eq. 29) and their derivative ----------------------------
        ce = math.cos(ephi)
        c = ce
        if abs(c) < cos_min:
            c = math.copysign(cos_min, c)
        if held:
            for i in range(m):
                uc[i] = ubar[i]
        else:
            uc[0] = (ubar[0] + u_ref[j, 0]) / c
            uc[1] = ubar[1] + u_ref[j, 1]
            if active:
                uc[2] = ubar[2] + u_ref[j, 2]
        if held or ucdot_mode == 2:
            ucd[0] = 0.0
            ucd[1] = 0.0
            ucd[2] = 0.0
        else:
            ucd[1] = udot_ref[j, 1]
            ucd[2] = udot_ref[j, 2]
            if ucdot_mode == 1 or abs(ce) < cos_min:
                ucd[0] = udot_ref[j, 0] / (1.0 if ucdot_mode == 1 else c)
            else:
                ucd[0] = (udot_ref[j, 0] * ce + (ubar[0] + u_ref[j, 0]) * math.sin(ephi)
                          * (um[1] - u_ref[j, 1])) / (ce * ce)
        # --- disturbance acting on the plant (projected for the passive vehicle) ---------
        if active:
            td[0] = taud[j, 0]
            td[1] = taud[j, 1]
            td[2] = taud[j, 2]
        else:
            td[0] = taud[j, 0] + taud[j, 2] * math.sin(x[2] - x[3]) / dplant
            td[1] = taud[j, 1]
            td[2] = 0.0
        # --- SMC (eqs. 33-45) on the measured state with the model constants -------------
        for i in range(m):
            eps[i] = uc[i] - um[i]
            s[i] = eps[i] + g[i] * integ[i]
            a[i] = ucd[i] + g[i] * eps[i] + g[3 + i] * math.tanh(s[i]) + g[6 + i] * s[i]
        sp = math.sin(qm[2] - qm[3])
        cp = math.cos(qm[2] - qm[3])
        v, w1 = um[0], um[1]
        if active:
            w2 = um[2]
            F0 = m0 * a[0] - A * sp * a[2] - m1l * w1 * w1 + A * cp * w2 * w2
            F1 = Iphi * a[1] + m1l * w1 * v
            F2 = -A * sp * a[0] + Ith * a[2] - A * cp * w1 * v
            if known:
                F0 += td[0]
                F1 += td[1]
                F2 += td[2]
            tau[2] = F2  # N̄⁻¹ in closed form: τm = F2, τr ± τl from rows 1-2
            tau[0] = 0.5 * (r * F0 + r * (F1 + F2) / b)
            tau[1] = 0.5 * (r * F0 - r * (F1 + F2) / b)
        else:
            thd = v * sp / d
            F0 = ((m0 + (Ith / (d * d) - 2.0 * A / d) * sp * sp) * a[0]
                  + (Ith / d - 2.0 * A) * sp * cp * (w1 - thd) / d * v - m1l * w1 * w1)
            F1 = Iphi * a[1] + m1l * w1 * v
            if known:
                F0 += td[0]
                F1 += td[1]
            tau[0] = 0.5 * (r * F0 + r * F1 / b)
            tau[1] = 0.5 * (r * F0 - r * F1 / b)
            tau[2] = 0.0
        # --- actuator limits -----------------------------------------------------------
        saturated = actuate(tau, tau_prev, m, h, has_rate, rate_lim, has_lim, tau_lim)
        if not (limits_known and saturated):
            for i in range(m):
                integ[i] += eps[i] * h
        # --- records -------------------------------------------------------------------
        for i in range(4):
            Q[j, i] = x[i]
        for i in range(m):
            U[j, i] = x[4 + i]
            UC[j, i] = uc[i]
            UB[j, i] = ubar[i]
            TAU[j, i] = tau[i]
            SURF[j, i] = s[i]
        if j == jlast:
            return OK, j
        # --- plant ---------------------------------------------------------------------
        rk4(active, kp, x, tau, td, h, k1, k2, k3, k4, tmp)
        for i in range(nx):
            if not math.isfinite(x[i]):
                return NAN, j
        if math.hypot(x[0] - q_ref[j + 1, 0], x[1] - q_ref[j + 1, 1]) > bound:
            return DIVERGED, j
    return OK, j1 - 1


@njit(cache=True, error_model="numpy")
def mpc_build(vr, w1r, qe, ubar_prev, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax, H, f, bl, bu,
              G, E):
    """The QP of eq. 27 (default formulation: hard ū bounds, no hitch limit), in place.

    Fills ``H`` (Nc m + 1 square), ``f`` (Nc m + 1) and the bounds ``bl``, ``bu`` (Nc m) of the
    cumulative constraint ``umin <= ū(t−1) + Σ Δū <= umax`` (eq. 26). ``G`` (Np, n, m) and
    ``E`` (Np, n) are workspace.

    Uses the structure of the augmented model (eq. 22): with ``M_l = A_k^l B_k``, the Markov
    blocks are ``C̄ Ā^i B̄ = G_i = Σ_{l≤i} M_l`` and the free response is
    ``C̄ Ā^(i+1) ξ = A_k^(i+1) qe + G_i ū(t−1)``, so Θ's block (i, j) is ``G_(i−j)`` (eq. 24) and
    ``H = 2 (Θᵀ Q Θ + R)``, ``g = 2 Θᵀ Q (Ψ ξ)`` are accumulated block by block.

    And the structure of eqs. 19–20: ``A_k`` mixes only (ex, ey, ephi) into (ex, ey), and the
    angle errors integrate their own input (``B[2, 1] = B[3, 2] = 1``), so every ``G_i`` is zero
    but for rows 0–1 in columns 0–1 and the integrator entries ``G_i[r, r − 1]`` (r ≥ 2). The
    products skip those exact zeros (a third of the multiply-adds of the dense sums, same result).
    """
    a01 = w1r * T  # A_k = I + A T (eq. 20): the only off-diagonal entries
    a10 = -w1r * T
    a12 = vr * T
    # M_0 = B_k = B T (B[0,0] = B[2,1] = 1, and B[3,2] = 1 for the active vehicle)
    M = np.zeros((n, m))
    M[0, 0] = T
    M[2, 1] = T
    if n == 4:
        M[3, 2] = T
    p = np.empty(n)
    for r in range(n):
        p[r] = qe[r]
    for i in range(Np):
        # p <- A_k p  (A_k^(i+1) qe)
        p0 = p[0] + a01 * p[1]
        p1 = p[1] + a10 * p[0] + a12 * p[2]
        p[0] = p0
        p[1] = p1
        for r in range(n):
            for c in range(m):
                G[i, r, c] = M[r, c] + (G[i - 1, r, c] if i > 0 else 0.0)
        for r in range(n):
            acc = p[r]
            for c in range(m):
                acc += G[i, r, c] * ubar_prev[c]
            E[i, r] = acc
        # M <- A_k M
        for c in range(m):
            m0 = M[0, c] + a01 * M[1, c]
            m1 = M[1, c] + a10 * M[0, c] + a12 * M[2, c]
            M[0, c] = m0
            M[1, c] = m1
    nz = Nc * m
    # H blocks (a, b), a <= b: Σ_{i=b}^{Np−1} G_(i−a)ᵀ Q G_(i−b) = S_δ(Np − b), δ = b − a,
    # with the cumulative sums S_δ(L) = Σ_{k<L} G_(k+δ)ᵀ Q G_k (Θ is block Toeplitz).
    # The sparsity of G_i (see the docstring) leaves 5 (active) or 3 (passive) non-zero entries
    # of each m × m product; they are summed in the order of the dense sum over r, without its
    # exact zeros, so the result is the same to the last bit.
    Q0, Q1, Q2 = Qd[0], Qd[1], Qd[2]
    Q3 = Qd[3] if n == 4 else 0.0
    for dl in range(Nc):
        s00 = 0.0
        s01 = 0.0
        s10 = 0.0
        s11 = 0.0
        s22 = 0.0
        for k in range(Np - dl):
            kd = k + dl
            w00 = G[kd, 0, 0] * Q0  # G_(k+δ)[r, c1] Q[r]
            w10 = G[kd, 1, 0] * Q1
            w01 = G[kd, 0, 1] * Q0
            w11 = G[kd, 1, 1] * Q1
            s00 += w00 * G[k, 0, 0] + w10 * G[k, 1, 0]
            s01 += w00 * G[k, 0, 1] + w10 * G[k, 1, 1]
            s10 += w01 * G[k, 0, 0] + w11 * G[k, 1, 0]
            s11 += w01 * G[k, 0, 1] + w11 * G[k, 1, 1] + G[kd, 2, 1] * Q2 * G[k, 2, 1]
            if n == 4:
                s22 += G[kd, 3, 2] * Q3 * G[k, 3, 2]
            L = k + 1
            b = Np - L  # this S_δ(L) is block (b − δ, b) when δ <= b < Nc
            if b < Nc and b >= dl:
                a = b - dl
                ra = a * m
                rb = b * m
                H[ra, rb] = 2.0 * s00
                # on the diagonal (δ = 0) the dense loop left its lower entry S[1, 0] in both
                H[ra, rb + 1] = 2.0 * (s01 if dl > 0 else s10)
                H[ra + 1, rb] = 2.0 * s10
                H[ra + 1, rb + 1] = 2.0 * s11
                if n == 4:
                    H[ra, rb + 2] = 0.0
                    H[ra + 1, rb + 2] = 0.0
                    H[ra + 2, rb] = 0.0
                    H[ra + 2, rb + 1] = 0.0
                    H[ra + 2, rb + 2] = 2.0 * s22
                for c1 in range(m):  # the symmetric block (b, a)
                    for c2 in range(m):
                        H[rb + c2, ra + c1] = H[ra + c1, rb + c2]
    # g = 2 Θᵀ Q e: column c1 of G_(i−a) meets rows 0, 1 (c1 < 2) and the integrator row c1 + 1
    for a in range(Nc):
        for c1 in range(m):
            acc = 0.0
            for i in range(a, Np):
                ia = i - a
                if c1 < 2:
                    acc += G[ia, 0, c1] * Q0 * E[i, 0]
                    acc += G[ia, 1, c1] * Q1 * E[i, 1]
                if c1 >= 1:
                    acc += G[ia, c1 + 1, c1] * Qd[c1 + 1] * E[i, c1 + 1]
            f[a * m + c1] = 2.0 * acc
    for i in range(nz):
        H[i, i] += 2.0 * Rd[i % m]
        H[i, nz] = 0.0
        H[nz, i] = 0.0
    H[nz, nz] = 2.0 * rho
    f[nz] = 0.0
    for kk in range(Nc):
        for i in range(m):
            bl[kk * m + i] = umin[i] - ubar_prev[i]
            bu[kk * m + i] = umax[i] - ubar_prev[i]


@njit(cache=True, error_model="numpy")
def mpc_prepare(active, j, x, Q, U, NQ, NU, delay, q_ref, u_ref, ubar, Np, Nc, T, Qd, Rd, rho,
                umin, umax, H, f, bl, bu, G, E):
    """Measure at sample j, form the posture error (eq. 17) and build the MPC's QP (eq. 27)."""
    m = 3 if active else 2
    n = m + 1
    qm = np.empty(4)
    um = np.empty(3)
    _measure(j, x, Q, U, NQ, NU, delay, 4 + m, qm, um)
    cr = math.cos(q_ref[j, 2])
    sr = math.sin(q_ref[j, 2])
    dx = qm[0] - q_ref[j, 0]
    dy = qm[1] - q_ref[j, 1]
    qe = np.empty(n)
    qe[0] = cr * dx + sr * dy
    qe[1] = -sr * dx + cr * dy
    qe[2] = _wrap(qm[2] - q_ref[j, 2])
    if active:
        qe[3] = _wrap(qm[3] - q_ref[j, 3])
    mpc_build(u_ref[j, 0], u_ref[j, 1], qe, ubar, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax,
              H, f, bl, bu, G, E)


@njit(cache=True, error_model="numpy")
def natural_trailer(t, phir, vr, theta0, d):
    """θn' = vr sin(φr − θn)/d along the reference, RK4 over pairs of samples (see simulation)."""
    n = t.size
    th = np.empty(n)
    th[0] = theta0
    j = 0
    while j + 2 < n:
        H = t[j + 2] - t[j]
        x = th[j]
        k1 = vr[j] * math.sin(phir[j] - x) / d
        k2 = vr[j + 1] * math.sin(phir[j + 1] - (x + 0.5 * H * k1)) / d
        k3 = vr[j + 1] * math.sin(phir[j + 1] - (x + 0.5 * H * k2)) / d
        k4 = vr[j + 2] * math.sin(phir[j + 2] - (x + H * k3)) / d
        th[j + 2] = x + H / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        th[j + 1] = x + 0.5 * H * (k1 + (k2 + k3) / 2.0)
        j += 2
    if j + 1 < n:
        H = t[j + 1] - t[j]
        th[j + 1] = th[j] + H * vr[j] * math.sin(phir[j] - th[j]) / d
    return th
