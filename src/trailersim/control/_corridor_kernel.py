"""The corridor rows of :mod:`trailersim.control.corridor` in one compiled call (numba): the same
equations as :meth:`CorridorQP.corridor_rows` (its NumPy form, the readable reference; tested
equal to 1e-12 in tests/test_corridor.py), without NumPy's per-call overhead."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["corridor_rows_kernel"]


@njit(cache=True, error_model="numpy")
def corridor_rows_kernel(Gm, Efree, du0, qr, lc, is_trailer, radii, d, a, e, ee, nrm, oid,
                         n_obstacles, margin, activation, G, lo):
    """Fill the first R rows of ``G`` (Rmax, Nc m) and ``lo`` (Rmax,); return ``(R, gap)``.

    ``Gm`` (Np, 4, m) the Markov blocks of the compiled build (Θ's block (i, j) is
    ``Gm[i − j]`` for j ≤ i, eq. 24), ``Efree`` (Np, 4) the free response Ψ ξ, ``du0`` (Nc m)
    the nominal moves: the nominal errors are ``qe0 = Ψ ξ + Θ ΔU⁰``; ``qr`` (Np, 4) reference,
    ``lc`` (D, 2) disc centres in their body's frame, ``is_trailer`` (D,), ``radii`` (D,),
    ``d`` hitch length; edges ``a``, ``e = b − a``, ``ee = |e|²``, outward normals ``nrm``,
    obstacle of each edge ``oid``. ``gap`` is the smallest linearised clearance of a constrained
    disc (NaN when none).
    """
    Np, D, E, m = Gm.shape[0], lc.shape[0], a.shape[0], Gm.shape[2]
    ncm = du0.shape[0]
    Nc = ncm // m
    # Θ_i (4, Nc m) of every step, and qe0 = Ψ ξ + Θ ΔU⁰
    Theta3 = np.zeros((Np, 4, ncm))
    qe0 = np.empty((Np, 4))
    for i in range(Np):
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
    inside_obs = np.zeros(n_obstacles, dtype=np.bool_)
    nJ = np.empty(4)
    for i in range(Np):
        cr, sr = math.cos(qr[i, 2]), math.sin(qr[i, 2])
        px = qr[i, 0] + cr * qe0[i, 0] - sr * qe0[i, 1]
        py = qr[i, 1] + sr * qe0[i, 0] + cr * qe0[i, 1]
        for k in range(D):
            trailer = is_trailer[k]
            ang = qr[i, 3] + qe0[i, 3] if trailer else qr[i, 2] + qe0[i, 2]
            c, s = math.cos(ang), math.sin(ang)
            lx, ly = lc[k, 0], lc[k, 1]
            x = px + c * lx - s * ly
            y = py + s * lx + c * ly
            dx, dy = -s * lx - c * ly, c * lx - s * ly
            if trailer:
                x -= d * c
                y -= d * s
                dx += d * s
                dy -= d * c
            r = radii[k]
            # inside an obstacle? (ray casting over each ring)
            for o in range(n_obstacles):
                inside_obs[o] = False
            for j in range(E):
                ax, ay = a[j, 0], a[j, 1]
                bx, by = ax + e[j, 0], ay + e[j, 1]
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
                rx, ry = x - a[j, 0], y - a[j, 1]
                t = (rx * e[j, 0] + ry * e[j, 1]) / ee[j]
                t = min(max(t, 0.0), 1.0)
                vx, vy = rx - t * e[j, 0], ry - t * e[j, 1]
                dist = math.sqrt(vx * vx + vy * vy)
                if inside:
                    if dist < dbest:
                        jbest, dbest = j, dist
                    continue
                if not (dist < r + margin + activation
                        and rx * nrm[j, 0] + ry * nrm[j, 1] >= 0.0):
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
                    _row(i, nrm[jbest, 0], nrm[jbest, 1], dx, dy, trailer, cr, sr, Theta3, du0,
                         margin - gap, G, lo, R, nJ, ncm)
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
