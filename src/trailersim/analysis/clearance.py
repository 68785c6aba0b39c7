"""Clearance of a run from its site: the smallest distance between the vehicle's outlines and the
obstacles, and every conflict, with its time span and place (docs/swept_path.md §3).

Two stages, exact to one recorded plant step. First the convex hulls of each outline between
consecutive samples of the swept-path rule (:func:`trailersim.analysis.sampling.sample_indices`) are
measured against the site: a hull holds the outline at every step of its interval (to the
rule's sub-millimetre error), so its distance bounds the interval's clearance from below. Then
the outline is placed at every recorded step of the intervals that matter — those whose bound is
below the smallest clearance found so far, and those within the margin of an obstacle — and
measured exactly. A *conflict* is a run of consecutive steps at which an outline overlaps an
obstacle (its interior: touching is not a conflict) or, with a margin, comes closer than it.

Every distance goes through a spatial index of the obstacles (``shapely.STRtree``): an obstacle
whose bounding box is farther from an outline than the nearest obstacle found is never measured,
so the cost follows the obstacles near the vehicle, not the vertices of the whole site.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from trailersim.analysis.sampling import configurations, interval_hulls, sample_indices
from trailersim.geometry import VehicleLayout

__all__ = ["site_clearance", "Clearance", "Conflict"]


@dataclasses.dataclass(frozen=True)
class Conflict:
    """One conflict: an outline too close to (or inside) an obstacle over a time span.

    Attributes
    ----------
    obstacle, kind : str
        The obstacle's name and kind.
    outline : str
        The vehicle's outline (``"trailer"``, ``"tractor_wheel_left"``, a train's
        ``"trailer2"``, ...).
    t_start, t_end : float
        First and last recorded step of the conflict [s].
    t_worst : float
        Step of the largest overlap area (of the smallest distance, for a margin conflict
        without overlap) [s].
    x, y : float
        Where [m]: the centroid of the overlap at ``t_worst`` (the outline's point nearest the
        obstacle, without overlap).
    overlap_area : float
        Largest overlap area over the span [m²] (0 for a margin conflict without overlap).
    """

    obstacle: str
    kind: str
    outline: str
    t_start: float
    t_end: float
    t_worst: float
    x: float
    y: float
    overlap_area: float

    def to_dict(self) -> dict:
        """JSON-ready, with units in the keys."""
        return {"obstacle": self.obstacle, "kind": self.kind, "outline": self.outline,
                "t_start_s": self.t_start, "t_end_s": self.t_end, "t_worst_s": self.t_worst,
                "x_m": self.x, "y_m": self.y, "overlap_area_m2": self.overlap_area}


@dataclasses.dataclass(frozen=True)
class Clearance:
    """The clearance of a whole run from its site.

    Attributes
    ----------
    min_clearance : float
        Smallest distance between an outline and an obstacle over the run [m] (0 when they
        overlap).
    t : float
        When [s].
    outline, obstacle : str
        Which outline and which obstacle.
    vehicle_point, site_point : tuple of float
        The nearest points of the two at that time [m].
    margin : float
        The margin a conflict is measured against [m].
    conflicts : tuple of Conflict
        Every conflict, by start time.
    """

    min_clearance: float
    t: float
    outline: str
    obstacle: str
    vehicle_point: tuple
    site_point: tuple
    margin: float
    conflicts: tuple

    @property
    def conflict_time(self) -> float:
        """Total time during which some outline is in conflict [s] (spans of different outlines
        overlapping in time are counted once)."""
        spans = sorted((c.t_start, c.t_end) for c in self.conflicts)
        total, cur = 0.0, None
        for a, b in spans:
            if cur is None or a > cur[1]:
                total += 0.0 if cur is None else cur[1] - cur[0]
                cur = [a, b]
            else:
                cur[1] = max(cur[1], b)
        return total + (cur[1] - cur[0] if cur is not None else 0.0)

    def metrics(self, site) -> dict:
        """The ``site.*`` keys of the run's metrics (docs/swept_path.md §4)."""
        return {
            "obstacles": len(site.obstacles),
            "margin_m": float(self.margin),
            "min_clearance_m": float(self.min_clearance),
            "min_clearance_t_s": float(self.t),
            "min_clearance_x_m": float(self.vehicle_point[0]),
            "min_clearance_y_m": float(self.vehicle_point[1]),
            "min_clearance_outline": self.outline,
            "min_clearance_obstacle": self.obstacle,
            "conflict_count": len(self.conflicts),
            "conflict_time_s": float(self.conflict_time),
            "conflicts": [c.to_dict() for c in self.conflicts],
        }


def _polygons(q, layout: VehicleLayout, name):
    """The outline ``name`` placed at configurations ``q`` (N, 3 + n), as N shapely polygons."""
    import shapely

    return shapely.polygons(layout.place(q, (name,))[name])


def _in_conflict(polys, obstacle, margin: float) -> np.ndarray:
    import shapely

    if margin > 0:
        return shapely.distance(polys, obstacle) < margin
    return shapely.intersects(polys, obstacle) & ~shapely.touches(polys, obstacle)


def _distance(tree, geoms, radius: float = 1.0) -> np.ndarray:
    """The distance of each of ``geoms`` to the nearest obstacle of ``tree`` (the distance to
    the site, the union of its obstacles) [m].

    Measured only against the obstacles within a radius of each geometry (the index's
    ``dwithin`` query), the radius growing fourfold for those with none so near: an obstacle
    beyond it is farther than the nearest one found."""
    import shapely

    obstacles = tree.geometries
    geoms = np.asarray(geoms, dtype=object)
    out = np.full(len(geoms), np.inf)
    todo = np.arange(len(geoms))
    while todo.size and radius < 1e8:  # beyond any site (coordinates within 1e6 m)
        g, o = tree.query(geoms[todo], predicate="dwithin", distance=radius)
        if g.size:
            np.minimum.at(out, todo[g], shapely.distance(geoms[todo[g]], obstacles[o]))
        todo = todo[~np.isfinite(out[todo])]
        radius *= 4.0
    if todo.size:  # not finite geometries (a diverged run's last step): as shapely measures
        out[todo] = shapely.distance(geoms[todo, None], obstacles[None, :]).min(axis=1)
    return out


def _near(tree, polys, margin: float) -> dict[int, np.ndarray]:
    """Obstacle index -> the indices of ``polys`` that may be in conflict with it: within
    ``margin`` of it (intersecting it, without a margin); the others cannot be."""
    if margin > 0:
        pairs = tree.query(polys, predicate="dwithin", distance=margin)
    else:
        pairs = tree.query(polys, predicate="intersects")
    order = np.lexsort((pairs[0], pairs[1]))
    obs, rows = pairs[1][order], pairs[0][order]
    cuts = np.flatnonzero(np.diff(obs)) + 1
    return {int(o[0]): r for o, r in zip(np.split(obs, cuts), np.split(rows, cuts)) if o.size}


def site_clearance(result, site, *, margin: float | None = None, samples=None,
                   corners=None, layout=None) -> Clearance:
    """The clearance of ``result``'s run from ``site`` (module docstring).

    Parameters
    ----------
    result : SimulationResult
    site : trailersim.geometry.site.Site
        With at least one obstacle.
    margin : float, optional
        Conflict margin [m] (default ``site.margin``).
    samples, corners : optional
        The sample indices of :func:`trailersim.analysis.sampling.sample_indices` and the outlines
        there (:func:`~trailersim.geometry.vehicle_outlines`), when the caller has them.
    layout : VehicleLayout, optional
        The bodies (default :meth:`~trailersim.geometry.VehicleLayout.for_scenario` of the
        run's scenario: every body of a train).

    Returns
    -------
    Clearance
    """
    import shapely


    if not site.obstacles:
        raise ValueError("site_clearance: the site has no obstacles (give at least one)")
    margin = site.margin if margin is None else float(margin)
    sc = result.scenario
    t = np.asarray(result.t, dtype=float)
    layout = VehicleLayout.for_scenario(sc) if layout is None else layout
    q = configurations(result.q, layout)
    if samples is None:
        samples = sample_indices(q, None, layout)
    if corners is None:
        corners = layout.place(q[samples])
    obstacles = site.geometries()
    tree = shapely.STRtree(obstacles)
    if samples.size == 1:  # a run of one step: one interval of that step
        samples = np.array([0, 0])
        corners = {n: np.concatenate([c, c]) for n, c in corners.items()}
    best = (np.inf, 0, "", None)  # distance, step, outline, polygon: the earliest of the least
    found: dict[tuple[str, int], np.ndarray] = {}  # (outline, obstacle) -> conflicting steps
    for name, c in corners.items():
        hulls = interval_hulls(c)
        bound = _distance(tree, hulls)
        order = np.argsort(bound, kind="stable")
        for j in order:  # exact clearance: intervals whose bound is below the best so far
            if bound[j] > best[0] or (bound[j] == best[0] and samples[j] >= best[1]):
                break
            rows = np.arange(samples[j], samples[j + 1] + 1)
            polys = _polygons(q[rows], layout, name)
            dist = _distance(tree, polys)
            k = int(np.argmin(dist))
            if (dist[k], rows[k]) < best[:2]:
                best = (float(dist[k]), int(rows[k]), name, polys[k])
        near = np.flatnonzero(bound <= margin)
        if near.size == 0:
            continue
        rows = np.unique(np.concatenate([np.arange(samples[j], samples[j + 1] + 1)
                                         for j in near]))
        polys = _polygons(q[rows], layout, name)
        for oi, cand in sorted(_near(tree, polys, margin).items()):
            hit = cand[_in_conflict(polys[cand], obstacles[oi], margin)]
            if hit.size:
                found[(name, oi)] = (rows[hit], polys[hit])
    dist, step, name, poly = best
    near_obs = int(np.min(tree.query_nearest(poly, all_matches=True)))  # the first of a tie
    line = shapely.shortest_line(poly, obstacles[near_obs])
    (vx, vy), (sx, sy) = shapely.get_coordinates(line)
    conflicts = []
    for (outline, oi), (rows, polys) in found.items():
        breaks = np.flatnonzero(np.diff(rows) > 1) + 1
        for part_rows, part_polys in zip(np.split(rows, breaks), np.split(polys, breaks)):
            conflicts.append(_conflict(site.obstacles[oi], obstacles[oi], outline, t, part_rows,
                                       part_polys))
    conflicts.sort(key=lambda c: (c.t_start, c.outline, c.obstacle))
    return Clearance(min_clearance=dist, t=float(t[step]), outline=name,
                     obstacle=site.obstacles[near_obs].name, vehicle_point=(float(vx), float(vy)),
                     site_point=(float(sx), float(sy)), margin=margin, conflicts=tuple(conflicts))


def _conflict(obstacle, geom, outline: str, t, rows, polys) -> Conflict:
    import shapely

    # the largest overlap, over every step that overlaps (a collision's last step included)
    areas = np.zeros(rows.size)
    hit = np.flatnonzero(shapely.intersects(polys, geom))
    if hit.size:
        areas[hit] = shapely.area(shapely.intersection(polys[hit], geom))
    if areas.max() > 0:
        k = int(np.argmax(areas))
        x, y = shapely.get_coordinates(shapely.centroid(shapely.intersection(polys[k], geom)))[0]
    else:
        k = int(np.argmin(shapely.distance(polys, geom)))
        x, y = shapely.get_coordinates(shapely.shortest_line(polys[k], geom))[0]
    return Conflict(obstacle=obstacle.name, kind=obstacle.kind, outline=outline,
                    t_start=float(t[rows[0]]), t_end=float(t[rows[-1]]), t_worst=float(t[rows[k]]),
                    x=float(x), y=float(y), overlap_area=float(areas[k]))
