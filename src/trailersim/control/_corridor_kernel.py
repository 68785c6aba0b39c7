"""The corridor MPC's step in one compiled call (numba): the same equations and the same
screened solve as :meth:`CorridorQP.step <trailersim.control.corridor.CorridorQP.step>` (its
NumPy form, the readable reference; tests/test_corridor.py holds the two equal), without NumPy's
and the dispatcher's per-call overhead.

:func:`corridor_step` builds the paper's QP (:func:`~trailersim.control._mpc_kernels.mpc_build`)
into the corridor QP's arrays, finds the corridor's candidate rows
(:func:`corridor_rows`), solves through DAQP's C entry
(:func:`~trailersim.control._daqp_native.quadprog_rows`) with the rows that bind — the
screening of docs/corridors.md §2: the QP without them first, then with every row the solution
violates, the whole QP after ``rounds_max`` such solves or a failed one — and applies the
move or the fallback (:func:`~trailersim.control._mpc_kernels.mpc_solve`'s).

The constant data travel packed in a few arrays (each array argument costs the dispatcher about
0.15 µs): :func:`pack_constants`, :func:`edge_table`, :func:`disc_table`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from trailersim.control._daqp_native import RES_FLAG, RES_ITER, quadprog_rows
from trailersim.control._mpc_kernels import FALLBACK_NONE, FORCED_FAILURE, mpc_build, mpc_solve

__all__ = ["corridor_rows", "corridor_step", "screen", "pack_constants", "edge_table",
           "disc_table"]

# the scalars at the head of pack_constants' vector
_T, _RHO, _D, _MARGIN, _ACTIVATION = range(5)
_HEAD = 5


def pack_constants(T, rho, d, margin, activation, Qd, Rd, umin, umax, dlo, dhi) -> np.ndarray:
    """``[T, ρ, d, margin, activation, Qd (n), Rd (m), ū_min, ū_max, Δū_min, Δū_max (m each)]``:
    the MPC's sample, slack weight, weights and bounds, the hitch length and the corridor's
    distances, in one vector for :func:`corridor_step`."""
    return np.concatenate([[T, rho, d, margin, activation], Qd, Rd, umin, umax, dlo, dhi]
                          ).astype(np.float64)


def edge_table(a, b, nrm) -> np.ndarray:
    """The obstacle edges as rows ``[ax, ay, ex, ey, |e|², nx, ny]`` (E, 7): the start point,
    ``e = b − a``, its squared length and the outward unit normal (:func:`site_edges`)."""
    e = b - a
    return np.ascontiguousarray(np.column_stack([a, e, np.einsum("ij,ij->i", e, e), nrm]))


def disc_table(lc, is_trailer, radii) -> np.ndarray:
    """The body discs as rows ``[cx, cy, on the trailer (0/1), r]`` (D, 4)."""
    return np.ascontiguousarray(np.column_stack([lc, is_trailer.astype(float), radii]))


@njit(cache=True, error_model="numpy")
def corridor_rows(Gm, Efree, du0, qr, discs, edges, oid, d, margin, activation, Theta3, G, lo):
    """The candidate corridor rows ``G ΔU + εc ≥ lo`` (the equations of
    :meth:`CorridorQP.corridor_rows`): fill the first R rows of ``G`` (Rmax, Nc m) and ``lo``
    (Rmax,); return ``(R, gap)``.

    ``Gm`` (Np, 4, m) the Markov blocks of the compiled build (Θ's block (i, j) is
    ``Gm[i − j]`` for j ≤ i, eq. 24), ``Efree`` (Np, 4) the free response Ψ ξ, ``du0`` (Nc m)
    the nominal moves: the nominal errors are ``qe0 = Ψ ξ + Θ ΔU⁰``; ``qr`` (Np, 4) reference,
    ``discs`` (:func:`disc_table`), ``edges`` (:func:`edge_table`), ``oid`` the obstacle of each
    edge (0, 1, … in order), ``d`` the hitch length; ``Theta3`` (Np, 4, Nc m) workspace. ``gap``
    is the smallest linearised clearance of a constrained disc (NaN when none).
    """
    Np, D, E, m = Gm.shape[0], discs.shape[0], edges.shape[0], Gm.shape[2]
    ncm = du0.shape[0]
    Nc = ncm // m
    # Θ_i (4, Nc m) of every step, and qe0 = Ψ ξ + Θ ΔU⁰
    qe0 = np.empty((Np, 4))
    for i in range(Np):
        for r in range(4):
            for z in range(ncm):
                Theta3[i, r, z] = 0.0
        for j in range(min(i + 1, Nc)):
            for r in range(4):
                for c in range(m):
                    Theta3[i, r, j * m + c] = Gm[i - j, r, c]
        for r in range(4):
            acc = Efree[i, r]
            for z in range(ncm):
                acc += Theta3[i, r, z] * du0[z]
            qe0[i, r] = acc
    rmax = G.shape[0]
    R = 0
    best = np.inf
    n_obstacles = oid[E - 1] + 1 if E > 0 else 0
    inside_obs = np.zeros(n_obstacles, dtype=np.bool_)
    nJ = np.empty(4)
    for i in range(Np):
        cr, sr = math.cos(qr[i, 2]), math.sin(qr[i, 2])
        px = qr[i, 0] + cr * qe0[i, 0] - sr * qe0[i, 1]
        py = qr[i, 1] + sr * qe0[i, 0] + cr * qe0[i, 1]
        for k in range(D):
            trailer = discs[k, 2] != 0.0
            ang = qr[i, 3] + qe0[i, 3] if trailer else qr[i, 2] + qe0[i, 2]
            c, s = math.cos(ang), math.sin(ang)
            lx, ly = discs[k, 0], discs[k, 1]
            x = px + c * lx - s * ly
            y = py + s * lx + c * ly
            dx, dy = -s * lx - c * ly, c * lx - s * ly
            if trailer:
                x -= d * c
                y -= d * s
                dx += d * s
                dy -= d * c
            r = discs[k, 3]
            # inside an obstacle? (ray casting over each ring)
            for o in range(n_obstacles):
                inside_obs[o] = False
            for j in range(E):
                ax, ay = edges[j, 0], edges[j, 1]
                bx, by = ax + edges[j, 2], ay + edges[j, 3]
                if (ay > y) != (by > y):
                    xc = ax + (y - ay) * (bx - ax) / (by - ay)
                    if x < xc:
                        inside_obs[oid[j]] = not inside_obs[oid[j]]
            inside = False
            for o in range(n_obstacles):
                if inside_obs[o]:
                    inside = True
            jbest, dbest = -1, np.inf
            for j in range(E):
                ex, ey = edges[j, 2], edges[j, 3]
                rx, ry = x - edges[j, 0], y - edges[j, 1]
                t = (rx * ex + ry * ey) / edges[j, 4]
                t = min(max(t, 0.0), 1.0)
                vx, vy = rx - t * ex, ry - t * ey
                dist = math.sqrt(vx * vx + vy * vy)
                if inside:
                    if dist < dbest:
                        jbest, dbest = j, dist
                    continue
                if not (dist < r + margin + activation
                        and rx * edges[j, 5] + ry * edges[j, 6] >= 0.0):
                    continue
                dn = max(dist, 1e-12)
                nx, ny = vx / dn, vy / dn
                gap = dist - r
                if rmax > R:
                    _row(i, nx, ny, dx, dy, trailer, cr, sr, Theta3, du0, margin - gap, G, lo,
                         R, nJ, ncm)
                    R += 1
                best = min(best, gap)
            if inside and jbest >= 0:
                gap = -dbest - r
                if rmax > R:
                    _row(i, edges[jbest, 5], edges[jbest, 6], dx, dy, trailer, cr, sr, Theta3,
                         du0, margin - gap, G, lo, R, nJ, ncm)
                    R += 1
                best = min(best, gap)
    return R, (best if best < np.inf else np.nan)


@njit(cache=True, inline="always", error_model="numpy")
def _row(i, nx, ny, dx, dy, trailer, cr, sr, Theta3, du0, rhs, G, lo, R, nJ, ncm):
    """Row R: ``nᵀ J Θ_i`` and ``rhs + (nᵀ J Θ_i) ΔU⁰``."""
    nJ[0] = nx * cr + ny * sr  # ∂p/∂ex = Γ(φr) [1, 0]
    nJ[1] = -nx * sr + ny * cr  # ∂p/∂ey = Γ(φr) [0, 1]
    h = nx * dx + ny * dy  # ∂p/∂(heading)
    nJ[2] = 0.0 if trailer else h
    nJ[3] = h if trailer else 0.0
    acc = rhs
    for z in range(ncm):
        g = (nJ[0] * Theta3[i, 0, z] + nJ[1] * Theta3[i, 1, z] + nJ[2] * Theta3[i, 2, z]
             + nJ[3] * Theta3[i, 3, z])
        G[R, z] = g
        acc += g * du0[z]
    lo[R] = acc


@njit(cache=True, error_model="numpy")
def screen(G, lo, R, z, slack_at, keep):
    """Mark in ``keep`` every candidate row not kept yet that ``z`` violates
    (``G[i] z[:Nc m] + z[slack_at] < lo[i]``); return how many were added."""
    ncm = G.shape[1]
    added = 0
    for i in range(R):
        if keep[i]:
            continue
        acc = 0.0
        for c in range(ncm):
            acc += G[i, c] * z[c]
        if acc + z[slack_at] < lo[i]:
            keep[i] = True
            added += 1
    return added


@njit(cache=True, error_model="numpy")
def corridor_step(qe, ubar_prev, vr, w1r, qr, force, rounds_max, consts, edges, oid, discs, Gm,
                  E, Theta3, cand, lo, H2, f2, A2, bl2, bu2, qp_ptrs, problem, qp_result, z,
                  sense, ubar, dubar, plan, plan_state):
    """One corridor MPC step: build, rows, screened solve, move (module docstring).

    ``rounds_max`` solves with a subset of the rows at most
    (:data:`~trailersim.control.corridor.SCREEN_ROUNDS`; 0: the whole QP at once, the
    reference the screening is tested against).
    ``consts`` (:func:`pack_constants`), ``edges``/``oid``/``discs`` the site and the bodies;
    ``Gm``, ``E``, ``Theta3`` workspace; ``cand`` (Rmax, Nc m), ``lo`` (Rmax,) the candidate
    rows; ``H2``, ``f2``, ``A2`` (Nc m + Rmax rows), ``bl2``, ``bu2`` the corridor QP in
    ``z = [ΔU; ε; εc]`` (its constant parts filled by the caller: the slack's weights, the
    cumulative-sum rows, the εc column, the bounds of z and of the corridor rows) and
    ``qp_ptrs``…``sense`` its :class:`~trailersim.control._daqp_native.NativeQP`; ``ubar``
    (holding ū(t−1)) gets ū(t), ``dubar`` the move, ``plan``/``plan_state`` the plan kept for
    the fallback (:func:`~trailersim.control._mpc_kernels.mpc_solve`).

    Returns ``(ok, flag, iterations, slack, corridor_slack, rows, solved_rows, gap, fallback)``:
    ``iterations`` DAQP's over every solve of the step, ``rows`` the candidate rows,
    ``solved_rows`` those in the last solve.
    """
    Np, n, m = Gm.shape[0], Gm.shape[1], Gm.shape[2]
    Nc = plan.shape[0]
    ncm = Nc * m
    nzp = ncm + 1  # the paper's z = [ΔU; ε]; εc is z[nzp]
    nz2 = ncm + 2
    o = _HEAD
    Qd = consts[o:o + n]
    o += n
    Rd = consts[o:o + m]
    umin = consts[o + m:o + 2 * m]
    umax = consts[o + 2 * m:o + 3 * m]
    dlo = consts[o + 3 * m:o + 4 * m]
    dhi = consts[o + 4 * m:o + 5 * m]
    mpc_build(vr, w1r, qe, ubar_prev, n, m, Np, Nc, consts[_T], Qd, Rd, consts[_RHO], umin,
              umax, H2[:nzp, :nzp], f2[:nzp], bl2[nz2:nz2 + ncm], bu2[nz2:nz2 + ncm], Gm, E)
    # ΔU⁰: the plan kept (from its first row) shifted by one sample, zero-padded
    du0 = np.zeros(ncm)
    first, left = plan_state[0], plan_state[1]
    for r in range(1, left):
        for i in range(m):
            du0[(r - 1) * m + i] = plan[first + r, i]
    R, gap = corridor_rows(Gm, E, du0, qr, discs, edges, oid, consts[_D], consts[_MARGIN],
                           consts[_ACTIVATION], Theta3, cand, lo)
    if force:  # mpc_solve with force: the fallback move, no solve
        fb = mpc_solve(qp_ptrs, qp_result, z, sense, True, ubar, dubar, plan, plan_state, dlo,
                       dhi, umin, umax)[4]
        return False, FORCED_FAILURE, 0, 0.0, np.nan, R, 0, gap, fb
    keep = np.zeros(R, dtype=np.bool_)
    ri = qp_result.view(np.int32)
    full = rounds_max == 0
    rounds = 0
    iterations = 0
    while True:
        k = 0  # the rows of this solve, in candidate order, after the cumulative ones
        for i in range(R):
            if full or keep[i]:
                for c in range(ncm):
                    A2[ncm + k, c] = cand[i, c]
                bl2[nz2 + ncm + k] = lo[i]
                k += 1
        quadprog_rows(qp_ptrs, problem, sense, nz2 + ncm + k)
        flag = ri[RES_FLAG]
        iterations += ri[RES_ITER]
        if flag == 1 and (full or screen(cand, lo, R, z, nzp, keep) == 0):
            for r in range(Nc):  # the move of eq. 28 and the plan, as mpc_solve keeps them
                for i in range(m):
                    plan[r, i] = z[r * m + i]
            plan_state[0] = 0
            plan_state[1] = Nc
            for i in range(m):
                dubar[i] = z[i]
                ubar[i] = ubar[i] + z[i]
            return True, flag, iterations, z[ncm], z[nzp], R, k, gap, FALLBACK_NONE
        if full:
            break
        rounds += 1
        full = flag != 1 or rounds >= rounds_max
    fb = mpc_solve(qp_ptrs, qp_result, z, sense, True, ubar, dubar, plan, plan_state, dlo, dhi,
                   umin, umax)[4]
    return False, flag, iterations, 0.0, np.nan, R, k, gap, fb
