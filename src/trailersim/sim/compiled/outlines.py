"""The collision screen's geometry in compiled form: every outline placed at a block of
configurations and the box bounding each over the block, in one call. The readable twin is
:meth:`trailersim.sim.collision.CollisionCheck._corners` and ``_block_boxes`` (NumPy, the
arithmetic of :meth:`~trailersim.geometry.VehicleLayout.place`), against which
tests/test_collision_screen.py checks it."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["place_block"]


@njit(cache=True)
def place_block(q, d, local, body, corners, boxes):
    """Fill ``corners`` (S, K, 4, 2) with outline k's corners (``local[k]`` in the frame of body
    ``body[k]``: 0 the tractor at P with heading φ, i ≥ 1 cart i at
    K_i = K_{i−1} − d_i [cos θ_i, sin θ_i], K_0 = P, with heading θ_i) at each configuration of
    ``q`` (S, 3 + N), and ``boxes`` (K, 4, 2) with the rectangle bounding outline k's corners over
    the block in the frame of its first edge at the first sample."""
    S, K = q.shape[0], local.shape[0]
    N = q.shape[1] - 3
    ox = np.empty(N + 1)
    oy = np.empty(N + 1)
    ca = np.empty(N + 1)
    sa = np.empty(N + 1)
    for j in range(S):
        ox[0], oy[0] = q[j, 0], q[j, 1]
        ca[0], sa[0] = math.cos(q[j, 2]), math.sin(q[j, 2])
        sx = sy = 0.0  # the hitch steps summed first, then taken from P (as the layout does)
        for i in range(N):
            c, s = math.cos(q[j, 3 + i]), math.sin(q[j, 3 + i])
            sx += d[i] * c
            sy += d[i] * s
            ox[i + 1], oy[i + 1], ca[i + 1], sa[i + 1] = q[j, 0] - sx, q[j, 1] - sy, c, s
        for k in range(K):
            b = body[k]
            for v in range(4):
                lx, ly = local[k, v, 0], local[k, v, 1]
                corners[j, k, v, 0] = ox[b] + ca[b] * lx - sa[b] * ly
                corners[j, k, v, 1] = oy[b] + sa[b] * lx + ca[b] * ly
    for k in range(K):
        ex = corners[0, k, 1, 0] - corners[0, k, 0, 0]
        ey = corners[0, k, 1, 1] - corners[0, k, 0, 1]
        r = max(math.hypot(ex, ey), 1e-12)
        ex, ey = ex / r, ey / r
        nx, ny = -ey, ex
        a0 = a1 = corners[0, k, 0, 0] * ex + corners[0, k, 0, 1] * ey
        b0 = b1 = corners[0, k, 0, 0] * nx + corners[0, k, 0, 1] * ny
        for j in range(S):
            for v in range(4):
                x, y = corners[j, k, v, 0], corners[j, k, v, 1]
                a = x * ex + y * ey
                bb = x * nx + y * ny
                a0, a1 = min(a0, a), max(a1, a)
                b0, b1 = min(b0, bb), max(b1, bb)
        boxes[k, 0, 0], boxes[k, 0, 1] = a0 * ex + b0 * nx, a0 * ey + b0 * ny
        boxes[k, 1, 0], boxes[k, 1, 1] = a1 * ex + b0 * nx, a1 * ey + b0 * ny
        boxes[k, 2, 0], boxes[k, 2, 1] = a1 * ex + b1 * nx, a1 * ey + b1 * ny
        boxes[k, 3, 0], boxes[k, 3, 1] = a0 * ex + b1 * nx, a0 * ey + b1 * ny
