"""The planner's collision check: every outline of every body against the site, with its margin.

Three stages (docs/planning.md §4), each exact or conservative:

1. **A distance field** of the site on a grid (``scipy.ndimage.distance_transform_edt``), made a
   lower bound of the true distance: a cell counts as occupied when its centre is within
   ``h/√2`` of an obstacle, so every obstacle point lies in an occupied cell, and the distance
   from a point to the nearest occupied centre, less ``h √2``, is at most its distance to the
   site; within :attr:`SiteChecker.NEAR` of the site the nodes hold their exact distance
   (shapely), less ``h/√2``, the farthest a point is from its node (the distance is
   1-Lipschitz). A body whose bounding circle stays farther than its radius plus the margin is clear
   without further work;
2. **points along the edges of each body's hull** (its body and wheels, 1 cm apart) against the
   same field: an obstacle that crosses an edge is within half the spacing of a point on it, so
   a hull whose edge points all keep the margin plus that keeps the margin (an obstacle smaller
   than a body, which could lie inside it clear of its edges, turns this stage off). A point
   whose bound is more than the field's error (h √2 near the site) below the margin is surely
   within it: a conflict without more work;
3. **the exact outlines** (bodies and wheels, :class:`~trailersim.geometry.VehicleLayout`) of the
   remaining samples as shapely polygons: first each body's hull, then, for the hulls within
   the margin of an obstacle, the outlines themselves (STRtree ``dwithin`` queries, exact).

The verdict is exact: a configuration passes if and only if every outline keeps the margin plus
the search's allowance for what happens between samples (``buffer``) and every body's origin is
in the extent (tests/test_planning.py checks it against shapely's distances).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from trailersim.geometry import VehicleLayout

__all__ = ["SiteChecker", "Sweep", "min_clearance", "point_distances"]


class Sweep(NamedTuple):
    """Configurations in the frame of a state and every body's frame there
    (:meth:`SiteChecker.sweep`)."""

    q: np.ndarray        # (n, 3 + N)
    seg: np.ndarray      # (n,) the segment of each configuration
    n_seg: int
    origins: np.ndarray  # (B, n, 2) every body's origin
    angles: np.ndarray   # (B, n) and heading


class SiteChecker:
    """Clearance tests of configurations against a site.

    Parameters
    ----------
    site : Site or None
        The obstacles and their margin.
    layout : VehicleLayout
        The bodies and their outlines.
    extent : tuple (xmin, ymin, xmax, ymax)
        The region every body's origin must stay in [m].
    buffer : float
        Added to the site's margin [m] (the allowance between samples).
    resolution : float
        Cell of the distance field [m].
    compiled : bool
        Run the field's stages compiled (``planning._kernels``) or in NumPy (the same tests).
    """

    #: Spacing of the points along the outlines' edges [m].
    SPACING = 0.01
    #: Within this bound of the site [m] the field holds the nodes' exact distances.
    NEAR = 0.15

    def __init__(self, site, layout: VehicleLayout, extent, buffer: float = 0.0,
                 resolution: float = 0.01, compiled: bool = True) -> None:
        import shapely
        from scipy import ndimage

        self.layout = layout
        self.extent = tuple(float(v) for v in extent)
        self.margin = float(site.margin) if site is not None else 0.0
        self.clear = self.margin + float(buffer)
        obstacles = site.geometries() if site is not None else []
        self._union = shapely.union_all(obstacles) if obstacles else None
        self._tree = shapely.STRtree(obstacles) if obstacles else None
        # per body: its outlines, the bounding circle about a centre, and points along the
        # outlines' edges at most ``spacing`` apart
        local = layout.local_outlines()
        self._bodies = {}
        self._hulls = {}
        sizes = []
        for body in layout.bodies:
            names = [n for n, (b, _) in local.items() if b == body]
            pts = np.vstack([local[n][1] for n in names])
            centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            radius = float(np.max(np.hypot(*(pts - centre).T)))
            edge_pts = []
            hull = np.asarray(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1]
            for corners in (hull,):
                for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
                    k = max(int(math.ceil(np.hypot(*(b - a)) / self.SPACING)), 1)
                    edge_pts.append(a + np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
                                    * (b - a))
            self._bodies[body] = (names, centre, radius, np.vstack(edge_pts))
            self._hulls[body] = hull
            sizes.append(2.0 * radius)
        # an obstacle smaller than a body could lie inside it, clear of its edges: then the
        # edge points prove nothing and every near sample is checked exactly
        self._edges_suffice = all(
            max(b[2] - b[0], b[3] - b[1]) >= max(sizes)
            for b in (o.bounds for o in obstacles))
        # the distance field
        x0, y0, x1, y1 = self.extent
        pad = 2.0 * max(v[2] for v in self._bodies.values()) + self.clear + 0.1
        h = float(resolution)
        self.h = h
        self._origin = np.array([x0 - pad, y0 - pad])
        nx = int(math.ceil((x1 - x0 + 2 * pad) / h)) + 1
        ny = int(math.ceil((y1 - y0 + 2 * pad) / h)) + 1
        self._shape = (nx, ny)
        if self._union is None:
            self._field = np.full((nx, ny), np.inf)
        else:
            gx = self._origin[0] + h * np.arange(nx)
            gy = self._origin[1] + h * np.arange(ny)
            X, Y = np.meshgrid(gx, gy, indexing="ij")
            occupied = shapely.contains_xy(self._union.buffer(h / math.sqrt(2.0), quad_segs=4),
                                           X, Y)
            if occupied.any():
                self._field = ndimage.distance_transform_edt(~occupied) * h - h * math.sqrt(2.0)
                # near the site, the exact distance of the nodes: the bound loses only the
                # distance from a point to its node
                band = np.flatnonzero(self._field.ravel() < self.NEAR)
                exact = point_distances(X.ravel()[band], Y.ravel()[band], obstacles, self._union)
                self._field.ravel()[band] = exact - h / math.sqrt(2.0)
            else:
                self._field = np.full((nx, ny), np.inf)
        # the field's error within NEAR of the site: the true distance is at most h sqrt(2)
        # above the bound (farther, more, but no conflict is decided there)
        self._slack = h * math.sqrt(2.0)
        self.compiled = bool(compiled)
        bodies = list(self._bodies.values())
        n_edges = np.array([len(b[3]) for b in bodies], dtype=np.int64)
        edges = np.zeros((len(bodies), int(n_edges.max()), 2))
        for k, b in enumerate(bodies):
            edges[k, : n_edges[k]] = b[3]
        self._packed = (np.array([b[1] for b in bodies]), np.array([b[2] for b in bodies]),
                        edges, n_edges)

    # ---------------------------------------------------------------------------------------

    def distance_bound(self, xy: np.ndarray) -> np.ndarray:
        """A lower bound of the distance of points ``xy`` (..., 2) to the site [m]."""
        ij = np.rint((np.asarray(xy) - self._origin) / self.h).astype(np.int64)
        i = np.clip(ij[..., 0], 0, self._shape[0] - 1)
        j = np.clip(ij[..., 1], 0, self._shape[1] - 1)
        return self._field[i, j]

    def inside_extent(self, q: np.ndarray) -> np.ndarray:
        """Every body's origin inside the extent, per configuration of ``q`` (n, 3 + N)."""
        x0, y0, x1, y1 = self.extent
        ok = np.ones(q.shape[0], dtype=bool)
        for o, _ in self.layout.frames(q).values():
            ok &= (o[:, 0] >= x0) & (o[:, 0] <= x1) & (o[:, 1] >= y0) & (o[:, 1] <= y1)
        return ok

    def free(self, q: np.ndarray) -> bool:
        """True when every outline at every configuration of ``q`` (n, 3 + N) keeps the margin
        (plus the buffer) from every obstacle and every body stays in the extent."""
        q = np.asarray(q, dtype=float)
        return bool(self.free_segments(q, np.zeros(q.shape[0], dtype=np.int64), 1)[0])

    def free_segments(self, q: np.ndarray, seg: np.ndarray, n_seg: int) -> np.ndarray:
        """:meth:`free` of each segment of ``q`` at once: ``seg`` (n,) numbers the segment of
        each configuration (0 … n_seg − 1); returns a boolean per segment."""

        ok = np.ones(n_seg, dtype=bool)
        x0, y0, x1, y1 = self.extent
        frames = self.layout.frames(q)
        for o, _ in frames.values():
            out = (o[:, 0] < x0) | (o[:, 0] > x1) | (o[:, 1] < y0) | (o[:, 1] > y1)
            ok[seg[out]] = False
        if self._tree is None:
            return ok
        exact = []
        if self.compiled:
            from trailersim.planning._kernels import classify

            bodies = list(self._bodies)
            origins = np.stack([frames[b][0] for b in bodies])
            angles = np.stack([frames[b][1] for b in bodies])
            status = classify(self._field, self._origin[0], self._origin[1], self.h, origins,
                              angles, *self._packed, self.clear, self.SPACING, self._slack,
                              self._edges_suffice)
            for k in range(len(bodies)):
                ok[seg[status[k] == 2]] = False
            for k, body in enumerate(bodies):
                near = np.flatnonzero(status[k] == 1)
                if near.size:
                    exact.append((body, near))
        else:
            exact = self._near_readable(frames, seg, ok)
        self._exact_stage(q, frames, seg, ok, exact)
        return ok

    def sweep(self, q: np.ndarray, seg: np.ndarray, n_seg: int) -> Sweep:
        """Configurations ``q`` (n, 3 + N) in the frame of a state (its point at the origin,
        heading 0), their segments, and every body's frame there: what :meth:`free_at` places
        at any state without recomputing them."""
        q = np.asarray(q, dtype=float)
        frames = self.layout.frames(q)
        bodies = list(self._bodies)
        return Sweep(q, np.asarray(seg, dtype=np.int64), int(n_seg),
                     np.ascontiguousarray(np.stack([frames[b][0] for b in bodies])),
                     np.ascontiguousarray(np.stack([frames[b][1] for b in bodies])))

    def free_at(self, sweep: Sweep, pose) -> np.ndarray:
        """:meth:`free_segments` of ``sweep`` placed at the state ``pose = [x, y, heading]``:
        one compiled call for the extent and the field's stages (``_kernels.classify_at``),
        the exact stage for the samples it leaves. The verdicts are those of
        :meth:`free_segments` on the placed configurations."""
        from trailersim.planning._kernels import classify_at

        x, y, heading = (float(v) for v in pose[:3])
        x0, y0, x1, y1 = self.extent
        if self._tree is None or not self.compiled:
            return self.free_segments(self.place(sweep.q, pose), sweep.seg, sweep.n_seg)
        status, blocked = classify_at(
            self._field, self._origin[0], self._origin[1], self.h, x, y, heading,
            sweep.origins, sweep.angles, *self._packed, self.clear, self.SPACING, self._slack,
            self._edges_suffice, sweep.seg, sweep.n_seg, x0, y0, x1, y1)
        ok = ~blocked
        near_any = np.flatnonzero((status == 1).any(axis=0) & ok[sweep.seg])
        if not near_any.size:
            return ok
        q = self.place(sweep.q[near_any], pose)
        frames = self.layout.frames(q)
        seg = sweep.seg[near_any]
        exact = []
        for k, body in enumerate(self._bodies):
            near = np.flatnonzero(status[k, near_any] == 1)
            if near.size:
                exact.append((body, near))
        self._exact_stage(q, frames, seg, ok, exact)
        return ok

    @staticmethod
    def place(q: np.ndarray, pose) -> np.ndarray:
        """Configurations ``q`` given in the frame of a state, placed at ``pose = [x, y,
        heading]``."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        out = np.array(q, dtype=float)
        out[:, 0] = pose[0] + c * q[:, 0] - s * q[:, 1]
        out[:, 1] = pose[1] + s * q[:, 0] + c * q[:, 1]
        out[:, 2:] += pose[2]
        return out

    def _exact_stage(self, q, frames, seg, ok, exact) -> None:
        """Stage 3 on the samples ``exact`` left (``[(body, indices)]``): marks in ``ok``."""
        import shapely

        for body, near in exact:
            near = near[ok[seg[near]]]
            if not near.size:
                continue
            # the body's hull first (it holds the body and its wheels): clear, they are clear
            o, ang = frames[body]
            hull = self._hulls[body]
            c, s = np.cos(ang[near])[:, None], np.sin(ang[near])[:, None]
            hx = o[near, 0, None] + c * hull[:, 0] - s * hull[:, 1]
            hy = o[near, 1, None] + s * hull[:, 0] + c * hull[:, 1]
            hits = self._query(shapely.polygons(np.stack([hx, hy], -1)))
            near = near[np.unique(hits)]
            if not near.size:
                continue
            body_names = self._bodies[body][0]
            placed = self.layout.place(q[near], body_names)
            polys = shapely.polygons(np.concatenate([placed[n] for n in body_names], axis=0))
            hits = self._query(polys)
            if hits.size:
                ok[seg[near[hits % near.size]]] = False

    def _query(self, polys) -> np.ndarray:
        """The indices of ``polys`` nearer than the margin plus buffer to an obstacle (or
        overlapping one)."""
        if self.clear > 0:
            return self._tree.query(polys, predicate="dwithin", distance=self.clear)[0]
        return self._tree.query(polys, predicate="intersects")[0]

    def _near_readable(self, frames, seg, ok) -> list:
        """The field's stages in NumPy (the twin of ``_kernels.classify``): marks the surely
        conflicting segments in ``ok``; returns the samples of each body to check exactly."""
        exact = []
        for body, (_, centre, radius, edges) in self._bodies.items():
            o, ang = frames[body]
            c, s = np.cos(ang), np.sin(ang)
            cx = o[:, 0] + c * centre[0] - s * centre[1]
            cy = o[:, 1] + s * centre[0] + c * centre[1]
            near = np.flatnonzero((self.distance_bound(np.stack([cx, cy], -1))
                                   < radius + self.clear) & ok[seg])
            if near.size and self._edges_suffice:
                cn, sn, on = c[near, None], s[near, None], o[near]
                ex = on[:, 0, None] + cn * edges[:, 0] - sn * edges[:, 1]
                ey = on[:, 1, None] + sn * edges[:, 0] + cn * edges[:, 1]
                bound = self.distance_bound(np.stack([ex, ey], -1)).min(axis=1)
                ok[seg[near[bound + self._slack < self.clear]]] = False  # surely too near
                near = near[(bound < self.clear + 0.5 * self.SPACING) & ok[seg[near]]]
            if near.size:
                exact.append((body, near))
        return exact

    def clearance(self, q: np.ndarray) -> float:
        """:func:`min_clearance` of ``q`` against this checker's site."""
        return min_clearance(self._union, self.layout, q, self)


def point_distances(x: np.ndarray, y: np.ndarray, obstacles, union) -> np.ndarray:
    """The exact distance of the points ``(x, y)`` to the union of ``obstacles`` (0 inside):
    the nearest of their rings' segments (compiled, ``_kernels.segment_distances``) for a site
    of few edges, else by shapely."""
    import shapely

    from trailersim.planning._kernels import segment_distances

    rings = [np.asarray(r.coords) for o in obstacles for r in (o.exterior, *o.interiors)]
    a = np.concatenate([r[:-1] for r in rings])
    b = np.concatenate([r[1:] for r in rings])
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(a) > 256:
        return shapely.distance(shapely.points(x, y), union)
    out = segment_distances(x.ravel(), y.ravel(), *(np.ascontiguousarray(v) for v in
                                                     (a[:, 0], a[:, 1], b[:, 0], b[:, 1])))
    out = out.reshape(x.shape)
    out[shapely.contains_xy(union, x, y)] = 0.0
    return out


#: Outlines measured exactly per round of :func:`min_clearance`'s screened search.
_CHUNK = 256


def min_clearance(site, layout: VehicleLayout, q: np.ndarray, checker=None) -> float:
    """The smallest distance of any outline at configurations ``q`` (n, 3 + N) to ``site`` (a
    :class:`~trailersim.geometry.site.Site`, or the union of its obstacles) [m], measured
    exactly on the polygons (shapely); inf without obstacles.

    With ``checker`` (a :class:`SiteChecker` of the same site and layout) the bodies are taken
    in the order of a lower bound of their distance (the field at their bounding circle's
    centre less its radius) and measured exactly until the next bound exceeds the smallest
    distance found: the same minimum, measuring the few bodies near the site only."""
    import shapely

    if site is not None and not isinstance(site, shapely.Geometry):
        site = shapely.union_all(site.geometries()) if site.obstacles else None
    if site is None:
        return math.inf
    q = np.asarray(q, dtype=float)
    if checker is None or checker._union is None:
        placed = layout.place(q)
        polys = shapely.polygons(np.concatenate(list(placed.values()), axis=0))
        return float(shapely.distance(polys, site).min())
    frames = layout.frames(q)
    local = layout.local_outlines()
    bounds, owners = [], []
    nx, ny = checker._shape
    for body, (_, centre, radius, _) in checker._bodies.items():
        o, ang = frames[body]
        c, s = np.cos(ang), np.sin(ang)
        cx = o[:, 0] + c * centre[0] - s * centre[1]
        cy = o[:, 1] + s * centre[0] + c * centre[1]
        i = np.rint((cx - checker._origin[0]) / checker.h)
        j = np.rint((cy - checker._origin[1]) / checker.h)
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        low = np.full(q.shape[0], -np.inf)
        low[inside] = checker._field[i[inside].astype(np.int64),
                                     j[inside].astype(np.int64)] - radius
        bounds.append(low)
        owners += [(body, k) for k in range(q.shape[0])]
    bounds = np.concatenate(bounds)
    order = np.argsort(bounds, kind="stable")
    best = math.inf
    for start in range(0, order.size, _CHUNK):
        chunk = order[start:start + _CHUNK]
        if bounds[chunk[0]] > best:
            break
        for body in checker._bodies:
            rows = np.array([owners[k][1] for k in chunk if owners[k][0] == body], dtype=int)
            if not rows.size:
                continue
            names = checker._bodies[body][0]
            o, ang = frames[body][0][rows], frames[body][1][rows]
            c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
            corners = []
            for name in names:
                pts = local[name][1]
                X = o[:, 0, None] + c * pts[:, 0] - s * pts[:, 1]
                Y = o[:, 1, None] + s * pts[:, 0] + c * pts[:, 1]
                corners.append(np.stack([X, Y], axis=-1))
            polys = shapely.polygons(np.concatenate(corners, axis=0))
            best = min(best, float(shapely.distance(polys, site).min()))
    return best
