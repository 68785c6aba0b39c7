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
        for name in self._names:
            corners = placed[name]
            if q.shape[0] > 1:  # the hull of the outline over the block clear: every step clear
                hull = shapely.convex_hull(shapely.multipoints(corners.reshape(-1, 2)))
                if not shapely.intersects(hull, self._union):
                    continue
            polys = shapely.polygons(corners)
            h = shapely.intersects(polys, self._union)
            if h.any():  # touching only is not an overlap
                h[h] = ~shapely.touches(polys[h], self._union)
            hit |= h
            per.append((name, polys, h))
        return hit, per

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
