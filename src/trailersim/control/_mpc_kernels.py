"""Compiled twins of the MPC's QP build (numba): the same equations as
:meth:`LTVMPC.build_qp <trailersim.control.mpc.LTVMPC.build_qp>` (eqs. 21-27, the
paper's formulation: hard ū bounds, no hitch limit), built in place from the structure of the
error model. :func:`mpc_build` covers the paper's vehicles (error state n ≤ 4),
:func:`mpc_build_train` every heading of a train. tests/_helpers.check_compiled_qp_build holds
both to the NumPy build.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from trailersim.control._daqp_native import RES_FLAG, RES_ITER, quadprog

__all__ = ["mpc_build", "mpc_build_train", "build", "mpc_solve", "mpc_solve_call", "keep_move",
           "FALLBACK_NONE", "FALLBACK_SHIFTED", "FALLBACK_HOLD", "FALLBACKS", "FORCED_FAILURE"]

#: The move taken (:meth:`LTVMPC.fallback_move <trailersim.control.mpc.LTVMPC.fallback_move>`):
#: the QP's, the previous plan shifted by one sample, or ū held.
FALLBACK_NONE, FALLBACK_SHIFTED, FALLBACK_HOLD = 0, 1, 2
#: Their names in the records (``MPCStep.fallback``).
FALLBACKS = ("", "shifted_plan", "hold")
#: The status recorded for a solve treated as failed (``force_failure``).
FORCED_FAILURE = -100


@njit(cache=True, inline="always", error_model="numpy")
def _cumulative_bounds(Nc, m, umin, umax, ubar_prev, bl, bu):
    """The bounds of the cumulative constraint ``umin <= ū(t−1) + Σ Δū <= umax`` (eq. 26)."""
    for kk in range(Nc):
        for i in range(m):
            bl[kk * m + i] = umin[i] - ubar_prev[i]
            bu[kk * m + i] = umax[i] - ubar_prev[i]


@njit(cache=True)
def keep_move(z, ubar, dubar, plan, plan_state):
    """A solved QP's moves ``z`` (their first Nc m entries) kept: the plan (Nc, m) for the
    fallback, from its first row; the move ``dubar`` of eq. 28 and the command ``ubar`` + it."""
    nc, m = plan.shape
    for r in range(nc):
        for i in range(m):
            plan[r, i] = z[r * m + i]
    plan_state[0] = 0
    plan_state[1] = nc
    for i in range(m):
        dubar[i] = z[i]
        ubar[i] = ubar[i] + z[i]


@njit(cache=True, error_model="numpy")
def mpc_solve(qp_ptrs, qp_result, z, sense, force, ubar, dubar, plan, plan_state, dlo, dhi, umin,
              umax):
    """Solve the QP built in place (DAQP's C entry, :mod:`trailersim.control._daqp_native`) and
    apply the first move (eq. 28): ``ubar`` += Δū, in place, as
    :meth:`LTVMPC.step_prepared <trailersim.control.mpc.LTVMPC.step_prepared>` does.

    On DAQP's optimum (exit flag 1) the plan of Nc moves is kept (``plan``, ``plan_state = [first
    row, rows left]``); otherwise (or with ``force``) the fallback: the previous plan shifted by
    one sample, or Δū = 0 when none is left, clipped to the move bounds ``dlo``/``dhi`` and to
    ``umin − ū``/``umax − ū`` (eq. 26). Returns ``(ok, flag, iterations, slack, fallback)``.
    """
    m = ubar.size
    if force:
        flag, iterations = FORCED_FAILURE, 0
    else:
        quadprog(qp_ptrs, sense)
        ri = qp_result.view(np.int32)
        flag, iterations = ri[RES_FLAG], ri[RES_ITER]
        if flag == 1:
            keep_move(z, ubar, dubar, plan, plan_state)
            return True, flag, iterations, z[z.size - 1], FALLBACK_NONE
    if plan_state[1] > 1:
        plan_state[0] += 1
        plan_state[1] -= 1
        fallback = FALLBACK_SHIFTED
        for i in range(m):
            dubar[i] = plan[plan_state[0], i]
    else:
        plan_state[1] = 0
        fallback = FALLBACK_HOLD
        for i in range(m):
            dubar[i] = 0.0
    for i in range(m):
        d = min(max(dubar[i], dlo[i]), dhi[i])
        d = min(max(d, umin[i] - ubar[i]), umax[i] - ubar[i])
        dubar[i] = d
        ubar[i] = ubar[i] + d
    return False, flag, iterations, 0.0, fallback


@njit(cache=True, error_model="numpy")
def mpc_solve_call(qp_ptrs, qp_result, z, sense, force, ubar, dubar, plan, plan_state, dlo, dhi,
                   umin, umax):
    """:func:`mpc_solve` called from Python."""
    return mpc_solve(qp_ptrs, qp_result, z, sense, force, ubar, dubar, plan, plan_state, dlo,
                     dhi, umin, umax)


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
    _cumulative_bounds(Nc, m, umin, umax, ubar_prev, bl, bu)



@njit(cache=True, error_model="numpy")
def mpc_build_train(vr, w1r, qe, ubar_prev, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax, H, f, bl,
                    bu, G, E):
    """The QP of eq. 27 (hard ū bounds, no hitch limit) for an error state of any size n ≥ 3
    (m = n − 1 inputs), in place: ``H`` (Nc m + 1 square), ``f``, ``bl``, ``bu`` (Nc m);
    ``G`` (Np, n, m) and ``E`` (Np, n) are workspace.

    The structured build of :func:`mpc_build` (which covers n ≤ 4),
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
    _cumulative_bounds(Nc, m, umin, umax, ubar_prev, bl, bu)


@njit(cache=True, error_model="numpy")
def build(train, vr, w1r, qe, ubar_prev, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax, H, f, bl, bu,
          G, E):
    """:func:`mpc_build` (the paper's vehicles: ``train`` None) or :func:`mpc_build_train`; a
    caller compiled for one type of ``train`` compiles only its build."""
    if train is None:
        mpc_build(vr, w1r, qe, ubar_prev, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax, H, f, bl, bu,
                  G, E)
    else:
        mpc_build_train(vr, w1r, qe, ubar_prev, n, m, Np, Nc, T, Qd, Rd, rho, umin, umax, H, f,
                        bl, bu, G, E)
