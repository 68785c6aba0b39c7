"""Collision check of a run against its site: the first recorded sample at which a body overlaps an
obstacle ends the run with status ``"collision"`` (docs/corridors.md §3).

Opt-in by having a site: a scenario without one (the paper's experiment) is never checked, nor
one whose site says ``on_collision = "continue"`` (a swept-path analysis of the whole
manoeuvre). Both engines call :meth:`CollisionCheck.first` on blocks of recorded samples (the
generic loop after every block of samples, the fast engine after every segment), vectorised over
the block: every
outline of :meth:`~trailersim.geometry.VehicleLayout.place` (bodies and wheels, every cart of a
train) against the union of the obstacles. An overlap is an intersection of interiors (touching
is not a collision), as for the conflicts of :mod:`trailersim.analysis.clearance`; the site's
clearance *margin* is a conflict there, not a collision here.
"""

from __future__ import annotations

import numpy as np

from trailersim.geometry import VehicleLayout

__all__ = ["CollisionCheck"]


class CollisionCheck:
    """The overlap test of one scenario's vehicle against its site (module docstring).

    Parameters
    ----------
    layout : VehicleLayout
        The bodies and wheels.
    site : trailersim.geometry.site.Site
        With at least one obstacle.
    """

    def __init__(self, layout: VehicleLayout, site, compiled: bool = True) -> None:
        import shapely

        self.compiled = compiled
        self.layout = layout
        self.site = site
        self._geoms = site.geometries()
        self._union = shapely.union_all(self._geoms)
        shapely.prepare(self._union)
        local = layout.local_outlines()
        self._names = tuple(local)
        # every outline's corners in its body's frame, stacked, and the body each belongs to:
        # a block's outlines are placed by one array expression instead of one per outline
        bodies = layout.bodies
        self._local = np.stack([c for _, c in local.values()])  # (K, 4, 2)
        self._body = np.array([bodies.index(b) for b, _ in local.values()])
        self._d = np.asarray(layout.hitch_lengths, dtype=float)
        if compiled:  # looked up once: a per-block import costs as much as the block
            from trailersim.sim.compiled.outlines import place_block

            self._place_block = place_block

    @classmethod
    def for_scenario(cls, sc) -> CollisionCheck | None:
        """The check of ``sc``, or None when it has no site (or an empty one, or one whose
        ``on_collision`` is ``"continue"``)."""
        site = getattr(sc, "site", None)
        if site is None or not site.obstacles or site.on_collision != "stop":
            return None
        return cls(VehicleLayout.for_scenario(sc), site)

    def _corners(self, q: np.ndarray) -> np.ndarray:
        """Every outline's corners at configurations ``q`` (S, 3 + N), world frame: (S, K, 4, 2)
        (as :meth:`~trailersim.geometry.VehicleLayout.place`, the same arithmetic)."""
        frames = self.layout.frames(q)
        bodies = self.layout.bodies
        o = np.stack([frames[b][0] for b in bodies], axis=1)[:, self._body]  # (S, K, 2)
        ang = np.stack([frames[b][1] for b in bodies], axis=1)[:, self._body]  # (S, K)
        c, s = np.cos(ang)[..., None], np.sin(ang)[..., None]
        lx, ly = self._local[..., 0], self._local[..., 1]
        x = o[..., 0, None] + c * lx - s * ly
        y = o[..., 1, None] + s * lx + c * ly
        return np.stack([x, y], axis=-1)

    def _hits(self, q: np.ndarray) -> tuple[np.ndarray, list]:
        import shapely

        if self.compiled:
            q = np.ascontiguousarray(q, dtype=float)
            corners = np.empty((q.shape[0], len(self._names), 4, 2))
            boxes = np.empty((len(self._names), 4, 2))
            self._place_block(q, self._d, self._local, self._body, corners, boxes)
        else:
            corners = self._corners(q)
            boxes = self._block_boxes(corners)
        hit = np.zeros(q.shape[0], dtype=bool)
        per = []
        rows = range(len(self._names))
        if q.shape[0] > 1:  # an outline whose box over the block is clear is clear at every step
            rows = np.flatnonzero(~self._clear(boxes))
        for k in rows:
            polys = shapely.polygons(corners[:, k])
            h = shapely.intersects(polys, self._union)
            if h.any():  # touching only is not an overlap
                h[h] = ~shapely.touches(polys[h], self._union)
            hit |= h
            per.append((self._names[k], polys, h))
        return hit, per

    @staticmethod
    def _block_boxes(corners: np.ndarray) -> np.ndarray:
        """For each outline, the rectangle (K, 4, 2) bounding all its corners over the block
        (``corners`` (S, K, 4, 2)), in the frame of its first edge at the first sample: the
        outline barely turns in a block, so the box is tight, and it contains every sampled
        outline."""
        e = corners[0, :, 1] - corners[0, :, 0]  # (K, 2)
        e = e / np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-12)[:, None]
        nrm = np.stack([-e[:, 1], e[:, 0]], axis=-1)
        a = corners[..., 0] * e[:, 0, None] + corners[..., 1] * e[:, 1, None]  # (S, K, 4)
        b = corners[..., 0] * nrm[:, 0, None] + corners[..., 1] * nrm[:, 1, None]
        a0, a1 = a.min(axis=(0, 2))[:, None], a.max(axis=(0, 2))[:, None]
        b0, b1 = b.min(axis=(0, 2))[:, None], b.max(axis=(0, 2))[:, None]
        return np.stack([a0 * e + b0 * nrm, a1 * e + b0 * nrm, a1 * e + b1 * nrm,
                         a0 * e + b1 * nrm], axis=1)

    def _clear(self, boxes: np.ndarray) -> np.ndarray:
        """Whether each box meets no obstacle's interior (then its outline is clear at every
        sample of the block): one query."""
        import shapely

        polys = shapely.polygons(boxes)
        meets = shapely.intersects(polys, self._union)
        if meets.any():  # touching only is not an overlap
            meets[meets] = ~shapely.touches(polys[meets], self._union)
        return ~meets

    def first(self, Q: np.ndarray, lo: int, hi: int) -> int:
        """The first sample j in ``[lo, hi)`` of the configurations ``Q`` at which an outline
        overlaps an obstacle, or −1."""
        if hi <= lo:
            return -1
        hit, _ = self._hits(np.asarray(Q[lo:hi], dtype=float))
        k = int(np.argmax(hit))
        return lo + k if hit[k] else -1

    def message(self, q, t: float) -> str:
        """The status message of a collision at configuration ``q`` and time ``t`` [s]: which
        outline, which obstacle, where (the centroid of the overlap)."""
        import shapely

        q = np.asarray(q, dtype=float)[None, :]
        _, per = self._hits(q)
        best = None
        for name, polys, h in per:
            if not h[0]:
                continue
            for obs, geom in zip(self.site.obstacles, self._geoms):
                area = float(shapely.area(shapely.intersection(polys[0], geom)))
                if area > 0 and (best is None or area > best[0]):
                    c = shapely.get_coordinates(shapely.centroid(
                        shapely.intersection(polys[0], geom)))[0]
                    best = (area, name, obs, c)
        if best is None:  # an overlap of zero area (a numerically thin sliver)
            return f"collision at t = {t:.3f} s: the vehicle overlaps the site"
        area, name, obs, (x, y) = best
        return (f"collision at t = {t:.3f} s: the {name} outline overlaps {obs.kind} "
                f"{obs.name!r} at (x, y) = ({x:.3f}, {y:.3f}) m (overlap {area * 1e6:.3g} mm²)")
