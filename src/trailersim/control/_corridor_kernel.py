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
from trailersim.control._mpc_kernels import (
    FALLBACK_NONE,
    FORCED_FAILURE,
    keep_move,
    mpc_build,
    mpc_solve,
)

__all__ = ["corridor_rows", "corridor_step", "screen", "theta_times", "put_row",
           "pack_constants", "edge_table", "disc_table", "CAND_COLUMNS"]

# the scalars at the head of pack_constants' vector
_T, _RHO, _D, _MARGIN, _ACTIVATION = range(5)
_HEAD = 5


def pack_constants(T, rho, d, margin, activation, Qd, Rd, umin, umax, dlo, dhi) -> np.ndarray:
    """``[T, ρ, d, margin, activation, Qd (n), Rd (m), ū_min, ū_max, Δū_min, Δū_max (m each)]``:
    the MPC's sample, slack weight, weights and bounds, the hitch length and the corridor's
    distances, in one vector for :func:`corridor_step`."""
    return np.concatenate([[T, rho, d, margin, activation], Qd, Rd, umin, umax, dlo, dhi]
                          ).astype(np.float64)


def edge_table(a, b, nrm, oid) -> np.ndarray:
    """The obstacle edges as rows ``[ax, ay, ex, ey, |e|², nx, ny, xmin, xmax, ymin, ymax,
    obstacle]`` (E, 12): the start point, ``e = b − a``, its squared length, the outward unit
    normal, the edge's bounding box and its obstacle's index (:func:`site_edges`)."""
    e = b - a
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return np.ascontiguousarray(np.column_stack([
        a, e, np.einsum("ij,ij->i", e, e), nrm, lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1],
        oid.astype(float)]))


def disc_table(lc, is_trailer, radii) -> np.ndarray:
    """The body discs as rows ``[cx, cy, on the trailer (0/1), r]`` (D, 4)."""
    return np.ascontiguousarray(np.column_stack([lc, is_trailer.astype(float), radii]))


#: Relative allowance of the edges' box test: an edge is skipped only when its box is farther
#: than the activation distance by more than rounding could ever make up.
_BOX_SAFETY = 1.0 + 1e-9


#: Columns of a candidate row in :func:`corridor_rows`' table: its predicted step, ``nᵀ J``
#: (4) and its bound.
CAND_COLUMNS = 6


@njit(cache=True, error_model="numpy")
def corridor_rows(Gm, Efree, du0, qr, discs, edges, d, margin, activation, cand):
    """The candidate corridor rows ``(nᵀ J Θ_i) ΔU + εc ≥ lo`` (the equations of
    :meth:`CorridorQP.corridor_rows`), each as ``[i, nᵀ J (4), lo]`` in the first R rows of
    ``cand`` (Rmax, :data:`CAND_COLUMNS`): the row itself is ``nᵀ J Θ_i`` (:func:`put_row`),
    and ``lo = margin − gap + nᵀ J Θ_i ΔU⁰``. Returns ``(R, gap)``.

    ``Gm`` (Np, 4, 3) the Markov blocks of the compiled build (Θ's block (i, j) is
    ``Gm[i − j]`` for j ≤ i, eq. 24), ``Efree`` (Np, 4) the free response Ψ ξ, ``du0`` (Nc m)
    the nominal moves: the nominal errors are ``qe0 = Ψ ξ + Θ ΔU⁰``; ``qr`` (Np, 4) reference,
    ``discs`` (:func:`disc_table`), ``edges`` (:func:`edge_table`), ``d`` the hitch length.
    ``gap`` is the smallest linearised clearance of a constrained disc (NaN when none). An edge
    is measured only when it faces the disc and its bounding box is within reach.
    """
    Np, D, E = Gm.shape[0], discs.shape[0], edges.shape[0]
    w = np.empty((Np, 4))  # Θ ΔU⁰, per predicted step
    theta_times(Gm, du0, w)
    rmax = cand.shape[0]
    R = 0
    best = np.inf
    n_obstacles = int(edges[E - 1, 11]) + 1 if E > 0 else 0
    inside_obs = np.zeros(n_obstacles, dtype=np.bool_)
    for i in range(Np):
        e0, e1 = Efree[i, 0] + w[i, 0], Efree[i, 1] + w[i, 1]
        cr, sr = math.cos(qr[i, 2]), math.sin(qr[i, 2])
        px = qr[i, 0] + cr * e0 - sr * e1
        py = qr[i, 1] + sr * e0 + cr * e1
        # the headings of the tractor (φ) and of the trailer (θ) at this step
        cp, sp = math.cos(qr[i, 2] + (Efree[i, 2] + w[i, 2])), math.sin(
            qr[i, 2] + (Efree[i, 2] + w[i, 2]))
        ct, st = math.cos(qr[i, 3] + (Efree[i, 3] + w[i, 3])), math.sin(
            qr[i, 3] + (Efree[i, 3] + w[i, 3]))
        for k in range(D):
            trailer = discs[k, 2] != 0.0
            c, s = (ct, st) if trailer else (cp, sp)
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
                        o = int(edges[j, 11])
                        inside_obs[o] = not inside_obs[o]
            inside = False
            for o in range(n_obstacles):
                if inside_obs[o]:
                    inside = True
            if inside:  # out through the nearest edge (its outward normal)
                jbest, dbest = -1, np.inf
                for j in range(E):
                    dist = _distance(edges, j, x, y)
                    if dist < dbest:
                        jbest, dbest = j, dist
                if jbest >= 0:
                    gap = -dbest - r
                    if rmax > R:
                        _candidate(cand, R, i, edges[jbest, 5], edges[jbest, 6], dx, dy, trailer,
                                   cr, sr, w, margin - gap)
                        R += 1
                    best = min(best, gap)
                continue
            reach = r + margin + activation
            box = reach * reach * _BOX_SAFETY
            for j in range(E):
                rx, ry = x - edges[j, 0], y - edges[j, 1]
                if rx * edges[j, 5] + ry * edges[j, 6] < 0.0:
                    continue  # the disc is on the edge's inner side
                gx = max(edges[j, 7] - x, x - edges[j, 8], 0.0)
                gy = max(edges[j, 9] - y, y - edges[j, 10], 0.0)
                if gx * gx + gy * gy > box:
                    continue  # its bounding box, so the edge, is beyond reach
                ex, ey = edges[j, 2], edges[j, 3]
                t = min(max((rx * ex + ry * ey) / edges[j, 4], 0.0), 1.0)
                vx, vy = rx - t * ex, ry - t * ey
                dist = math.sqrt(vx * vx + vy * vy)
                if not dist < reach:
                    continue
                dn = max(dist, 1e-12)  # n: from the edge's nearest point to the centre
                gap = dist - r
                if rmax > R:
                    _candidate(cand, R, i, vx / dn, vy / dn, dx, dy, trailer, cr, sr, w,
                               margin - gap)
                    R += 1
                best = min(best, gap)
    return R, (best if best < np.inf else np.nan)


@njit(cache=True, inline="always", error_model="numpy")
def _distance(edges, j, x, y):
    """Distance from (x, y) to edge j."""
    rx, ry = x - edges[j, 0], y - edges[j, 1]
    ex, ey = edges[j, 2], edges[j, 3]
    t = min(max((rx * ex + ry * ey) / edges[j, 4], 0.0), 1.0)
    vx, vy = rx - t * ex, ry - t * ey
    return math.sqrt(vx * vx + vy * vy)


@njit(cache=True, inline="always", error_model="numpy")
def _candidate(cand, R, i, nx, ny, dx, dy, trailer, cr, sr, w, rhs):
    """Candidate R: step i, ``nᵀ J`` (J the disc's Jacobian: Γ(φr) for [ex, ey], ``(dx, dy)``
    for its body's heading) and ``rhs + nᵀ J Θ_i ΔU⁰``."""
    h = nx * dx + ny * dy  # ∂p/∂(heading)
    n0 = nx * cr + ny * sr  # ∂p/∂ex = Γ(φr) [1, 0]
    n1 = -nx * sr + ny * cr  # ∂p/∂ey = Γ(φr) [0, 1]
    n2 = 0.0 if trailer else h
    n3 = h if trailer else 0.0
    cand[R, 0] = i
    cand[R, 1] = n0
    cand[R, 2] = n1
    cand[R, 3] = n2
    cand[R, 4] = n3
    cand[R, 5] = rhs + (n0 * w[i, 0] + n1 * w[i, 1] + n2 * w[i, 2] + n3 * w[i, 3])


@njit(cache=True, error_model="numpy")
def theta_times(Gm, u, out):
    """``out[i] = Θ_i u`` (4,) for every predicted step i, Θ's block (i, j) being ``Gm[i − j]``
    (j ≤ i, eq. 24) and ``u`` (Nc m) moves."""
    Np, m = Gm.shape[0], Gm.shape[2]
    Nc = u.shape[0] // m
    for i in range(Np):
        for r in range(4):
            acc = 0.0
            for j in range(min(i + 1, Nc)):
                for c in range(m):
                    acc += Gm[i - j, r, c] * u[j * m + c]
            out[i, r] = acc


@njit(cache=True, inline="always", error_model="numpy")
def put_row(cand, R, Gm, row):
    """``row`` (Nc m) = ``nᵀ J Θ_i`` of candidate R.

    Θ_i's block j is ``Gm[i − j]`` (j ≤ i, zero beyond); each ``Gm`` block is zero but for rows
    0–1 in columns 0–1 and the integrator entries ``[2, 1]``, ``[3, 2]`` (eqs. 19–20, the
    structure :func:`~trailersim.control._mpc_kernels.mpc_build` builds on): the products skip
    those exact zeros.
    """
    i = int(cand[R, 0])
    n0, n1, n2, n3 = cand[R, 1], cand[R, 2], cand[R, 3], cand[R, 4]
    for j in range(row.size // 3):
        z = 3 * j
        if j > i:
            row[z] = 0.0
            row[z + 1] = 0.0
            row[z + 2] = 0.0
            continue
        b = i - j
        row[z] = n0 * Gm[b, 0, 0] + n1 * Gm[b, 1, 0]
        row[z + 1] = n0 * Gm[b, 0, 1] + n1 * Gm[b, 1, 1] + n2 * Gm[b, 2, 1]
        row[z + 2] = n3 * Gm[b, 3, 2]


@njit(cache=True, error_model="numpy")
def screen(cand, R, Gm, z, ncm, keep):
    """Mark in ``keep`` every candidate row not kept yet that ``z = [ΔU (ncm); ε; εc]``
    violates (``nᵀ J Θ_i ΔU + εc < lo``); return how many were added."""
    v = np.empty((Gm.shape[0], 4))  # Θ_i ΔU
    theta_times(Gm, z[:ncm], v)
    added = 0
    for k in range(R):
        if keep[k]:
            continue
        i = int(cand[k, 0])
        lhs = (cand[k, 1] * v[i, 0] + cand[k, 2] * v[i, 1] + cand[k, 3] * v[i, 2]
               + cand[k, 4] * v[i, 3])
        if lhs + z[ncm + 1] < cand[k, 5]:
            keep[k] = True
            added += 1
    return added


@njit(cache=True, error_model="numpy")
def corridor_step(qe, ubar_prev, vr, w1r, qr, force, rounds_max, ubar, consts, edges, discs, cand,
                  hf, A2, bounds, qp_ptrs, problem, qp_result, z, sense, dubar, plan, plan_state):
    """One corridor MPC step: build, rows, screened solve, move (module docstring).

    ``rounds_max`` solves with a subset of the rows at most
    (:data:`~trailersim.control.corridor.SCREEN_ROUNDS`; 0: the whole QP at once, the
    reference the screening is tested against); ``ubar`` (holding ū(t−1)) gets ū(t). The
    arguments from ``consts`` on are the same at every step. ``consts`` (:func:`pack_constants`),
    ``edges``/``discs`` the site and the bodies; ``cand`` (Rmax, :data:`CAND_COLUMNS`) the
    candidate rows. The corridor QP in ``z = [ΔU; ε; εc]``: ``hf`` its Hessian over its linear
    term (a last row), ``A2`` (Nc m + Rmax rows), ``bounds`` (2, nz + Nc m + Rmax) the upper
    over the lower bounds (its constant parts filled by the caller: the slack's weights, the
    cumulative-sum rows, the εc column, the bounds of z and of the corridor rows), and
    ``qp_ptrs``…``sense`` its :class:`~trailersim.control._daqp_native.NativeQP` (on views of
    these arrays); ``dubar`` the move, ``plan`` / ``plan_state`` the plan kept for the fallback
    (:func:`~trailersim.control._mpc_kernels.mpc_solve`).

    Returns ``(ok, flag, iterations, slack, corridor_slack, rows, solved_rows, gap, fallback)``:
    ``iterations`` DAQP's over every solve of the step, ``rows`` the candidate rows,
    ``solved_rows`` those in the last solve.
    """
    Np, n, m = qr.shape[0], qe.size, ubar.size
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
    bu2, bl2 = bounds[0], bounds[1]
    Gm, E = np.empty((Np, n, m)), np.empty((Np, n))  # the Markov blocks, the free response
    mpc_build(vr, w1r, qe, ubar_prev, n, m, Np, Nc, consts[_T], Qd, Rd, consts[_RHO], umin,
              umax, hf[:nzp, :nzp], hf[nz2, :nzp], bl2[nz2:nz2 + ncm], bu2[nz2:nz2 + ncm], Gm,
              E)
    # ΔU⁰: the plan kept (from its first row) shifted by one sample, zero-padded
    du0 = np.zeros(ncm)
    first, left = plan_state[0], plan_state[1]
    for r in range(1, left):
        for i in range(m):
            du0[(r - 1) * m + i] = plan[first + r, i]
    R, gap = corridor_rows(Gm, E, du0, qr, discs, edges, consts[_D], consts[_MARGIN],
                           consts[_ACTIVATION], cand)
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
                put_row(cand, i, Gm, A2[ncm + k, :ncm])
                bl2[nz2 + ncm + k] = cand[i, 5]
                k += 1
        quadprog_rows(qp_ptrs, problem, sense, nz2 + ncm + k)
        flag = ri[RES_FLAG]
        iterations += ri[RES_ITER]
        if flag == 1 and (full or screen(cand, R, Gm, z, ncm, keep) == 0):
            keep_move(z, ubar, dubar, plan, plan_state)  # as mpc_solve keeps them
            return True, flag, iterations, z[ncm], z[nzp], R, k, gap, FALLBACK_NONE
        if full:
            break
        rounds += 1
        full = flag != 1 or rounds >= rounds_max
    fb = mpc_solve(qp_ptrs, qp_result, z, sense, True, ubar, dubar, plan, plan_state, dlo, dhi,
                   umin, umax)[4]
    return False, flag, iterations, 0.0, np.nan, R, k, gap, fb
