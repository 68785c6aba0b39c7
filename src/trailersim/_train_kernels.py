"""Compiled kernels of the fast engine for trains (numba), generic in the number of carts N.

The same equations as the readable path — :mod:`trailersim.model.train` (``_jacobians``,
``_M_C``, ``_S_Sdot``, ``_reduced``), :func:`~trailersim.model.rk4_step`,
:class:`~trailersim.control.smc.SMCController` (eq. 33), eq. 29 and
:meth:`MPCController.build_qp <trailersim.control.mpc.MPCController.build_qp>` (eq. 27) —
written as scalar loops over arrays sized at run time, so one compilation serves every
N ≤ :data:`~trailersim.model.train.MAX_TRAILERS`. ``tests/test_fast_train.py`` checks that the
fast engine reproduces the generic loop sample for sample; keep the two in step when editing
either. The one-trailer vehicles keep their closed-form kernels (:mod:`trailersim._kernels`).

The reduced model (eq. 8) from the body Jacobians (docs/model.md §13). Every body k sits at
p_k = P + Σ_j R(α_j) c_kj, so column j of its Jacobian J_k is (jx, jy) = dR(α_j)/dα_j c_kj and
column j of J̇_k is (−jy, jx) α̇_j. With the reduced Jacobian J_k S and the body's acceleration
bias a_k = J_k Ṡ u + J̇_k S u (p̈_k = J_k S u̇ + a_k),

    M̄ = Sᵀ M S = Σ m_k (J_k S)ᵀ (J_k S) + Sᵀ Ī S,
    C̄ u = Sᵀ (M Ṡ + C S) u = Σ m_k (J_k S)ᵀ a_k + Sᵀ Ī Ṡ u,

(Ī = the yaw inertias on the angles, C = Σ m Jᵀ J̇): the products of ``_reduced``, and only
the product C̄ u, which is all the plant (eq. 9) and the SMC (eq. 33) use. The sums over the
bodies are taken per group: group i holds the bodies whose last angle is α_i (the tractor's
bodies, i = 0; cart i's body and wheels). Every body of group i has the same columns h_j =
dR(θ_j)/dθ_j (−d_j, 0) for the carts ahead (1 ≤ j < i: the hitch chain K_{j−1} → K_j), and its own
column o = dR(α_i)/dα_i c, linear in its offset c. So a group enters through its mass μ_i, the
first moment O_i = dR(α_i)/dα_i Σ m c and the second moment κ_i = Σ m |c|² (|o| = |c|, and
o · R90 o = 0 for the J̇ term, R90 (x, y) = (−y, x)); the shared columns are summed over the mass
behind each hitch. M̄ costs O(N²) and C̄ u O(N) per call, the same sums in another order (tested
against ``reduced_matrices`` to 1e-12).

Constants are packed by :func:`pack` into one array ``k = [b, r, N, μ (N+1), Σ m c_x (N+1),
Σ m c_y (N+1), κ (N+1), I (N+1), d (N)]``: the track and wheel radius [m], and per angle
(α_0 = φ, α_j = θ_j) the group's mass [kg], first moments along and across the angle's frame
[kg m], second moment and the yaw inertia summed [kg m²]; the hitch lengths d_j [m].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trailersim._kernels import DIVERGED, NAN, OK, _wrap, actuate

__all__ = ["pack", "run_segment", "mpc_build", "mpc_prepare", "reduced_terms"]

# rows of the workspace W, shape (_ROWS, N + 2), of reduced_terms (per angle j): cos α_j, sin α_j,
# α̇_j = (S u)[2 + j], (Ṡ u)[2 + j], g_j and ġ_j (passive), the hitch column h_j, the first moment
# O_j, the shared acceleration α_j and the group sums β_j (module docstring)
_CA, _SA, _AD, _SDA, _G, _GD, _HX, _HY, _OX, _OY, _AX, _AY, _BX, _BY = range(14)
_ROWS = 14


def pack(model) -> np.ndarray:
    """The train ``model``'s constants as the kernels' array ``k`` (module docstring).

    The bodies are grouped by the last angle their offsets use (the tractor's: φ, a cart's: its
    own θ_i); every body of group i must sit at ``−d_j`` along the frame of each angle j < i
    ahead of it (the on-axle hitch chain), which :class:`~trailersim.model.TrainVehicle` builds.
    """
    m, cx, cy, inertia, d = model.body_constants
    p = model.params
    n1 = cx.shape[1]
    mu, sx, sy, kappa = np.zeros(n1), np.zeros(n1), np.zeros(n1), np.zeros(n1)
    for body in range(m.size):
        used = np.flatnonzero((cx[body] != 0.0) | (cy[body] != 0.0))
        i = int(used[-1]) if used.size else 0
        ahead = np.arange(1, i)
        if not (np.all(cx[body, ahead] == -d[ahead - 1]) and np.all(cy[body, ahead] == 0.0)
                and not np.any(cx[body, i + 1:]) and not np.any(cy[body, i + 1:])
                and (i == 0 or not (cx[body, 0] or cy[body, 0]))):
            raise ValueError(f"pack: body {body} of {type(model).__name__} is not on the "
                             "on-axle hitch chain the train kernels assume")
        mu[i] += m[body]
        sx[i] += m[body] * cx[body, i]
        sy[i] += m[body] * cy[body, i]
        kappa[i] += m[body] * (cx[body, i] ** 2 + cy[body, i] ** 2)
    return np.ascontiguousarray(np.concatenate(
        [[p.b, p.r, n1 - 1], mu, sx, sy, kappa, inertia, d]), dtype=float)


@njit(cache=True, inline="always", error_model="numpy")
def reduced_terms(passive, k, x, uo, Mb, cu, W):
    """M̄(q) (n_u × n_u) and C̄(q, q̇) u with q̇ = S(q) u (eq. 8), into ``Mb`` and ``cu``; q is
    ``x[:uo]``, u ``x[uo:]`` (no views: a view costs a reference count in the hot loop).

    ``passive``: the towed train (u = [v, w1], θ̇_i = v g_i(q)); else every heading is an input
    (u = [v, w1, …, w_{N+1}]). ``W`` is workspace of shape (14, N + 2); on return its rows hold
    cos α_j, sin α_j and the angle rates α̇_j (read by the plant's right-hand side).
    """
    n = int(k[2])
    n1 = n + 1
    omu = 3
    osx = omu + n1
    osy = osx + n1
    oka = osy + n1
    oI = oka + n1
    od = oI + n1
    nu = 2 if passive else n + 2
    v = x[uo]
    w1 = x[uo + 1]
    for j in range(n1):
        alpha = x[2 + j]  # one load: cos and sin of one value become one sincos call
        ca = math.cos(alpha)
        sa = math.sin(alpha)
        W[_CA, j] = ca
        W[_SA, j] = sa
        sxj = k[osx + j]
        syj = k[osy + j]
        W[_OX, j] = -sxj * sa - syj * ca  # O_j = Σ m J[:, α_j] over group j (_jacobians)
        W[_OY, j] = sxj * ca - syj * sa
        if j >= 1:  # h_j: the column of α_j of every body behind cart j's axle (−d_j along)
            dj = k[od + j - 1]
            W[_HX, j] = dj * sa
            W[_HY, j] = -dj * ca
    cp = W[_CA, 0]
    sp = W[_SA, 0]
    # angle rates α̇ = (S u)[2:] and (Ṡ u)[2:] (the active train: S[2:, 1:] = I, Ṡ[2:] = 0)
    W[_AD, 0] = w1
    W[_SDA, 0] = 0.0
    if passive:  # g, ġ by the recursion over the carts (PassiveTrainVehicle._rates)
        nuv = 1.0
        nuv_dot = 0.0
        heading_rate = w1
        for i in range(n):
            psi = x[2 + i] - x[3 + i]
            s = math.sin(psi)
            c = math.cos(psi)
            di = k[od + i]
            gi = nuv * s / di
            rate = v * gi
            psi_dot = heading_rate - rate
            gdi = (nuv_dot * s + nuv * c * psi_dot) / di
            nuv_dot = nuv_dot * c - nuv * s * psi_dot
            nuv = nuv * c
            heading_rate = rate
            W[_G, 1 + i] = gi
            W[_GD, 1 + i] = gdi
            W[_AD, 1 + i] = rate
            W[_SDA, 1 + i] = gdi * v
    else:
        for j in range(1, n1):
            W[_AD, j] = x[uo + 1 + j]
            W[_SDA, j] = 0.0
    # shared acceleration of group i, α_i = (Ṡ u)[0:2] + Σ_{1≤j<i} (ṡ_j h_j + α̇_j² R90 h_j), and
    # β_i = μ_i α_i + ṡ_i O_i + α̇_i² R90 O_i (R90 (x, y) = (−y, x)): Σ m a_k over the group
    axs = -sp * w1 * v
    ays = cp * w1 * v
    for i in range(n1):
        W[_AX, i] = axs
        W[_AY, i] = ays
        mu = k[omu + i]
        ad2 = W[_AD, i] * W[_AD, i]
        W[_BX, i] = mu * axs + W[_SDA, i] * W[_OX, i] - ad2 * W[_OY, i]
        W[_BY, i] = mu * ays + W[_SDA, i] * W[_OY, i] + ad2 * W[_OX, i]
        if i >= 1:
            axs += W[_SDA, i] * W[_HX, i] - ad2 * W[_HY, i]
            ays += W[_SDA, i] * W[_HY, i] + ad2 * W[_HX, i]
    for i in range(nu):
        cu[i] = 0.0
        for j in range(nu):
            Mb[i, j] = 0.0
    if passive:
        # J S of a body of group i: column 0 = p_i + g_i o, p_i = e + Σ_{1≤j<i} g_j h_j;
        # column 1 = o for the tractor's bodies (φ̇ = w1), 0 for the carts'
        px = cp
        py = sp
        Mb[0, 0] = k[omu] * (cp * cp + sp * sp)
        Mb[0, 1] = cp * W[_OX, 0] + sp * W[_OY, 0]
        Mb[1, 1] = k[oka] + k[oI]
        cu[0] = cp * W[_BX, 0] + sp * W[_BY, 0]
        cu[1] = W[_OX, 0] * W[_AX, 0] + W[_OY, 0] * W[_AY, 0]
        for i in range(1, n1):
            gi = W[_G, i]
            po = px * W[_OX, i] + py * W[_OY, i]
            Mb[0, 0] += (k[omu + i] * (px * px + py * py) + 2.0 * gi * po
                         + (k[oka + i] + k[oI + i]) * gi * gi)
            cu[0] += (px * W[_BX, i] + py * W[_BY, i]
                      + gi * (W[_OX, i] * W[_AX, i] + W[_OY, i] * W[_AY, i]
                              + W[_SDA, i] * k[oka + i])
                      + k[oI + i] * gi * W[_SDA, i])
            px += gi * W[_HX, i]
            py += gi * W[_HY, i]
        Mb[1, 0] = Mb[0, 1]
        return
    # the active train: J S of a body of group i has column 0 = e, 1 + j = h_j (1 ≤ j < i) and
    # 1 + i = its own o; μ̄_j = Σ_{i>j} μ_i, the mass behind cart j's axle
    mu_tot = 0.0
    for i in range(n1):
        mu_tot += k[omu + i]
    Mb[0, 0] = mu_tot * (cp * cp + sp * sp)
    Mb[0, 1] = cp * W[_OX, 0] + sp * W[_OY, 0]
    Mb[1, 1] = k[oka] + k[oI]
    bx = 0.0  # Σ_{i>j} β_i, j from the last cart forwards
    by = 0.0
    mu_behind = 0.0
    for j in range(n, 0, -1):
        hx = W[_HX, j]
        hy = W[_HY, j]
        cj = 1 + j
        Mb[0, cj] = mu_behind * (cp * hx + sp * hy) + cp * W[_OX, j] + sp * W[_OY, j]
        Mb[cj, cj] = mu_behind * (hx * hx + hy * hy) + k[oka + j] + k[oI + j]
        cu[cj] = hx * bx + hy * by + W[_OX, j] * W[_AX, j] + W[_OY, j] * W[_AY, j]
        bx += W[_BX, j]
        by += W[_BY, j]
        mu_behind += k[omu + j]
    cu[0] = cp * (bx + W[_BX, 0]) + sp * (by + W[_BY, 0])
    cu[1] = W[_OX, 0] * W[_AX, 0] + W[_OY, 0] * W[_AY, 0]
    for l in range(2, n1):  # columns l > j ≥ 1: μ̄_l h_j·h_l + h_j·O_l
        mu_l = 0.0
        for i in range(l + 1, n1):
            mu_l += k[omu + i]
        for j in range(1, l):
            Mb[1 + j, 1 + l] = (mu_l * (W[_HX, j] * W[_HX, l] + W[_HY, j] * W[_HY, l])
                                + W[_HX, j] * W[_OX, l] + W[_HY, j] * W[_OY, l])
    for i in range(nu):
        for j in range(i + 1, nu):
            Mb[j, i] = Mb[i, j]


@njit(cache=True, inline="always", error_model="numpy")
def _solve_spd(A, b, x, xo, n):
    """x[xo:xo + n] = A⁻¹ b for symmetric positive definite A (n × n), by Cholesky; A is
    overwritten."""
    for j in range(n):
        s = A[j, j]
        for p in range(j):
            s -= A[j, p] * A[j, p]
        ljj = math.sqrt(s)
        A[j, j] = ljj
        for i in range(j + 1, n):
            s = A[i, j]
            for p in range(j):
                s -= A[i, p] * A[j, p]
            A[i, j] = s / ljj
    for i in range(n):
        s = b[i]
        for p in range(i):
            s -= A[i, p] * x[xo + p]
        x[xo + i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = x[xo + i]
        for p in range(i + 1, n):
            s -= A[p, i] * x[xo + p]
        x[xo + i] = s / A[i, i]


@njit(cache=True, inline="always", error_model="numpy")
def _rhs(passive, k, Nbar, x, nq, tau, td, out, Mb, cu, rhs, W):
    """Plant right-hand side (eqs. 3 and 9): [q̇; u̇] of x = [q; u] into ``out``."""
    nu = x.size - nq
    reduced_terms(passive, k, x, nq, Mb, cu, W)
    v = x[nq]
    out[0] = v * W[_CA, 0]
    out[1] = v * W[_SA, 0]
    for j in range(nq - 2):  # q̇[2:] = α̇, filled by reduced_terms
        out[2 + j] = W[_AD, j]
    for i in range(nu):  # N̄ τ − C̄ u − τd (eq. 9)
        s = -cu[i] - td[i]
        for c in range(tau.size):
            s += Nbar[i, c] * tau[c]
        rhs[i] = s
    _solve_spd(Mb, rhs, out, nq, nu)


@njit(cache=True, error_model="numpy")
def _rk4(passive, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W):
    """One RK4 step of x = [q; u] in place, τ and τd held (as ``model.rk4_step``)."""
    n = x.size
    _rhs(passive, k, Nbar, x, nq, tau, td, k1, Mb, cu, rhs, W)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    _rhs(passive, k, Nbar, tmp, nq, tau, td, k2, Mb, cu, rhs, W)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    _rhs(passive, k, Nbar, tmp, nq, tau, td, k3, Mb, cu, rhs, W)
    for i in range(n):
        tmp[i] = x[i] + h * k3[i]
    _rhs(passive, k, Nbar, tmp, nq, tau, td, k4, Mb, cu, rhs, W)
    for i in range(n):
        x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, inline="always", error_model="numpy")
def _measure(j, x, Q, U, NQ, NU, delay, nq, nu, xm):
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
def run_segment(
    passive, j0, j1, jlast, h, x, ubar, integ, tau_prev,
    kp, Nbar, km, Nbar_inv, gphi, gsig, gk, ucdot_mode, known, cos_min,
    has_lim, tau_lim, has_rate, rate_lim, limits_known, delay, NQ, NU,
    q_ref, cs_ref, u_ref, udot_ref, taud,
    Q, U, UC, UB, TAU, SURF, QE, bound,
):
    """Plant steps j0 … j1−1 of a train (and the final sample if j1 − 1 == jlast) with ū held.

    Per step: measurement (delay, noise), eq. 29, u̇c, the SMC torque (eq. 33) with the
    controller's model (``km``, ``Nbar_inv``), actuator limits, records, then one RK4 step of the
    plant (``kp``, ``Nbar``). The state ``x = [q; u]``, ``integ`` (∫ε) and ``tau_prev`` are
    updated in place; gains ``gphi``, ``gsig``, ``gk`` (φ_i, σ_i, k_i) one per input.

    Returns
    -------
    (status, j) : the status code (``_kernels.OK``, ``NAN``, ``DIVERGED``) and the last recorded
        index.
    """
    n = int(kp[2])
    nq = n + 3
    m = 2 if passive else n + 2
    nx = nq + m
    dplant = kp[3 + 5 * (n + 1)]  # d_1 of the plant (pack)
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    tmp = np.empty(nx)
    Mb = np.empty((m, m))
    cu = np.empty(m)
    rhs = np.empty(m)
    W = np.zeros((_ROWS, n + 2))
    xm = np.empty(nx)
    uc = np.zeros(m)
    ucd = np.zeros(m)
    eps = np.zeros(m)
    s = np.zeros(m)
    a = np.zeros(m)
    F = np.zeros(m)
    tau = np.zeros(m)
    td = np.zeros(m)
    for j in range(j0, j1):
        # --- measurement: delayed, noisy (the true state is recorded in Q, U) -------------
        _measure(j, x, Q, U, NQ, NU, delay, nq, m, xm)
        # --- posture error (eq. 17), true for the record, measured for the controller ----
        cr = cs_ref[j, 0]
        sr = cs_ref[j, 1]
        dx = x[0] - q_ref[j, 0]
        dy = x[1] - q_ref[j, 1]
        QE[j, 0] = cr * dx + sr * dy
        QE[j, 1] = -sr * dx + cr * dy
        for i in range(2, nq):
            QE[j, i] = _wrap(x[i] - q_ref[j, i])
        ephi = _wrap(xm[2] - q_ref[j, 2])
        # --- desired velocities (eq. 29) and their derivative ----------------------------
        ce = math.cos(ephi)
        c = ce
        if abs(c) < cos_min:
            c = math.copysign(cos_min, c)
        uc[0] = (ubar[0] + u_ref[j, 0]) / c
        for i in range(1, m):
            uc[i] = ubar[i] + u_ref[j, i]
        if ucdot_mode == 2:
            for i in range(m):
                ucd[i] = 0.0
        else:
            for i in range(1, m):
                ucd[i] = udot_ref[j, i]
            if ucdot_mode == 1 or abs(ce) < cos_min:
                ucd[0] = udot_ref[j, 0] / (1.0 if ucdot_mode == 1 else c)
            else:
                ucd[0] = (udot_ref[j, 0] * ce + (ubar[0] + u_ref[j, 0]) * math.sin(ephi)
                          * (xm[nq + 1] - u_ref[j, 1])) / (ce * ce)
        # --- the disturbance on the plant: Sᵀ F, F = [τd1 cos φ, τd1 sin φ, τd2, τd3, 0…] --
        cp = math.cos(x[2])
        sp = math.sin(x[2])
        td[0] = cp * (taud[j, 0] * cp) + sp * (taud[j, 0] * sp)
        td[1] = taud[j, 1]
        if passive:  # θ̇1 = v g_1, g_1 = sin(φ − θ1) / d_1
            td[0] += math.sin(x[2] - x[3]) / dplant * taud[j, 2]
        else:
            td[2] = taud[j, 2]
            for i in range(3, m):
                td[i] = 0.0
        # --- SMC (eq. 33) on the measured state with the controller's model ---------------
        for i in range(m):
            eps[i] = uc[i] - xm[nq + i]
            s[i] = eps[i] + gphi[i] * integ[i]
            a[i] = ucd[i] + gphi[i] * eps[i] + gsig[i] * math.tanh(s[i]) + gk[i] * s[i]
        reduced_terms(passive, km, xm, nq, Mb, cu, W)
        for i in range(m):  # M̄ u̇_des + C̄ u (+ τd when known)
            acc = 0.0
            for c2 in range(m):
                acc += Mb[i, c2] * a[c2]
            F[i] = acc + cu[i] + (td[i] if known else 0.0)
        for i in range(m):  # τ = N̄⁻¹ [...]
            acc = 0.0
            for c2 in range(m):
                acc += Nbar_inv[i, c2] * F[c2]
            tau[i] = acc
        # --- actuator limits -----------------------------------------------------------
        saturated = actuate(tau, tau_prev, m, h, has_rate, rate_lim, has_lim, tau_lim)
        if not (limits_known and saturated):
            for i in range(m):
                integ[i] += eps[i] * h
        # --- records -------------------------------------------------------------------
        for i in range(nq):
            Q[j, i] = x[i]
        for i in range(m):
            U[j, i] = x[nq + i]
            UC[j, i] = uc[i]
            UB[j, i] = ubar[i]
            TAU[j, i] = tau[i]
            SURF[j, i] = s[i]
        if j == jlast:
            return OK, j
        # --- plant ---------------------------------------------------------------------
        _rk4(passive, kp, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W)
        for i in range(nx):
            if not math.isfinite(x[i]):
                return NAN, j
        if math.hypot(x[0] - q_ref[j + 1, 0], x[1] - q_ref[j + 1, 1]) > bound:
            return DIVERGED, j
    return OK, j1 - 1


@njit(cache=True, error_model="numpy")
def mpc_build(vr, w1r, qe, ubar_prev, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax, H, f, bl, bu,
              G, E):
    """The QP of eq. 27 (hard ū bounds, no hitch limit) for an error state of any size n ≥ 3
    (m = n − 1 inputs), in place: ``H`` (Nc m + 1 square), ``f``, ``bl``, ``bu`` (Nc m);
    ``G`` (Np, n, m) and ``E`` (Np, n) are workspace.

    The structured build of :func:`trailersim._kernels.mpc_build` (which covers n ≤ 4),
    generalised to every heading of a train: with M_l = A_k^l B_k, the Markov blocks are
    G_i = Σ_{l≤i} M_l and the free response A_k^(i+1) qe + G_i ū(t−1) (eqs. 22-24). A_k mixes
    only (ex, ey, eφ) into (ex, ey) and every angle error integrates its own input (eqs. 19-20:
    B[r, r − 1] = 1, r ≥ 2), so G_i is zero but for rows 0-1 in columns 0-1 and the integrator
    entries G_i[r, r − 1]; each block of H = 2 (Θᵀ Q Θ + R) is then a 2 × 2 block and a diagonal.
    """
    a01 = w1r * T  # A_k = I + A T (eq. 20)
    a10 = -w1r * T
    a12 = vr * T
    # columns 0-1 of M_l (rows 0-1); M_l[2, 1] and the integrator entries M_l[r, r − 1] stay T
    M00 = T
    M10 = 0.0
    M01 = 0.0
    M11 = 0.0
    for i in range(Np):
        for r in range(n):
            for c in range(m):
                G[i, r, c] = 0.0
    p = np.empty(n)
    for r in range(n):
        p[r] = qe[r]
    for i in range(Np):
        p0 = p[0] + a01 * p[1]  # p <- A_k p  (A_k^(i+1) qe)
        p1 = p[1] + a10 * p[0] + a12 * p[2]
        p[0] = p0
        p[1] = p1
        prev = i - 1 if i > 0 else 0
        keep = 1.0 if i > 0 else 0.0
        G[i, 0, 0] = M00 + keep * G[prev, 0, 0]
        G[i, 1, 0] = M10 + keep * G[prev, 1, 0]
        G[i, 0, 1] = M01 + keep * G[prev, 0, 1]
        G[i, 1, 1] = M11 + keep * G[prev, 1, 1]
        for r in range(2, n):
            G[i, r, r - 1] = T + keep * G[prev, r, r - 1]
        E[i, 0] = p[0] + G[i, 0, 0] * ubar_prev[0] + G[i, 0, 1] * ubar_prev[1]
        E[i, 1] = p[1] + G[i, 1, 0] * ubar_prev[0] + G[i, 1, 1] * ubar_prev[1]
        for r in range(2, n):
            E[i, r] = p[r] + G[i, r, r - 1] * ubar_prev[r - 1]
        m0 = M00 + a01 * M10  # M <- A_k M
        m1 = M10 + a10 * M00
        M00 = m0
        M10 = m1
        m0 = M01 + a01 * M11
        m1 = M11 + a10 * M01 + a12 * T
        M01 = m0
        M11 = m1
    nz = Nc * m
    for i in range(nz + 1):
        for c in range(nz + 1):
            H[i, c] = 0.0
    # blocks (a, b), a <= b: S_δ(L) = Σ_{k<L} G_(k+δ)ᵀ Q G_k, block (b − δ, b) at L = Np − b
    sd = np.empty(m)
    for dl in range(Nc):
        s00 = 0.0
        s01 = 0.0
        s10 = 0.0
        s11 = 0.0
        for c in range(m):
            sd[c] = 0.0
        for kk in range(Np - dl):
            kd = kk + dl
            w00 = G[kd, 0, 0] * Qd[0]
            w10 = G[kd, 1, 0] * Qd[1]
            w01 = G[kd, 0, 1] * Qd[0]
            w11 = G[kd, 1, 1] * Qd[1]
            s00 += w00 * G[kk, 0, 0] + w10 * G[kk, 1, 0]
            s01 += w00 * G[kk, 0, 1] + w10 * G[kk, 1, 1]
            s10 += w01 * G[kk, 0, 0] + w11 * G[kk, 1, 0]
            s11 += w01 * G[kk, 0, 1] + w11 * G[kk, 1, 1] + G[kd, 2, 1] * Qd[2] * G[kk, 2, 1]
            for c in range(2, m):
                sd[c] += G[kd, c + 1, c] * Qd[c + 1] * G[kk, c + 1, c]
            b = Np - (kk + 1)
            if b < Nc and b >= dl:
                ra = (b - dl) * m
                rb = b * m
                H[ra, rb] = 2.0 * s00
                H[ra, rb + 1] = 2.0 * (s01 if dl > 0 else s10)
                H[ra + 1, rb] = 2.0 * s10
                H[ra + 1, rb + 1] = 2.0 * s11
                for c in range(2, m):
                    H[ra + c, rb + c] = 2.0 * sd[c]
                for c1 in range(m):  # the symmetric block (b, a)
                    for c2 in range(m):
                        H[rb + c2, ra + c1] = H[ra + c1, rb + c2]
    for a in range(Nc):  # g = 2 Θᵀ Q e
        for c1 in range(m):
            acc = 0.0
            for i in range(a, Np):
                ia = i - a
                if c1 < 2:
                    acc += G[ia, 0, c1] * Qd[0] * E[i, 0]
                    acc += G[ia, 1, c1] * Qd[1] * E[i, 1]
                if c1 >= 1:
                    acc += G[ia, c1 + 1, c1] * Qd[c1 + 1] * E[i, c1 + 1]
            f[a * m + c1] = 2.0 * acc
    for i in range(nz):
        H[i, i] += 2.0 * Rd[i % m]
    H[nz, nz] = 2.0 * rho
    f[nz] = 0.0
    for kk in range(Nc):
        for i in range(m):
            bl[kk * m + i] = umin[i] - ubar_prev[i]
            bu[kk * m + i] = umax[i] - ubar_prev[i]


@njit(cache=True, error_model="numpy")
def mpc_prepare(j, x, Q, U, NQ, NU, delay, q_ref, u_ref, ubar, Np, Nc, T, Qd, Rd, rho,
                umin, umax, H, f, bl, bu, G, E):
    """Measure at sample j, form the posture error (eq. 17) and build the MPC's QP (eq. 27) for a
    train: the error state [ex, ey, eφ, eθ1 … eθN] of the active train, [ex, ey, eφ] of the
    passive one (n = n_u + 1, the sizes read from the records ``Q``, ``U``)."""
    nq = Q.shape[1]
    m = U.shape[1]
    n = m + 1
    xm = np.empty(nq + m)
    _measure(j, x, Q, U, NQ, NU, delay, nq, m, xm)
    cr = math.cos(q_ref[j, 2])
    sr = math.sin(q_ref[j, 2])
    dx = xm[0] - q_ref[j, 0]
    dy = xm[1] - q_ref[j, 1]
    qe = np.empty(n)
    qe[0] = cr * dx + sr * dy
    qe[1] = -sr * dx + cr * dy
    for i in range(2, n):
        qe[i] = _wrap(xm[i] - q_ref[j, i])
    mpc_build(u_ref[j, 0], u_ref[j, 1], qe, ubar, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax,
              H, f, bl, bu, G, E)
