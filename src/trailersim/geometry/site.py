"""Site layouts: the walls, racks and keep-out zones a vehicle must clear, as polygons.

A :class:`Site` is a tuple of named :class:`Obstacle` polygons (world frame, metres) and the
clearance margin the analysis asks for (AutoTURN's "clearance envelope"). The data are plain
tuples of floats (frozen, hashable, written back to a scenario file exactly); the shapely
polygons are built on use (:attr:`Obstacle.geometry`). Reading sites from CSV and GeoJSON files
is :mod:`trailersim.files.inputs`; the clearance of a run is :mod:`trailersim.analysis.clearance`.
"""

from __future__ import annotations

import dataclasses
import math

from trailersim._validate import as_real
from trailersim.errors import SettingsError

__all__ = ["Site", "Obstacle", "OBSTACLE_KINDS", "ON_COLLISION", "MAX_OBSTACLES",
           "MAX_SITE_VERTICES", "count_vertices"]

#: What an obstacle is (drawn and reported by kind).
OBSTACLE_KINDS = ("wall", "rack", "keep_out")
#: What a run does when a body overlaps an obstacle (:attr:`Site.on_collision`).
ON_COLLISION = ("stop", "continue")
#: Most obstacles of a site, and most vertices of all its polygons together.
MAX_OBSTACLES = 10_000
MAX_SITE_VERTICES = 1_000_000
#: Largest coordinate [m] (a site of 2000 km is a unit mistake).
MAX_COORDINATE = 1e6


def _ring(value, where: str) -> tuple[tuple[float, float], ...]:
    """A ring of >= 3 finite points ``[[x, y], ...]`` as a tuple of float pairs (a closing point
    equal to the first is dropped)."""
    try:
        pts = [tuple(p) for p in value]
    except TypeError:
        pts = None
    if pts is None or isinstance(value, (str, bytes)) or not all(len(p) == 2 for p in pts):
        raise SettingsError(f"{where} = {_short(value)} is invalid: give a list of points "
                            "[[x, y], ...] in metres")
    out = []
    for i, (x, y) in enumerate(pts):
        fx, fy = as_real(x), as_real(y)
        if fx is None or fy is None or not (math.isfinite(fx) and math.isfinite(fy)) or max(
                abs(fx), abs(fy)) > MAX_COORDINATE:
            raise SettingsError(f"{where}[{i}] = {_short([x, y])} is invalid: give two finite "
                                f"numbers x, y [m] of magnitude at most {MAX_COORDINATE:g}")
        out.append((fx, fy))
    if len(out) > 1 and out[0] == out[-1]:
        out.pop()
    if len(out) < 3:
        raise SettingsError(f"{where} has {len(out)} distinct points: a polygon needs at least 3 "
                            "(give its corners in order, [[x, y], ...])")
    return tuple(out)


def _ring_length(ring) -> int:
    """The points of a ring as given (a closing point equal to the first not counted), without
    checking them; 0 for what is not a sequence (its own check reports it)."""
    if isinstance(ring, (str, bytes)) or not hasattr(ring, "__len__"):
        return 0
    n = len(ring)
    try:
        closed = n > 1 and tuple(ring[0]) == tuple(ring[-1])
    except (TypeError, ValueError, IndexError, KeyError):
        closed = False
    return n - 1 if closed else n


def count_vertices(obstacles) -> int:
    """The vertices of ``obstacles`` (mappings ``{polygon, holes}`` or :class:`Obstacle`), counted
    as given, before any is checked or built: the cheap test of :data:`MAX_SITE_VERTICES`
    that comes before the expensive work. Stops counting past the limit."""
    total = 0
    for o in obstacles:
        if isinstance(o, Obstacle):
            total += o.vertex_count
        elif isinstance(o, dict):
            holes = o.get("holes") or ()
            total += _ring_length(o.get("polygon")) + (
                sum(_ring_length(h) for h in holes) if isinstance(holes, (list, tuple)) else 0)
        if total > MAX_SITE_VERTICES:
            break
    return total


def _short(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """One obstacle of a site: a simple polygon, optionally with holes.

    Attributes
    ----------
    name : str
        Unique within the site; named in the conflict report.
    kind : {"wall", "rack", "keep_out"}
    polygon : tuple of (x, y)
        Exterior ring [m], at least 3 points, in order (either sense); not self-intersecting.
    holes : tuple of rings
        Interior rings (e.g. from a GeoJSON polygon); usually empty.
    """

    name: str
    kind: str
    polygon: tuple
    holes: tuple = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or len(self.name) > 200:
            raise SettingsError(f"Obstacle.name = {_short(self.name)} is invalid: give a "
                                "non-empty string of at most 200 characters")
        where = f"Obstacle {self.name!r}"
        if self.kind not in OBSTACLE_KINDS:
            raise SettingsError(f"{where}: kind = {_short(self.kind)} is invalid: choose one of "
                                f"{OBSTACLE_KINDS}")
        object.__setattr__(self, "polygon", _ring(self.polygon, f"{where}: polygon"))
        if isinstance(self.holes, (str, bytes)):
            raise SettingsError(f"{where}: holes = {_short(self.holes)} is invalid: give a list "
                                "of rings")
        holes = tuple(_ring(h, f"{where}: holes[{i}]") for i, h in enumerate(self.holes))
        object.__setattr__(self, "holes", holes)
        import shapely

        geom = self.geometry
        if not geom.is_valid or geom.area <= 0:
            reason = shapely.is_valid_reason(geom)
            raise SettingsError(
                f"{where}: polygon is not a valid polygon ({reason}; area {geom.area:g} m^2): "
                "give its corners in order around it, without crossing edges")

    @property
    def vertex_count(self) -> int:
        """Vertices of the exterior ring and the holes."""
        return len(self.polygon) + sum(len(h) for h in self.holes)

    @property
    def geometry(self):
        """The obstacle as a ``shapely.Polygon`` (cached)."""
        cached = self.__dict__.get("_geometry")
        if cached is None:
            import shapely

            cached = shapely.Polygon(self.polygon, self.holes)
            object.__setattr__(self, "_geometry", cached)
        return cached


@dataclasses.dataclass(frozen=True)
class Site:
    """The fixed surroundings of a run: obstacles and the clearance margin to keep from them.

    Attributes
    ----------
    obstacles : tuple of Obstacle
        At most :data:`MAX_OBSTACLES`, with :data:`MAX_SITE_VERTICES` vertices in all; names
        unique. Mappings ``{name, kind, polygon[, holes]}`` are accepted and converted.
    margin : float
        Clearance margin [m] (>= 0): a body closer than this to an obstacle is a conflict, and
        the swept-path analysis reports the envelope grown by it (the clearance envelope).
    on_collision : {"stop", "continue"}
        ``"stop"`` (default): a run whose body overlaps an obstacle ends there with status
        ``"collision"`` (docs/corridors.md §3); ``"continue"``: the run goes on through the
        obstacles, for a swept-path analysis of the whole manoeuvre (docs/swept_path.md).
    """

    obstacles: tuple = ()
    margin: float = 0.0
    on_collision: str = "stop"

    def __post_init__(self) -> None:
        obs = self.obstacles
        if isinstance(obs, (str, bytes)) or not hasattr(obs, "__iter__"):
            raise SettingsError(f"Site.obstacles = {_short(obs)} is invalid: give a list of "
                                "obstacles")
        obs = tuple(obs)
        if len(obs) > MAX_OBSTACLES:
            raise SettingsError(f"Site.obstacles has {len(obs)} obstacles: at most "
                                f"{MAX_OBSTACLES} are read (simplify the layout)")
        vertices = count_vertices(obs)  # before building any polygon
        if vertices > MAX_SITE_VERTICES:
            raise SettingsError(f"Site.obstacles have more than {MAX_SITE_VERTICES:,} vertices: "
                                f"at most {MAX_SITE_VERTICES:,} are read (simplify the polygons, "
                                "e.g. with shapely's simplify, or keep only the obstacles near "
                                "the route)")
        built = []
        for i, o in enumerate(obs):
            if isinstance(o, dict):
                unknown = set(o) - {"name", "kind", "polygon", "holes"}
                if unknown:
                    raise SettingsError(f"Site.obstacles[{i}]: unknown key(s) {sorted(unknown)} "
                                        "(expected name, kind, polygon, holes)")
                o = Obstacle(**o)
            if not isinstance(o, Obstacle):
                raise SettingsError(f"Site.obstacles[{i}] = {_short(o)} is invalid: give an "
                                    "Obstacle (name, kind, polygon)")
            built.append(o)
        names = [o.name for o in built]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SettingsError(f"Site.obstacles: name {dup[0]!r} is used more than once: give "
                                "every obstacle its own name")
        object.__setattr__(self, "obstacles", tuple(built))
        m = as_real(self.margin)
        if m is None or not math.isfinite(m) or m < 0 or m > 100:
            raise SettingsError(f"Site.margin = {_short(self.margin)} is invalid: give a "
                                "clearance in metres, 0 <= margin <= 100")
        object.__setattr__(self, "margin", m)
        if self.on_collision not in ON_COLLISION:
            raise SettingsError(f"Site.on_collision = {_short(self.on_collision)} is invalid: "
                                f"choose one of {ON_COLLISION}")

    @property
    def vertex_count(self) -> int:
        """Vertices of all the obstacles' rings."""
        return sum(o.vertex_count for o in self.obstacles)

    def geometries(self) -> list:
        """The obstacles' shapely polygons, in order."""
        return [o.geometry for o in self.obstacles]

    def bounds(self) -> tuple[float, float, float, float] | None:
        """``(xmin, ymin, xmax, ymax)`` of all obstacles [m], None for an empty site."""
        if not self.obstacles:
            return None
        import shapely

        return tuple(float(v) for v in shapely.total_bounds(self.geometries()))
