"""The search's obstacle-aware heuristic: the distance P must travel to the goal through the free
space, by Dijkstra's algorithm on a grid (``scipy.sparse.csgraph.dijkstra``).

A cell is blocked when its centre lies closer to the site than ``reach``, the radius of the
largest disc about P inside the tractor's body plus the margin, less the cell's half diagonal:
P can be nowhere in a blocked cell. The grid distance (8-connected, steps of h and h √2) between
free cells is then the length of a polyline P could follow, a lower bound of its path up to the
grid's own error (at most h √2 at either end). A start whose cell cannot reach the goal's is
enclosed: the search reports ``no_path`` without expanding a node.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GridHeuristic"]


class GridHeuristic:
    """Cost-to-go of P from every cell of a grid over ``extent``.

    Parameters
    ----------
    site : Site or None
    extent : tuple (xmin, ymin, xmax, ymax)
        The region P stays in [m].
    goal : array_like, shape (2,)
        The goal position of P [m].
    reach : float
        Clearance P itself needs from the site [m] (see the module's text).
    resolution : float
        The cell [m].
    """

    def __init__(self, site, extent, goal, reach: float, resolution: float = 0.05) -> None:
        import shapely
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra

        x0, y0, x1, y1 = extent
        h = float(resolution)
        nx = max(int(math.ceil((x1 - x0) / h)), 1) + 1
        ny = max(int(math.ceil((y1 - y0) / h)), 1) + 1
        self.h, self.origin, self.shape = h, np.array([x0, y0], dtype=float), (nx, ny)
        gx, gy = x0 + h * np.arange(nx), y0 + h * np.arange(ny)
        X, Y = np.meshgrid(gx, gy, indexing="ij")
        blocked = np.zeros((nx, ny), dtype=bool)
        if site is not None and site.obstacles:
            from trailersim.planning.collision import point_distances

            union = shapely.union_all(site.geometries())
            dist = point_distances(X.ravel(), Y.ravel(), site.geometries(), union).reshape(nx, ny)
            blocked = dist < reach - h / math.sqrt(2.0)
        gi = self._cell(np.asarray(goal, dtype=float))
        blocked[gi] = False
        idx = np.arange(nx * ny).reshape(nx, ny)
        rows, cols, w = [], [], []
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            a = idx[max(0, -di):nx - max(0, di), max(0, -dj):ny - max(0, dj)]
            b = idx[max(0, di):nx - max(0, -di) or None, max(0, dj):ny - max(0, -dj) or None]
            ok = ~blocked.ravel()[a.ravel()] & ~blocked.ravel()[b.ravel()]
            rows.append(a.ravel()[ok])
            cols.append(b.ravel()[ok])
            w.append(np.full(ok.sum(), h * math.hypot(di, dj)))
        rows, cols, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        graph = coo_matrix((w, (rows, cols)), shape=(nx * ny, nx * ny)).tocsr()
        cost = dijkstra(graph, directed=False, indices=int(idx[gi]))
        self.cost = cost.reshape(nx, ny)
        self.blocked_cells = int(blocked.sum())
        self.goal = np.asarray(goal, dtype=float)
        self._cost = self.cost.tolist()
        self._x0, self._y0 = float(x0), float(y0)
        self._gx, self._gy = float(self.goal[0]), float(self.goal[1])
        self._slack = 2.0 * h * math.sqrt(2.0)

    def _cell(self, xy: np.ndarray) -> tuple:
        ij = np.rint((xy - self.origin) / self.h).astype(np.int64)
        return (int(np.clip(ij[0], 0, self.shape[0] - 1)),
                int(np.clip(ij[1], 0, self.shape[1] - 1)))

    def __call__(self, x: float, y: float) -> float:
        """The cost-to-go from P = (x, y) [m] (inf where the goal cannot be reached)."""
        # the cell of (x, y) as _cell finds it, in Python floats (a search calls this per state)
        nx, ny = self.shape
        i = min(max(int(round((x - self._x0) / self.h)), 0), nx - 1)
        j = min(max(int(round((y - self._y0) / self.h)), 0), ny - 1)
        grid = self._cost[i][j]
        if not math.isfinite(grid):
            return math.inf
        euclid = math.hypot(x - self._gx, y - self._gy)
        return max(grid - self._slack, euclid)
