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

    def __init__(self, layout: VehicleLayout, site) -> None:
        import shapely

        self.layout = layout
        self.site = site
        self._geoms = site.geometries()
        self._union = shapely.union_all(self._geoms)
        shapely.prepare(self._union)
        self._names = tuple(layout.local_outlines())

    @classmethod
    def for_scenario(cls, sc) -> CollisionCheck | None:
        """The check of ``sc``, or None when it has no site (or an empty one, or one whose
        ``on_collision`` is ``"continue"``)."""
        site = getattr(sc, "site", None)
        if site is None or not site.obstacles or site.on_collision != "stop":
            return None
        return cls(VehicleLayout.for_scenario(sc), site)

    def _hits(self, q: np.ndarray) -> tuple[np.ndarray, list]:
        import shapely

        placed = self.layout.place(q, self._names)
        hit = np.zeros(q.shape[0], dtype=bool)
        per = []
        names = self._names
        if q.shape[0] > 1:  # an outline whose box over the block is clear is clear at every step
            names = [n for n, clear in zip(names, self._block_clear(placed)) if not clear]
        for name in names:
            corners = placed[name]
            polys = shapely.polygons(corners)
            h = shapely.intersects(polys, self._union)
            if h.any():  # touching only is not an overlap
                h[h] = ~shapely.touches(polys[h], self._union)
            hit |= h
            per.append((name, polys, h))
        return hit, per

    def _block_clear(self, placed: dict) -> np.ndarray:
        """For each outline, whether it is clear of the obstacles at every sample of the block:
        the rectangle bounding all its corners over the block, in the frame of its first edge
        at the first sample (the outline barely turns in a block, so the box is tight), contains
        every sampled outline; a box that does not meet an obstacle's interior proves them all
        clear (vectorised: one box per outline, one query)."""
        import shapely

        boxes = []
        for name in self._names:
            c = placed[name]  # (samples, corners, 2)
            e = c[0, 1] - c[0, 0]
            e = e / max(float(np.hypot(e[0], e[1])), 1e-12)
            nrm = np.array([-e[1], e[0]])
            pts = c.reshape(-1, 2)
            a, b = pts @ e, pts @ nrm
            a0, a1, b0, b1 = a.min(), a.max(), b.min(), b.max()
            boxes.append([a0 * e + b0 * nrm, a1 * e + b0 * nrm, a1 * e + b1 * nrm,
                          a0 * e + b1 * nrm])
        polys = shapely.polygons(np.asarray(boxes))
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
