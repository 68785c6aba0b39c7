"""One edit's answer: the scenario a page sent, checked as a file is, run, and drawn as plain data.

:func:`run_scene` takes the fields of a scenario file (as the page holds them: a dict of TOML
types, never code), builds the scenario with the file reader's checks
(:func:`trailersim.files.scenario_from_dict`, after :func:`~trailersim.files.check_self_contained`:
a page's scenario names no file of the server), runs it (:func:`trailersim.simulate`), and
returns what the page draws and shows, JSON-ready and bounded in size whatever the run:

- ``status`` and ``message`` (the run's), ``warnings`` (a run past its path's end, ...);
- ``route``: the reference path of P, ``trail`` / ``trailer_trail``: where P and the last cart's
  K went (at most :data:`MAX_POLYLINE` points each);
- ``envelopes``: each body's swept envelope, and the wheels' together
  (:func:`trailersim.analysis.swept.swept_path`, the same analysis as the report's), as polygons
  of at most :data:`MAX_ENVELOPE_VERTICES` vertices in all (simplified for drawing only: the
  numbers come from the exact analysis);
- ``clearance``: the smallest clearance with its time, outline, obstacle and the two nearest
  points; ``conflicts``: each with where the envelope enters the obstacle's margin;
- ``indices``: the measures the report shows (:data:`trailersim.output.html_report.RUN_MEASURES`)
  and the ``swept.*`` / ``site.*`` numbers;
- ``frames``: every outline's corners at up to :data:`MAX_FRAMES` instants, for the time slider;
- ``start``: the run's start pose (P and the tractor heading; the hitch angles), where a planned
  route begins.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping

import numpy as np

__all__ = ["run_scene", "plan_scene", "scenario_of", "Cancelled", "MAX_FRAMES", "MAX_POLYLINE",
           "MAX_ENVELOPE_VERTICES", "MAX_CONFLICTS", "MAX_PLAN_SECONDS"]

#: Instants of the time slider (the bodies' corners at each).
MAX_FRAMES = 400
#: Points of each drawn polyline (route, trails).
MAX_POLYLINE = 2000
#: Vertices of the drawn envelopes, together.
MAX_ENVELOPE_VERTICES = 20_000
#: Conflicts listed (a run with more says how many there were).
MAX_CONFLICTS = 100
#: Longest search of "plan to here" [s] (the planner's own time_limit, bounded).
MAX_PLAN_SECONDS = 10.0
#: Coordinates are sent to 10 µm.
_DIGITS = 5


class Cancelled(Exception):
    """The edit was superseded while it ran: the run stopped early, its answer is not wanted."""


def scenario_of(data, source: str = "scenario"):
    """The :class:`~trailersim.Scenario` of a page's scenario fields, checked as a file's.

    Raises
    ------
    ScenarioFileError
        One line per problem, naming ``source``, the key, the value and what is expected.
    """
    from trailersim.files import check_self_contained, scenario_from_dict

    check_self_contained(data, source)
    return scenario_from_dict(data, source=source)


def _number(x):
    """A JSON number, or the text of one that JSON has not (nan, inf)."""
    x = float(x)
    return x if math.isfinite(x) else str(x)


def _plain(obj):
    """JSON-ready: floats finite or as text, numpy scalars as Python's, tuples as lists."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _number(obj)
    return obj


def _coords(a: np.ndarray) -> list:
    """Coordinates to 10 µm, non-finite ones as null (a gap in a plotly line)."""
    a = np.round(np.asarray(a, dtype=float), _DIGITS)
    if np.all(np.isfinite(a)):
        return a.tolist()
    obj = a.astype(object)
    obj[~np.isfinite(a)] = None
    return obj.tolist()


def _every(n: int, most: int) -> np.ndarray:
    """At most ``most`` indices of ``range(n)``, evenly spread, the first and last included."""
    if n <= most:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, most).round().astype(int))


def _polyline(xy: np.ndarray) -> list:
    return _coords(xy[_every(len(xy), MAX_POLYLINE)])


def _polygons(geom) -> list:
    """A shapely (multi)polygon as ``[[exterior, *holes], ...]``, each ring ``[[x, y], ...]``."""
    if geom is None or geom.is_empty:
        return []
    parts = getattr(geom, "geoms", [geom])
    out = []
    for p in parts:
        if p.geom_type != "Polygon" or p.is_empty:
            continue
        out.append([_coords(np.asarray(p.exterior.coords))]
                   + [_coords(np.asarray(r.coords)) for r in p.interiors])
    return out


def _vertices(geom) -> int:
    import shapely

    return int(shapely.get_num_coordinates(geom))


def _drawable(geoms: dict) -> dict:
    """The geometries as polygons (:func:`_polygons`), simplified for drawing until they hold at
    most :data:`MAX_ENVELOPE_VERTICES` vertices together (the tolerance from 0.5 mm, quadrupled
    each time), and the tolerance used [m]."""
    tol = 5e-4
    out = {k: g.simplify(tol) for k, g in geoms.items()}
    while sum(_vertices(g) for g in out.values()) > MAX_ENVELOPE_VERTICES and tol < 1e3:
        tol *= 4
        out = {k: g.simplify(tol) for k, g in geoms.items()}
    return {k: _polygons(g) for k, g in out.items()}, tol


def _indices(metrics: dict) -> list[dict]:
    from trailersim.output.html_report import RUN_MEASURES
    from trailersim.output.read import flatten, get_dotted

    rows = [{"key": key, "label": label, "value": _plain(get_dotted(metrics, key))}
            for key, label in RUN_MEASURES if get_dotted(metrics, key) is not None]
    flat = flatten({k: metrics[k] for k in ("swept", "site") if k in metrics})
    rows += [{"key": k, "label": k, "value": _plain(v)} for k, v in flat.items()
             if not k.startswith("site.conflicts")]
    return rows


def _start(result) -> dict:
    q = np.asarray(result.q_ref[0], dtype=float)
    hitches = -np.diff(q[2:])  # φ − θ1, θ1 − θ2, …
    return {"pose": _plain(q[:3].tolist()), "hitch": _plain(hitches.tolist())}


def _frames(result, layout) -> dict:
    from trailersim.analysis.sampling import configurations

    q = configurations(result.q, layout)
    rows = _every(len(q), MAX_FRAMES)
    placed = layout.place(q[rows])
    return {"t": _coords(np.asarray(result.t)[rows]), "bodies": list(layout.bodies),
            "outlines": {name: _coords(c) for name, c in placed.items()}}


def _conflicts(clearance, site, sp) -> list[dict]:
    import shapely

    obstacles = {o.name: o for o in site.obstacles}
    out = []
    for c in clearance.conflicts[:MAX_CONFLICTS]:
        zone = obstacles[c.obstacle].geometry
        if clearance.margin > 0:
            zone = zone.buffer(clearance.margin)
        area = shapely.intersection(sp.outlines[c.outline], zone)
        drawn, _ = _drawable({"area": area})
        out.append({**_plain(c.to_dict()), "polygons": drawn["area"]})
    return out


def run_scene(data, source: str = "scenario", cancelled=None) -> dict:
    """Check, run and draw a page's scenario (module docstring).

    ``cancelled()``, when given, is asked during the run (at its progress reports, at most every
    0.5 s of wall time) and between its stages; when it says True the work stops with
    :class:`Cancelled` (a newer edit supersedes this one).

    Raises
    ------
    ScenarioFileError
        For a scenario the file reader refuses, or one the run refuses before its first step
        (a path the reference planner cannot follow, a controller that cannot be built): one
        line naming ``source`` and the key.
    """
    from trailersim.analysis.metrics import compute_metrics
    from trailersim.analysis.swept import swept_path
    from trailersim.errors import PathError, ScenarioFileError, TrailersimError
    from trailersim.geometry import VehicleLayout
    from trailersim.sim import simulate

    def check(*_):
        if cancelled is not None and cancelled():
            raise Cancelled

    t0 = time.perf_counter()
    scenario = scenario_of(data, source)
    check()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = simulate(scenario, progress=check if cancelled is not None else None)
        except PathError as exc:
            raise ScenarioFileError(f"{source}: path: {exc}") from None
        except TrailersimError as exc:
            raise ScenarioFileError(f"{source}: {exc}") from None
    t_run = time.perf_counter()
    check()
    layout = VehicleLayout.for_scenario(scenario)
    finite = bool(np.all(np.isfinite(result.q))) and result.t.size >= 2
    sp = swept_path(result) if finite else None
    check()
    metrics = compute_metrics(result, swept_path=sp)
    out = {
        "status": result.status,
        "message": result.message,
        "warnings": sorted({" ".join(str(w.message).split()) for w in caught}),
        "duration_s": _number(result.t[-1]),
        "route": _polyline(np.asarray(result.q_ref)[:, :2]),
        "trail": _polyline(np.asarray(result.q)[:, :2]),
        "trailer_trail": _polyline(np.asarray(result.trailer)),
        "indices": _indices(metrics),
        "notes": list(metrics.get("notes", [])),
        "frames": _frames(result, layout) if finite else None,
        "start": _start(result),
        "envelopes": {}, "clearance": None, "conflicts": [], "conflict_count": 0,
    }
    if sp is not None:
        bodies = {b: sp.outlines[b] for b in sp.bodies}
        import shapely

        wheels = [g for n, g in sp.outlines.items() if n not in sp.bodies]
        if wheels:
            bodies["wheels"] = shapely.union_all(wheels)
        out["envelopes"], out["envelope_tolerance_m"] = _drawable(bodies)
        c = sp.clearance
        if c is not None:
            out["clearance"] = {"value_m": _number(c.min_clearance), "t_s": _number(c.t),
                                "outline": c.outline, "obstacle": c.obstacle,
                                "vehicle_point": _plain(c.vehicle_point),
                                "site_point": _plain(c.site_point),
                                "margin_m": _number(c.margin)}
            out["conflicts"] = _conflicts(c, scenario.site, sp)
            out["conflict_count"] = len(c.conflicts)
    out["compute_s"] = {"run": t_run - t0, "total": time.perf_counter() - t0}
    return out


def plan_scene(data, goal, time_limit: float = 5.0, source: str = "scenario",
               cancelled=None) -> dict:
    """"Plan to here": a route from the scenario's start (:func:`run_scene`'s ``start``: where its
    reference begins) to ``goal`` = ``[x, y, phi]`` through its site (:func:`trailersim.plan`,
    bounded by ``time_limit`` <= :data:`MAX_PLAN_SECONDS`), and the scenario that tracks it as
    a page's scenario fields (:meth:`trailersim.planning.Plan.scenario`).

    Returns
    -------
    dict
        ``status`` (the plan's: ``ok``, ``no_path``, ``timeout``), ``message``, and with a route
        ``scenario`` (the fields of the planned scenario), ``length_m``, ``cusps``,
        ``planning_time_s``.

    Raises
    ------
    ScenarioFileError
        For a scenario or a request the checks refuse, before any search.
    """
    from trailersim.errors import ScenarioFileError, TrailersimError
    from trailersim.files import scenario_to_dict
    from trailersim.planning import plan

    scenario = scenario_of(data, source)
    if cancelled is not None and cancelled():  # (the search itself is bounded by time_limit)
        raise Cancelled
    if not (isinstance(time_limit, (int, float)) and not isinstance(time_limit, bool)
            and 0 < time_limit <= MAX_PLAN_SECONDS):
        raise ScenarioFileError(f"{source}: plan time_limit = {time_limit!r} is invalid: give "
                                f"a number of seconds in (0, {MAX_PLAN_SECONDS:g}]")
    try:
        ref = scenario.make_reference()
        s0 = ref.at(0.0)
        start = [float(s0.x), float(s0.y), float(s0.phi)]
        # every cart's heading (a train's reference state has them as ``thetas``)
        theta = np.atleast_1d(np.asarray(s0.thetas if hasattr(s0, "thetas") else s0.theta,
                                         dtype=float))
        hitch = (-np.diff(np.concatenate([[start[2]], theta]))).tolist()
        p = plan(scenario, start, goal, start_hitch=hitch, time_limit=float(time_limit))
        out = {"status": p.status, "message": p.message, "planning_time_s": p.planning_time_s}
        if p.route is not None:
            out.update(scenario=_plain(scenario_to_dict(p.scenario())), length_m=p.length_m,
                       cusps=p.cusps)
    except TrailersimError as exc:
        raise ScenarioFileError(f"{source}: plan: {exc}") from None
    return _plain(out)
