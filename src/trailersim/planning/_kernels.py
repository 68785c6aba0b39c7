"""The planner's inner loops in compiled form (numba): the distance-field stages of the site
check and the passive trailer's hitch along the primitives. Their NumPy twins are the readable
forms in :mod:`trailersim.planning.collision` and
:func:`~trailersim.planning.primitives.hitch_along`, against which tests/test_planning.py checks
them."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def classify(field, ox, oy, h, origins, angles, centres, radii, edges, n_edges, clear, spacing,
             slack, edges_suffice):
    """Per body b and sample i: 0 clear (by the field), 2 surely within the margin, 1 to be
    checked exactly (``docs/planning.md`` §3).

    ``origins`` (B, n, 2), ``angles`` (B, n): every body's frame; ``centres`` (B, 2), ``radii``
    (B,): its bounding circle; ``edges`` (B, E, 2) with ``n_edges`` (B,) used: points along its
    hull's edges, in its frame."""
    nx, ny = field.shape
    B, n = angles.shape
    out = np.zeros((B, n), dtype=np.int8)
    for b in range(B):
        for i in range(n):
            c, s = math.cos(angles[b, i]), math.sin(angles[b, i])
            px, py = origins[b, i, 0], origins[b, i, 1]
            cx = px + c * centres[b, 0] - s * centres[b, 1]
            cy = py + s * centres[b, 0] + c * centres[b, 1]
            gi = min(max(int(round((cx - ox) / h)), 0), nx - 1)
            gj = min(max(int(round((cy - oy) / h)), 0), ny - 1)
            if field[gi, gj] >= radii[b] + clear:
                continue
            if not edges_suffice:
                out[b, i] = 1
                continue
            low = np.inf
            for k in range(n_edges[b]):
                ex = px + c * edges[b, k, 0] - s * edges[b, k, 1]
                ey = py + s * edges[b, k, 0] + c * edges[b, k, 1]
                gi = min(max(int(round((ex - ox) / h)), 0), nx - 1)
                gj = min(max(int(round((ey - oy) / h)), 0), ny - 1)
                v = field[gi, gj]
                if v < low:
                    low = v
            if low + slack < clear:
                out[b, i] = 2
            elif low < clear + 0.5 * spacing:
                out[b, i] = 1
    return out


@njit(cache=True, error_model="numpy")
def _rate(psi, k, g, d, out):
    nu = 1.0
    prev = g * k
    for j in range(psi.size):
        turn = nu * math.sin(psi[j]) / d[j]
        out[j] = g * (prev - turn)
        prev = turn
        nu *= math.cos(psi[j])


@njit(cache=True, error_model="numpy")
def passive_hitch(kappa, ds, gear, d, beta0):
    """The passive hitch angles along every primitive (rows), RK4 on the samples, shape
    (P, L, N) (``primitives.hitch_along``, its twin)."""
    P, L = kappa.shape
    N = d.size
    out = np.empty((P, L, N))
    f1, f2, f3, f4 = np.empty(N), np.empty(N), np.empty(N), np.empty(N)
    tmp = np.empty(N)
    for p in range(P):
        b = beta0.copy()
        out[p, 0] = b
        g = gear[p]
        for i in range(1, L):
            hh, k0, k1 = ds[p, i], kappa[p, i - 1], kappa[p, i]
            km = 0.5 * (k0 + k1)
            _rate(b, k0, g, d, f1)
            tmp[:] = b + 0.5 * hh * f1
            _rate(tmp, km, g, d, f2)
            tmp[:] = b + 0.5 * hh * f2
            _rate(tmp, km, g, d, f3)
            tmp[:] = b + hh * f3
            _rate(tmp, k1, g, d, f4)
            b = b + hh * (f1 + 2.0 * f2 + 2.0 * f3 + f4) / 6.0
            out[p, i] = b
    return out
