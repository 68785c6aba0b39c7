"""``plan(scenario, start=, goal=)``: a collision-free route with its cusps, from a start pose to a
goal pose through the scenario's site, and the :class:`Plan` that holds it.

The algorithm, its primitives, its guarantees and its limits are in docs/planning.md.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from trailersim._validate import as_real, checked_replace
from trailersim.errors import SettingsError
from trailersim.geometry import VehicleLayout
from trailersim.model import wrap_angle
from trailersim.paths import Route
from trailersim.planning.collision import SiteChecker, min_clearance
from trailersim.planning.heuristic import GridHeuristic
from trailersim.planning.primitives import SAMPLE_SPACING, hitch_along
from trailersim.planning.search import SearchProblem, lattice_modes, search_first
from trailersim.sim.disturbance import NoDisturbance
from trailersim.sim.scenario import Scenario

__all__ = ["PlannerSettings", "Plan", "Execution", "plan", "STATUSES", "LATTICES"]

#: What a plan's ``status`` can be.
STATUSES = ("ok", "no_path", "timeout")
#: What ``PlannerSettings.lattice`` can be (docs/planning.md §2).
LATTICES = ("auto", "tractor", "trailer")
#: Extent [m] around the start and the goal searched on a site without obstacles.
OPEN_EXTENT = 3.0


def _short(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class PlannerSettings:
    """Settings of the planner; every field checked on construction.

    Attributes
    ----------
    min_radius : float
        Turning radius of P on the corners' arcs [m] (> d/2 for the reference planner).
    transition_length : float
        Arc length of each corner's curvature blend [m] (> 0: the curvature, hence eq. 14's
        hitch angle, continuous).
    heading_bins : int
        Directions of the heading lattice (every corner turns by a multiple of 2π / bins).
    turns : tuple of int
        The corners' turns, in lattice steps (each used left and right, and a straight).
    straight : float
        The straight after each corner [m] (> 0: every primitive may be followed by a cusp).
    position_resolution : float
        Cell of the search's duplicate detection [m].
    hitch_resolution : float
        Cell of a passive trailer's hitch angle in the duplicate detection [rad].
    reverse_cost : float
        Cost of a metre in reverse, in metres forwards (>= 1).
    cusp_cost : float
        Cost of a change of gear [m].
    turn_cost : float
        Cost of a radian of corner [m/rad].
    heuristic_weight : float
        Weight of the cost-to-go (>= 1; above 1 the search is greedier and not optimal).
    shot_distance : float
        Shots to the goal are tried from states this near it (by the heuristic) [m].
    shots_per_state : int
        Most shot candidates checked per state.
    shot_every : int
        Shots are tried from every ``shot_every``-th state expanded (the first included).
    max_nodes : int
        Most states the search creates (its memory bound).
    hitch_limit : float
        Largest |hitch angle| a passive trailer may reach on the route [rad] (below the
        scenario's jackknife angle).
    buffer : float
        Clearance added to the site's margin in the search's checks [m]: the allowance for
        what the bodies do between samples 1 cm apart.
    speed, accel_limit : float
        The route's cruising speed [m/s] and acceleration bound [m/s²] (its speed profile).
    lattice : {"auto", "tractor", "trailer"}
        Which point the primitives move along the route (docs/planning.md §2): ``"tractor"``
        P (the active vehicle's trailer at eq. 14, a passive one's by its constraint),
        ``"trailer"`` the trailer's axle K (one trailer, straight hitches at the start and
        the goal; the tractor by the passive trailer's flat output, driven by the reversing
        cascade). ``"auto"`` (default): the passive vehicle's trailer lattice where it applies
        (else P's); for the active vehicle both lattices searched side by side within the one
        time limit, the first route found kept (``search.search_first``), unless the scenario
        names a controller that tracks P (``corridor``, ``dob``, ...: the tractor's lattice).
    """

    min_radius: float = 0.4
    transition_length: float = 0.2
    heading_bins: int = 16
    turns: tuple = (1, 2, 4)
    straight: float = 0.1
    position_resolution: float = 0.1
    hitch_resolution: float = math.radians(6.0)
    reverse_cost: float = 1.5
    cusp_cost: float = 1.0
    turn_cost: float = 0.05
    heuristic_weight: float = 1.5
    shot_distance: float = 2.5
    shots_per_state: int = 6
    shot_every: int = 4
    max_nodes: int = 200_000
    hitch_limit: float = math.radians(60.0)
    buffer: float = 0.005
    speed: float = 0.15
    accel_limit: float = 0.1
    lattice: str = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.lattice, str) or self.lattice not in LATTICES:
            raise SettingsError(f"PlannerSettings.lattice = {_short(self.lattice)} is invalid: "
                                "give 'auto', 'tractor' or 'trailer'")
        positive = ("min_radius", "transition_length", "straight", "position_resolution",
                    "hitch_resolution", "shot_distance", "speed", "accel_limit", "hitch_limit")
        for name in positive + ("cusp_cost", "turn_cost", "buffer"):
            v = as_real(getattr(self, name))
            low_ok = name not in positive
            if v is None or not math.isfinite(v) or v < 0 or (v == 0 and not low_ok):
                cond = ">= 0" if low_ok else "> 0"
                raise SettingsError(f"PlannerSettings.{name} = {_short(getattr(self, name))} is "
                                    f"invalid: give a finite number {cond}")
            object.__setattr__(self, name, v)
        for name in ("reverse_cost", "heuristic_weight"):
            v = as_real(getattr(self, name))
            if v is None or not math.isfinite(v) or v < 1:
                raise SettingsError(f"PlannerSettings.{name} = {_short(getattr(self, name))} is "
                                    "invalid: give a finite number >= 1")
            object.__setattr__(self, name, v)
        for name, low, high in (("heading_bins", 4, 72), ("shots_per_state", 0, 1000),
                                ("shot_every", 1, 1000), ("max_nodes", 10, 10_000_000)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not low <= v <= high:
                raise SettingsError(f"PlannerSettings.{name} = {_short(v)} is invalid: give an "
                                    f"integer from {low} to {high}")
        turns = self.turns
        if (isinstance(turns, (str, bytes)) or not hasattr(turns, "__iter__")
                or not all(isinstance(k, (int, np.integer)) and not isinstance(k, bool)
                           and 1 <= k < self.heading_bins // 2 for k in turns) or not turns):
            raise SettingsError(f"PlannerSettings.turns = {_short(turns)} is invalid: give "
                                f"integers from 1 to {self.heading_bins // 2 - 1} (lattice "
                                "steps of a corner)")
        object.__setattr__(self, "turns", tuple(int(k) for k in turns))
        if self.hitch_limit >= math.pi / 2:
            raise SettingsError(f"PlannerSettings.hitch_limit = {self.hitch_limit!r} is invalid: "
                                "give an angle below pi/2 rad")

    def replace(self, **changes) -> PlannerSettings:
        """A modified copy (validated)."""
        return checked_replace(self, changes)


@dataclass(frozen=True)
class Execution:
    """A plan driven closed loop (:meth:`Plan.execute`).

    Attributes
    ----------
    status : str
        The run's status (``"ok"``, ``"collision"``, ``"jackknifed"``, ...).
    final_position_error_m : float
        |P − goal| at the end of the run [m].
    final_heading_error_rad : float
        The tractor heading's error from the goal's, wrapped [rad].
    min_clearance_m : float
        The smallest distance of any outline to the site over the run [m].
    result : SimulationResult
    """

    status: str
    final_position_error_m: float
    final_heading_error_rad: float
    min_clearance_m: float
    result: object = field(repr=False, compare=False)

    def to_dict(self) -> dict:
        return {"status": self.status, "final_position_error_m": self.final_position_error_m,
                "final_heading_error_rad": self.final_heading_error_rad,
                "min_clearance_m": (self.min_clearance_m if math.isfinite(self.min_clearance_m)
                                    else None)}


@dataclass(frozen=True, eq=False)
class Plan:
    """The result of :func:`plan`.

    Attributes
    ----------
    status : {"ok", "no_path", "timeout"}
    message : str
        One line: how the search ended.
    route : Route or None
        P's route with its legs' directions and cusps, timed by the route's speed profile.
    planning_time_s : float
        Wall time of the call [s].
    length_m : float
        Length of P's route [m] (0 without one).
    cusps : int
        Changes of gear on the route.
    min_clearance_m : float
        The smallest distance of the planned bodies to the site [m], measured on the polygons
        of :attr:`configurations` (inf without obstacles, nan without a route).
    stats : dict
        The search's own statistics (states expanded and generated, shots tried, ...).
    start, goal : ndarray, shape (3,)
        ``[x, y, phi]`` of P and the tractor heading [m, m, rad].
    start_hitch, goal_hitch : ndarray, shape (N,)
        The hitch angles asked, φ − θ_1, θ_1 − θ_2, … [rad].
    times : ndarray, shape (n,)
        Times along the route at which :attr:`configurations` are given [s] (on a trailer
        route, when the route's reference point is d of arc from K).
    configurations : ndarray, shape (n, 3 + N)
        The planned ``q = [x1, y1, φ, θ_1 … θ_N]`` along the route (P on the route and the carts
        as the primitives place them; on a trailer route K on it and the tractor by flatness;
        docs/planning.md §2).
    """

    status: str
    message: str
    route: Route | None
    planning_time_s: float
    length_m: float
    cusps: int
    min_clearance_m: float
    stats: dict
    start: np.ndarray
    goal: np.ndarray
    start_hitch: np.ndarray
    goal_hitch: np.ndarray
    times: np.ndarray
    configurations: np.ndarray
    base: Scenario = field(repr=False)
    settings: PlannerSettings = field(repr=False)
    #: How the lattice moved the vehicle (``search.MODES``): ``"steered"`` (P on the route, the
    #: carts at eq. 14), ``"trailer"`` (one trailer, passive or steered as a passive axle: the
    #: route is the path of its trailer axle K, with every run's ends at P) or
    #: ``"integrated"`` (P on the route, the carts by their constraints).
    mode: str = "steered"

    @property
    def lattice(self) -> str:
        """The lattice that planned the route: ``"trailer"`` (K on the route) or ``"tractor"``
        (P on it)."""
        return "trailer" if self.mode == "trailer" else "tractor"

    @property
    def steered(self) -> bool:
        return bool(self.base.model.steered_trailer)

    def controller(self):
        """The :class:`~trailersim.control.registry.ControllerSpec` that drives the route: the
        base scenario's, except on a ``"trailer"`` route, which only the reversing cascade
        tracks (it steers K onto the route, in both gears; on the active vehicle with the
        trailer commanded as a passive axle moves, w2 = v sin(φ − θ) / d): ``hitch_cascade``
        (the base's settings when it is already that kind) with ``hitch_rate_feedforward`` on
        (the planned hitch ramps along every corner's blend), over the base's sliding-mode
        layer."""
        from trailersim.control.registry import ControllerSpec
        from trailersim.control.reversing import HitchCascadeSettings

        spec = self.base.controller
        if self.mode != "trailer":
            return spec
        own = spec.settings if spec.kind == "hitch_cascade" else None
        settings = (own if own is not None else HitchCascadeSettings()).replace(
            hitch_rate_feedforward=True)
        return ControllerSpec("hitch_cascade", settings, smc=spec.smc)

    def scenario(self) -> Scenario:
        """A scenario that tracks the route: the base scenario with the route as its path, the
        paper's reference planner (eq. 14 through the cusps), no disturbance, the start as the
        initial state, at rest, and :meth:`controller`: the base scenario's (by default the
        paper's cascade, which tracks P in both gears, where a steered trailer holds eq. 14's
        hitch as planned), the reversing cascade for the passive vehicle's trailer route
        (docs/planning.md §6).

        Raises
        ------
        SettingsError
            When the plan has no route.
        """
        if self.route is None:
            raise SettingsError(f"Plan.scenario(): the plan has no route (status "
                                f"{self.status!r}: {self.message})")
        # the reference starts straight: the start's hitches as initial heading errors
        e_theta = tuple(float(v) for v in wrap_angle(-np.cumsum(self.start_hitch)))
        return self.base.replace(path=self.route, planner="paper",
                                 duration=float(self.route.duration),
                                 initial_error=(0.0, 0.0, 0.0, *e_theta),
                                 initial_velocity="rest", disturbance=NoDisturbance(),
                                 controller=self.controller())

    def execute(self, engine: str = "auto") -> Execution:
        """Drive :meth:`scenario` closed loop (:func:`trailersim.simulate`) and measure the end."""
        from trailersim.sim import simulate

        sc = self.scenario()
        res = simulate(sc, engine=engine)
        q = np.asarray(res.q)[-1]
        clearance = min_clearance(sc.site, VehicleLayout.for_scenario(sc), np.asarray(res.q)[::10])
        return Execution(str(res.status), float(math.hypot(q[0] - self.goal[0],
                                                           q[1] - self.goal[1])),
                         float(wrap_angle(q[2] - self.goal[2])), clearance, res)

    def to_dict(self) -> dict:
        """The plan's fields as plain data (the route as its scenario-file table)."""
        route = None
        if self.route is not None:
            r = self.route
            route = {"kind": "route", "points": [list(p) for p in r.points],
                     "directions": list(r.directions or ()), "speed": r.speed,
                     "min_radius": r.min_radius, "transition_length": r.transition_length,
                     "accel_limit": r.accel_limit, "duration_s": float(r.duration)}
        return {"status": self.status, "message": self.message,
                "planning_time_s": self.planning_time_s, "length_m": self.length_m,
                "cusps": self.cusps,
                "min_clearance_m": (None if not math.isfinite(self.min_clearance_m)
                                    else self.min_clearance_m),
                "start": self.start.tolist(), "goal": self.goal.tolist(),
                "start_hitch": self.start_hitch.tolist(),
                "goal_hitch": self.goal_hitch.tolist(),
                "vehicle": self.base.vehicle_name if hasattr(self.base, "vehicle_name")
                else str(self.base.vehicle),
                "mode": self.mode, "lattice": self.lattice,
                "controller": self.controller().kind,
                "stats": self.stats, "route": route}

    def to_json(self, **kwargs) -> str:
        """:meth:`to_dict` as JSON text."""
        return json.dumps(self.to_dict(), **{"indent": 2, **kwargs})


# ---------------------------------------------------------------------------------------------
# input checks


def _pose(name: str, value) -> np.ndarray:
    try:
        bad = isinstance(value, (str, bytes)) or len(value) != 3
    except TypeError:
        bad = True
    vals = None if bad else [as_real(v) for v in value]
    if bad or any(v is None or not math.isfinite(v) for v in vals):
        raise SettingsError(f"plan: {name} = {_short(value)} is invalid: give three finite "
                            "numbers [x, y, phi] (P [m] and the tractor heading [rad])")
    return np.array(vals, dtype=float)


def _angles(name: str, value, n: int, limit: float) -> np.ndarray:
    """``n`` hitch angles: one number (every cart's) or one per cart."""
    if np.ndim(value) == 0:
        value = [value] * n
    try:
        vals = [as_real(v) for v in value] if len(value) == n else None
    except TypeError:
        vals = None
    if vals is None or any(v is None or not math.isfinite(v) or abs(v) >= limit for v in vals):
        raise SettingsError(f"plan: {name} = {_short(value)} is invalid: give {n} hitch "
                            f"angle(s) phi - theta_1, theta_1 - theta_2, ... [rad], each of "
                            f"magnitude below {limit:.4g}")
    return np.array(vals, dtype=float)


def _extent(scenario, start, goal):
    pts = np.array([start[:2], goal[:2]])
    bounds = scenario.site.bounds() if scenario.site is not None else None
    if bounds is None:
        lo, hi = pts.min(axis=0) - OPEN_EXTENT, pts.max(axis=0) + OPEN_EXTENT
        return (lo[0], lo[1], hi[0], hi[1])
    return bounds


def _pose_clear(name: str, checker: SiteChecker, q: np.ndarray, site) -> None:
    """Refuse a start or goal whose bodies overlap the site or come within its margin."""
    import shapely

    if site is None or not site.obstacles:
        return
    placed = checker.layout.place(q[None, :])
    for outline, corners in placed.items():
        poly = shapely.polygons(corners[0])
        for o in site.obstacles:
            dist = shapely.distance(poly, o.geometry)
            if shapely.intersects(poly, o.geometry) and not shapely.touches(poly, o.geometry):
                raise SettingsError(
                    f"plan: {name} = {_short(np.round(q[:3], 4).tolist())}: the {outline} "
                    f"outline overlaps {o.kind} {o.name!r}: move the {name} pose off the site")
            if dist < site.margin:
                raise SettingsError(
                    f"plan: {name} = {_short(np.round(q[:3], 4).tolist())}: the {outline} "
                    f"outline is {dist:.4f} m from {o.kind} {o.name!r}, within the site's "
                    f"margin {site.margin:g} m: move the {name} pose or lower the margin")


# ---------------------------------------------------------------------------------------------


def plan(scenario: Scenario, start, goal, *, start_hitch=0.0,
         goal_hitch=0.0, goal_tolerance=(0.02, 0.035), time_limit: float = 10.0,
         settings: PlannerSettings | None = None, smooth: bool = False) -> Plan:
    """Plan a collision-free route from ``start`` to ``goal`` through ``scenario``'s site.

    Parameters
    ----------
    scenario : Scenario
        Supplies the vehicle (one trailer, steered or passive), its outlines, the site and its
        margin, and everything of the run that tracks the plan (:meth:`Plan.scenario`).
    start, goal : array_like, shape (3,)
        ``[x, y, phi]``: P [m] and the tractor heading [rad].
    start_hitch, goal_hitch : float or sequence of float
        Hitch angles φ − θ_1, θ_1 − θ_2, … [rad], one per cart (a number: every cart's; default
        straight). A steered train's route reaches the goal straight (eq. 14 on the final
        straight), so ``goal_hitch`` must be 0 for it.
    goal_tolerance : (float, float)
        Position [m] and angle [rad] within which a state of the search counts as the goal (a
        shot reaches it exactly).
    time_limit : float
        Wall-time bound of the call [s], > 0, not counting the first call's loading (or, with
        a stale cache, compiling) of the compiled kernels in a process.
    settings : PlannerSettings, optional
    smooth : bool
        Smooth the route found (``planning.smoothing``: its corners' turns and straights
        optimised with CasADi within the clearance, checked exactly; the optional extra
        ``smooth``), within what is left of ``time_limit``. Not for the lattice that integrates
        a passive trailer (a bent start or goal hitch, a passive train), which is returned as
        found.

    Returns
    -------
    Plan
        ``status`` ``"ok"`` with a route, ``"no_path"`` or ``"timeout"`` (never raised).

    Raises
    ------
    SettingsError
        One line naming the field, the value and the fix, before any search: poses that are
        not three finite numbers, a start or goal whose bodies overlap the site (or keep less
        than its margin), a goal outside the site's extent, a non-positive time limit, a
        steered vehicle asked to end with its hitches bent.
    """
    t0 = time.perf_counter()
    if not isinstance(scenario, Scenario):
        raise SettingsError(f"plan: scenario = {_short(scenario)} is invalid: give a "
                            "trailersim.Scenario (its vehicle, geometry and site)")
    st = PlannerSettings() if settings is None else settings
    if not isinstance(st, PlannerSettings):
        raise SettingsError(f"plan: settings = {_short(settings)} is invalid: give "
                            "PlannerSettings")
    tl = as_real(time_limit)
    if tl is None or not math.isfinite(tl) or tl <= 0:
        raise SettingsError(f"plan: time_limit = {_short(time_limit)} is invalid: give a "
                            "finite number of seconds > 0")
    if not isinstance(smooth, (bool, np.bool_)):
        raise SettingsError(f"plan: smooth = {_short(smooth)} is invalid: give true or false")
    if smooth:
        from trailersim.planning.smoothing import casadi_module

        casadi_module()  # a missing extra is refused before any search
    start, goal = _pose("start", start), _pose("goal", goal)
    model = scenario.model
    n = model.n_trailers
    steered = bool(model.steered_trailer)
    limit = min(st.hitch_limit, scenario.jackknife_angle)
    start_hitch = _angles("start_hitch", start_hitch, n, limit)
    goal_hitch = _angles("goal_hitch", goal_hitch, n, limit)
    if steered and np.any(goal_hitch != 0.0):
        raise SettingsError(f"plan: goal_hitch = {goal_hitch.tolist()} is invalid for steered "
                            "carts: the route ends on a straight, where eq. 14 holds every "
                            "hitch at 0 (give 0)")
    modes = lattice_modes(st.lattice, steered, n, start_hitch, goal_hitch,
                          scenario.controller.kind)
    try:
        tol = tuple(float(as_real(v)) for v in goal_tolerance)
    except (TypeError, ValueError):
        tol = ()
    if len(tol) != 2 or not all(math.isfinite(v) and v > 0 for v in tol):
        raise SettingsError(f"plan: goal_tolerance = {_short(goal_tolerance)} is invalid: give "
                            "[metres, radians], both finite and > 0")
    d = np.array(model.hitch_lengths, dtype=float)
    if st.min_radius <= d.max() / 2:
        raise SettingsError(f"PlannerSettings.min_radius = {st.min_radius:g} m is invalid for "
                            "this vehicle: eq. 14 needs a turning radius above d/2 = "
                            f"{d.max() / 2:g} m")
    extent = _extent(scenario, start, goal)
    x0, y0, x1, y1 = extent
    for name, p in (("start", start), ("goal", goal)):
        if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
            raise SettingsError(
                f"plan: {name} = {_short(np.round(p, 4).tolist())} is outside the site's extent "
                f"x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] m: give a pose inside it")
    layout = VehicleLayout.for_scenario(scenario)
    checker = SiteChecker(scenario.site, layout, extent, buffer=st.buffer)
    q_start = np.array([*start, *(start[2] - np.cumsum(start_hitch))])
    q_goal = np.array([*goal, *(goal[2] - np.cumsum(goal_hitch))])
    _pose_clear("start", checker, q_start, scenario.site)
    _pose_clear("goal", checker, q_goal, scenario.site)

    g = scenario.vehicle_geometry
    from trailersim.planning._kernels import warm

    loading = warm()  # the compiled kernels, once per process: not part of the time limit
    problems = []
    for mode in modes:
        if mode == "trailer":  # the lattice moves K, P is d ahead of it on the straight ends
            lead = float(d[0])
            start_r = start - np.array([lead * math.cos(start[2]), lead * math.sin(start[2]),
                                        0.0])
            goal_r = goal - np.array([lead * math.cos(goal[2]), lead * math.sin(goal[2]), 0.0])
            reach = min(g.trailer_rear, g.trailer_front, g.trailer_width / 2.0) + checker.margin
        else:
            start_r, goal_r = start, goal
            reach = min(g.tractor_rear, g.tractor_front, g.tractor_width / 2.0) + checker.margin
        heuristic = GridHeuristic(scenario.site, extent, goal_r[:2], reach)
        problems.append(SearchProblem(start=start_r, start_hitch=start_hitch, goal=goal_r,
                                      goal_hitch=goal_hitch, settings=st, checker=checker,
                                      heuristic=heuristic, d=d, mode=mode, jackknife=limit,
                                      tolerance=tol, deadline=t0 + loading + tl))
    which, results = search_first(problems)
    problem, found, mode = problems[which], results[which], modes[which]
    start_r = problem.start
    found.stats["kernel_loading_s"] = loading
    if len(modes) > 1:  # what each lattice's search did
        found.stats["lattices"] = {
            ("trailer" if m == "trailer" else "tractor"):
            ({"status": "stopped", "message": "another lattice found a route first"}
             if r is None else {"status": r.status, "expanded": r.stats.get("expanded", 0)})
            for m, r in zip(modes, results, strict=True)}
        if found.status != "ok":
            found.message = "; ".join(
                f"{'trailer' if m == 'trailer' else 'tractor'} lattice: {r.message}"
                for m, r in zip(modes, results, strict=True))
    empty = np.zeros((0, 3 + n))
    if found.status != "ok":
        return Plan(found.status, found.message, None, time.perf_counter() - t0, 0.0, 0,
                    math.nan, found.stats, start, goal, start_hitch, goal_hitch,
                    np.zeros(0), empty, scenario, st, mode)
    chain = found.primitives
    if smooth:
        from trailersim.planning.smoothing import smooth_chain

        found.stats["unsmoothed_length_m"] = float(_route(chain, start_r, st,
                                                          problem.lead).length)
        chain, info = smooth_chain(problem, found.expander, chain, deadline=problem.deadline)
        found.stats["smoothing"] = info
        if info["accepted"]:
            found.message += (f"; smoothed in {info['accepted']} of {info['rounds']} rounds, "
                              f"cost {info['cost_before']:.3f} -> {info['cost_after']:.3f}")
    route = _route(chain, start_r, st, problem.lead, goal)
    if mode == "trailer":
        times, q = trailer_route_configurations(route, float(d[0]))
    else:
        times, q = route_configurations(route, d, steered, start_hitch)
    clearance = min_clearance(scenario.site, layout, q, checker)
    status, message = "ok", found.message
    if scenario.site is not None and clearance < scenario.site.margin:
        status = "no_path"
        message = (f"the route found keeps {clearance:.4f} m from the site on its dense "
                   f"samples, less than the margin {scenario.site.margin:g} m (raise "
                   "PlannerSettings.buffer)")
    cusps = sum(1 for a, b in zip(route.directions or (), (route.directions or ())[1:],
                                  strict=False) if a != b)
    return Plan(status, message, route if status == "ok" else None, time.perf_counter() - t0,
                float(route.length), cusps, clearance, found.stats, start, goal, start_hitch,
                goal_hitch, times, q, scenario, st, mode)


def _route(chain, start: np.ndarray, st: PlannerSettings, lead: float = 0.0,
           goal: np.ndarray | None = None) -> Route:
    """The primitives ``[(Primitive, start pose of R)]`` written as one route: a waypoint at each
    corner's meeting of its legs, one at each cusp and the ends. ``lead`` > 0 ("trailer" mode,
    R = K): the cusps and the ends are P's, ``lead`` ahead of K along the straight there.
    ``goal`` (P's): the last point, where the chain ends at it to rounding (a smoothed chain
    reaches it to the optimiser's tolerance, about 1e-10 m)."""

    def end(pos, phi):
        return pos + lead * np.array([math.cos(phi), math.sin(phi)])

    pos, phi = np.array(start[:2], dtype=float), float(start[2])
    pts = [end(pos, phi)]
    dirs: list[str] = []
    last_gear = None
    for prim, _pose0 in chain:
        gear = prim.gear
        psi = phi + (0.0 if gear > 0 else math.pi)
        if last_gear is not None and gear != last_gear:
            pts.append(end(pos, phi))
            dirs.append("forward" if last_gear > 0 else "reverse")
        if prim.delta != 0.0:
            pts.append(pos + prim.setback * np.array([math.cos(psi), math.sin(psi)]))
            dirs.append("forward" if gear > 0 else "reverse")
        c, s = math.cos(psi), math.sin(psi)
        ex, ey = prim.end[0], prim.end[1]
        pos = pos + np.array([c * ex - s * ey, s * ex + c * ey])
        phi += prim.delta
        last_gear = gear
    last = end(pos, phi)
    if goal is not None and np.hypot(*(last - goal[:2])) < 1e-6:
        last = np.array(goal[:2], dtype=float)
    pts.append(last)
    dirs.append("forward" if last_gear > 0 else "reverse")
    return Route(tuple(map(tuple, pts)), speed=st.speed, min_radius=st.min_radius,
                 accel_limit=st.accel_limit, directions=tuple(dirs),
                 transition_length=st.transition_length)


def route_configurations(route: Route, d, steered: bool, start_hitch=0.0,
                         spacing: float = SAMPLE_SPACING / 2):
    """The planned configurations along ``route``: P on it, the tractor on its heading, the
    carts as docs/planning.md §2 places them (eq. 14's hitches for steered carts, the no-slip
    constraints integrated from ``start_hitch`` for passive ones), at most ``spacing`` metres
    of route apart. ``d``: the hitch lengths. Returns ``(times (n,), q (n, 3 + N))``."""
    dd = np.atleast_1d(np.asarray(d, dtype=float))
    n = max(int(math.ceil(route.length / spacing)), 2) + 1
    t_dense = np.linspace(0.0, float(route.duration), 20 * n)
    s_dense = route.arc_length(t_dense)
    t = np.interp(np.linspace(0.0, float(route.length), n), s_dense, t_dense)
    t[0], t[-1] = 0.0, float(route.duration)
    xy = route.evaluate(t)[:, 0, :]
    phi = route.heading(t)
    gear = route.direction(t)
    kappa = route.curvature(t)
    ds = np.concatenate([[0.0], np.diff(route.arc_length(t))])
    if steered:
        psi = hitch_along(kappa, ds, gear, dd, True)
    else:  # sample by sample, each step in the gear of the leg being driven
        psi = np.empty((n, dd.size))
        psi[0] = np.broadcast_to(np.asarray(start_hitch, dtype=float), dd.shape)
        for i in range(1, n):
            psi[i] = hitch_along(kappa[i - 1:i + 1], ds[i - 1:i + 1], gear[i], dd, False,
                                 psi[i - 1])[-1]
    return t, np.column_stack([xy, phi, phi[:, None] - np.cumsum(psi, axis=1)])


def trailer_route_configurations(route: Route, d: float, spacing: float = SAMPLE_SPACING / 2):
    """The planned configurations of a ``"trailer"`` route (docs/planning.md §2): K on the
    route's geometry, ``d`` behind P's reference point along a forward run and ``d`` ahead of it
    along a reverse one (on the line beyond a run's end where that is beyond the route), the
    tractor by flatness (``P = K + d (cos θ, sin θ)``, ``β = arctan(d c)``). P at most
    ``spacing`` apart. Returns ``(times (n,), q (n, 4))``: ``times`` when the route's reference
    point is ``d`` of arc from K's."""
    d = float(d)
    stops = np.asarray(route.stop_times, dtype=float)
    T = float(route.duration)
    bounds = np.unique(np.concatenate([[0.0], stops[(stops > 0.0) & (stops < T)], [T]]))
    kmax = 1.0 / route.min_radius
    step = spacing / math.sqrt(1.0 + (d * kmax) ** 2)  # P runs up to this much faster than K
    out_t, out_q = [], []
    for ta, tb in zip(bounds[:-1], bounds[1:], strict=True):
        tm = 0.5 * (ta + tb)
        g = float(route.direction(tm))
        t_dense = np.linspace(ta, tb, 4000)
        s_dense = route.arc_length(t_dense)
        Sa, Sb = float(s_dense[0]), float(s_dense[-1])
        n = max(int(math.ceil((Sb - Sa) / step)), 2) + 1
        S_p = np.linspace(Sa, Sb, n)                      # P's reference point on the run
        S_k = S_p - g * d                                 # K's foot, before it on the run
        t_p = np.interp(S_p, s_dense, t_dense)
        inside = (S_k >= Sa) & (S_k <= Sb)
        t_k = np.interp(np.clip(S_k, Sa, Sb), s_dense, t_dense)
        xy = route.evaluate(t_k)[:, 0, :]
        theta = route.heading(t_k)
        c = np.where(inside, g * route.curvature(t_k), 0.0)
        # beyond the run (the first d of a forward run, the last d of a reverse one): on the
        # line through its end along the motion
        beyond = ~inside
        if np.any(beyond):
            m = theta[beyond] + (0.0 if g > 0 else math.pi)
            over = np.where(S_k[beyond] < Sa, S_k[beyond] - Sa, S_k[beyond] - Sb)
            xy[beyond] += over[:, None] * np.column_stack([np.cos(m), np.sin(m)])
        beta = np.arctan(d * c)
        p = xy + d * np.column_stack([np.cos(theta), np.sin(theta)])
        q = np.column_stack([p, theta + beta, theta])
        if out_q:
            t_p, q = t_p[1:], q[1:]
        out_t.append(t_p)
        out_q.append(q)
    return np.concatenate(out_t), np.vstack(out_q)
