"""The compiled dynamics of trains (numba), generic in the number of carts N.

The same equations as the readable path — :mod:`trailersim.model.train` (``_jacobians``,
``_M_C``, ``_S_Sdot``, ``_reduced``) and :func:`~trailersim.model.rk4_step` — written as scalar
loops over arrays sized at run time, so one compilation serves every
N ≤ :data:`~trailersim.model.train.MAX_TRAILERS`. Called through the dispatch of
:mod:`trailersim.model.compiled`; tests/test_fast_train.py holds them to the model.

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

__all__ = ["pack", "reduced_terms", "rk4", "ROWS"]

# rows of the workspace W, shape (ROWS, N + 2), of reduced_terms (per angle j): cos α_j, sin α_j,
# α̇_j = (S u)[2 + j], (Ṡ u)[2 + j], g_j and ġ_j (passive), the hitch column h_j, the first moment
# O_j, the shared acceleration α_j and the group sums β_j (module docstring)
_CA, _SA, _AD, _SDA, _G, _GD, _HX, _HY, _OX, _OY, _AX, _AY, _BX, _BY = range(14)
ROWS = 14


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


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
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
        for c in range(Nbar.shape[1]):
            s += Nbar[i, c] * tau[c]
        rhs[i] = s
    _solve_spd(Mb, rhs, out, nq, nu)


@njit(cache=True, error_model="numpy")
def rk4(passive, k, Nbar, x, nq, tau, td, h, k1, k2, k3, k4, tmp, Mb, cu, rhs, W):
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


