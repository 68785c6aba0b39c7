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
    B, n = angles.shape
    out = np.zeros((B, n), dtype=np.int8)
    for b in range(B):
        for i in range(n):
            out[b, i] = _body_status(field, ox, oy, h, origins[b, i, 0], origins[b, i, 1],
                                     angles[b, i], centres[b], radii[b], edges[b], n_edges[b],
                                     clear, spacing, slack, edges_suffice)
    return out


@njit(cache=True, error_model="numpy")
def _body_status(field, ox, oy, h, px, py, angle, centre, radius, edges, n_edges, clear,
                 spacing, slack, edges_suffice):
    """:func:`classify`'s answer for one body with its frame at ``(px, py)``, heading
    ``angle``: 0 clear by the field at its bounding circle's centre, 2 surely within the margin
    (an edge point's field value plus ``slack`` below ``clear``), 1 to be checked exactly."""
    nx, ny = field.shape
    c, s = math.cos(angle), math.sin(angle)
    cx = px + c * centre[0] - s * centre[1]
    cy = py + s * centre[0] + c * centre[1]
    gi = min(max(int(round((cx - ox) / h)), 0), nx - 1)
    gj = min(max(int(round((cy - oy) / h)), 0), ny - 1)
    if field[gi, gj] >= radius + clear:
        return 0
    if not edges_suffice:
        return 1
    low = np.inf
    for k in range(n_edges):
        ex = px + c * edges[k, 0] - s * edges[k, 1]
        ey = py + s * edges[k, 0] + c * edges[k, 1]
        gi = min(max(int(round((ex - ox) / h)), 0), nx - 1)
        gj = min(max(int(round((ey - oy) / h)), 0), ny - 1)
        v = field[gi, gj]
        if v < low:
            low = v
    if low + slack < clear:
        return 2
    if low < clear + 0.5 * spacing:
        return 1
    return 0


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


@njit(cache=True, error_model="numpy")
def classify_at(field, ox, oy, h, px, py, heading, origins, angles, centres, radii, edges,
                n_edges, clear, spacing, slack, edges_suffice, seg, n_seg, x0, y0, x1, y1):
    """:func:`classify` of a sweep placed at a state: ``origins`` (B, n, 2) and ``angles``
    (B, n), every body's frame in the frame of the state, are turned by ``heading`` and moved
    to ``(px, py)``; a body origin outside the extent ``[x0, x1] × [y0, y1]`` blocks its
    segment too. Returns ``(status (B, n), blocked (n_seg,))``: a segment is blocked by its
    first sample found surely within the margin, after which its other samples are skipped
    (the samples are visited from the last, where a primitive that starts clear is likeliest
    to strike)."""
    B, n = angles.shape
    out = np.zeros((B, n), dtype=np.int8)
    blocked = np.zeros(n_seg, dtype=np.bool_)
    ch, sh = math.cos(heading), math.sin(heading)
    for i in range(n - 1, -1, -1):
        g = seg[i]
        if blocked[g]:
            continue
        for b in range(B):
            rx, ry = origins[b, i, 0], origins[b, i, 1]
            wx = px + ch * rx - sh * ry
            wy = py + sh * rx + ch * ry
            if wx < x0 or wx > x1 or wy < y0 or wy > y1:
                blocked[g] = True
                break
            st = _body_status(field, ox, oy, h, wx, wy, heading + angles[b, i], centres[b],
                              radii[b], edges[b], n_edges[b], clear, spacing, slack,
                              edges_suffice)
            out[b, i] = st
            if st == 2:
                blocked[g] = True
                break
    return out, blocked


@njit(cache=True, error_model="numpy")
def segment_distances(x, y, ax, ay, bx, by):
    """The distance of every point ``(x[i], y[i])`` to the nearest of the segments
    ``(ax[k], ay[k]) – (bx[k], by[k])`` (``collision.point_distances``)."""
    out = np.empty(x.size)
    for i in range(x.size):
        best = np.inf
        for k in range(ax.size):
            abx, aby = bx[k] - ax[k], by[k] - ay[k]
            t = ((x[i] - ax[k]) * abx + (y[i] - ay[k]) * aby) / max(abx * abx + aby * aby,
                                                                    1e-300)
            t = min(max(t, 0.0), 1.0)
            dx, dy = x[i] - (ax[k] + t * abx), y[i] - (ay[k] + t * aby)
            d = dx * dx + dy * dy
            if d < best:
                best = d
        out[i] = math.sqrt(best)
    return out


def warm() -> float:
    """Load (or, with a stale cache, compile) every kernel of this module with the argument
    types the planner passes: a first call in a process pays this once, outside a plan's time
    limit. Returns the time it took [s]."""
    import time

    t0 = time.perf_counter()
    f = np.zeros((2, 2))
    o, a = np.zeros((1, 1, 2)), np.zeros((1, 1))
    c, r, e, ne = np.zeros((1, 2)), np.ones(1), np.zeros((1, 1, 2)), np.ones(1, dtype=np.int64)
    classify(f, 0.0, 0.0, 1.0, o, a, c, r, e, ne, 0.0, 0.01, 0.0, True)
    classify_at(f, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, o, a, c, r, e, ne, 0.0, 0.01, 0.0, True,
                np.zeros(1, dtype=np.int64), 1, -1.0, -1.0, 1.0, 1.0)
    passive_hitch(np.zeros((1, 2)), np.zeros((1, 2)), np.ones(1), np.ones(1), np.zeros(1))
    segment_distances(*(np.zeros(1),) * 2, *(np.zeros(1),) * 3, np.ones(1))
    return time.perf_counter() - t0
