"""The search: hybrid A* over route primitives, forwards and in reverse, with shots to the goal.

States are P's position, the tractor's heading on a lattice of ``heading_bins`` directions
(every primitive turns by a whole number of them), the gear of the last primitive and, for a
passive trailer, its hitch angle. A state is kept per cell of ``position_resolution`` (and of
``hitch_resolution``) and heading: the cheapest to reach it (hybrid A*, Dolgov et al. 2010).
Expansions try every primitive in both gears; a change of gear pays ``cusp_cost``, reverse
metres ``reverse_cost`` each. The cost-to-go is the grid distance of
:class:`~trailersim.planning.heuristic.GridHeuristic`, weighted by ``heuristic_weight``.

**Shots.** From a popped state within ``shot_distance`` of the goal (by the heuristic), the
search tries to reach the goal pose *exactly* with one corner (the lines through the state and
the goal along their headings meet) or two (through an intermediate heading of the lattice), in
either gear, each the same corner curve as the primitives; the first clear one ends the search
(as Reeds–Shepp shots do in Dolgov's planner, with the route's own curves).

The search stops at the goal (a shot, or a state within the goal tolerance), when the queue is
empty (``no_path``), at ``max_nodes`` states (``no_path``, reported as capped) or at the time
limit (``timeout``).

**The lattice's point R.** The primitives move a point R of the vehicle along route corners: P
(``mode`` ``"steered"``, the trailer at eq. 14, and ``"integrated"``, the trailer by its constraint)
or the trailer axle K (``"trailer"``, one trailer by the passive trailer's flat output,
:func:`~trailersim.planning.primitives.trailer_along`; the active vehicle's trailer then moves
as a passive axle). States, shots and the heuristic are R's; :func:`search_first` runs the
searches of several lattices side by side.
In ``"trailer"`` mode the route the vehicle drives is K's path with every run's ends at P, which
the reversing cascade tracks (docs/planning.md §2): that needs K straight over the first ``d``
of every forward run and the last ``d`` of every reverse run, which the state carries (the
straight still owed, or the straight driven, in the run; :func:`advance`).
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field

import numpy as np

from trailersim.errors import SettingsError
from trailersim.model import wrap_angle
from trailersim.planning.primitives import (
    Primitive,
    along,
    corner_shape,
    hitch_along,
    trailer_along,
)

__all__ = ["SearchProblem", "SearchResult", "search", "search_first", "lattice_modes", "advance",
           "MODES"]

#: The lattice's modes (see the module's text).
MODES = ("steered", "integrated", "trailer")


def lattice_modes(lattice: str, steered: bool, n: int, start_hitch: np.ndarray,
                  goal_hitch: np.ndarray, controller: str = "paper") -> list[str]:
    """The modes (:data:`MODES`) that ``PlannerSettings.lattice`` asks for this vehicle (its
    trailers ``n``, ``steered`` or passive) and these hitches, in the order
    :func:`search_first` interleaves them (docs/planning.md §2). ``controller``: the scenario's
    controller kind; under ``"auto"`` a steered vehicle whose scenario names a kind that tracks
    P (``corridor``, ``dob``, ...: not ``paper`` or ``hitch_cascade``) keeps the tractor's
    lattice, which that kind drives."""
    tractor = "steered" if steered else "integrated"
    straight = n == 1 and not np.any(start_hitch) and not np.any(goal_hitch)
    if lattice == "tractor":
        return [tractor]
    if lattice == "trailer":
        if not straight:
            raise SettingsError(
                f"PlannerSettings.lattice = 'trailer' is invalid for this request: the "
                f"trailer's lattice plans one trailer from and to a straight hitch (here "
                f"{n} trailer(s), start_hitch {start_hitch.tolist()}, goal_hitch "
                f"{goal_hitch.tolist()}): give 'auto' or 'tractor'")
        return ["trailer"]
    if not straight:
        return [tractor]
    if not steered:
        return ["trailer"]
    return ["steered", "trailer"] if controller in ("paper", "hitch_cascade") else ["steered"]


@dataclass
class SearchProblem:
    """What :func:`search` needs (built by :func:`trailersim.planning.plan`)."""

    start: np.ndarray          # [x, y, heading] of R (P, or K in "trailer" mode)
    start_hitch: np.ndarray    # (N,) hitch angles [rad]
    goal: np.ndarray           # [x, y, heading] of R
    goal_hitch: np.ndarray
    settings: object           # PlannerSettings
    checker: object            # SiteChecker
    heuristic: object          # GridHeuristic (of R)
    d: np.ndarray              # (N,) hitch lengths [m]
    mode: str                  # one of MODES
    jackknife: float           # the planning limit on |hitch| [rad]
    tolerance: tuple           # (metres, radians)
    deadline: float            # time.perf_counter() at which to stop

    @property
    def steered(self) -> bool:
        """The carts are steered (eq. 14); otherwise passive."""
        return self.mode == "steered"

    @property
    def lead(self) -> float:
        """The straight of K each run's P end needs ("trailer" mode: d; otherwise 0) [m]."""
        return float(self.d[0]) if self.mode == "trailer" else 0.0


def advance(prob: SearchProblem, last_gear, rest: float, delta: float, straight: float,
            gear: float):
    """The run's state after a corner ``delta`` and a straight ``straight`` in ``gear`` from a
    state whose last gear was ``last_gear`` (None at the start) with ``rest``: in a forward run
    the straight of K still owed before a corner, in a reverse run the straight of K driven at
    its end (capped at d). None when the move is not allowed ("trailer" mode: a corner in the
    first d of a forward run, a forward run after a reverse one that did not end on d of
    straight). In the other modes always 0."""
    lead = prob.lead
    if lead == 0.0:
        return 0.0
    if gear > 0:
        if last_gear is None or last_gear < 0:
            if last_gear is not None and rest < lead - 1e-9:
                return None
            owed = lead
        else:
            owed = rest
        if delta != 0.0:
            return None if owed > 1e-9 else 0.0
        return max(owed - straight, 0.0)
    driven = rest if (last_gear is not None and last_gear < 0) else 0.0
    return min((driven if delta == 0.0 else 0.0) + straight, lead)


def ends_ok(prob: SearchProblem, gear, rest: float) -> bool:
    """A route may end in this state: in "trailer" mode a reverse run ends on d of straight."""
    return prob.lead == 0.0 or gear is None or gear > 0 or rest >= prob.lead - 1e-9


@dataclass
class SearchResult:
    status: str
    message: str
    primitives: list = field(default_factory=list)   # [(Primitive, start pose [x, y, phi])]
    stats: dict = field(default_factory=dict)
    expander: object = None                           # what placed and checked them


class _Expander:
    """Placing primitives at a state: the configurations along them, their checks. The lattice's
    primitives are stacked once in the frame of the state (P at the origin, the tractor along
    +x), so one expansion places and checks all of them in a few array operations."""

    def __init__(self, prob: SearchProblem, prims: list[Primitive]) -> None:
        self.p = prob
        self.prims = prims
        self._setbacks: dict = {}
        self._shot_geo: dict = {}
        xy, phi, seg = [], [], []
        for i, prim in enumerate(prims):
            sign = 1.0 if prim.gear > 0 else -1.0  # the motion frame turned to the tractor's
            xy.append(sign * prim.xy[1:])
            phi.append(prim.psi[1:])
            seg.append(np.full(prim.xy.shape[0] - 1, i))
        self.xy, self.phi = np.vstack(xy), np.concatenate(phi)
        self.seg = np.concatenate(seg)
        self.last = np.cumsum([p.xy.shape[0] - 1 for p in prims]) - 1
        self.first = np.concatenate([[0], self.last[:-1] + 1])
        n = max(p.xy.shape[0] for p in prims)
        self.kappa = np.zeros((len(prims), n))
        self.ds = np.zeros((len(prims), n))
        for i, prim in enumerate(prims):
            self.kappa[i, : prim.kappa.size] = prim.kappa
            self.ds[i, : prim.ds.size] = prim.ds
        self.gear = np.array([p.gear for p in prims])
        if prob.steered:
            self.beta = np.concatenate([hitch_along(p.kappa[1:], p.ds[1:], p.gear, prob.d,
                                                    True) for p in prims])
        elif prob.mode == "trailer":  # P and phi from K's path, the hitch by flatness
            placed = [trailer_along(p, prob.d[0]) for p in prims]
            self.xy = np.vstack([xy[1:] for xy, _, _ in placed])
            self.phi = np.concatenate([phi[1:] for _, phi, _ in placed])
            self.beta = np.concatenate([b[1:] for _, _, b in placed])[:, None]
        self.sweep = None
        if prob.mode != "integrated":  # every state sees the same sweep, in its own frame
            # the hitch limit binds the passive trailer; steered carts hold eq. 14's angles
            self.worst = (np.zeros(len(prims)) if prob.steered else
                          np.maximum.reduceat(np.abs(self.beta).max(axis=1), self.first))
            self.q = np.column_stack([self.xy, self.phi,
                                      self.phi[:, None] - np.cumsum(self.beta, axis=1)])
            self.sweep = prob.checker.sweep(self.q, self.seg, len(prims))

    def _passive_hitch(self, beta0: np.ndarray) -> np.ndarray:
        """The passive hitch along every primitive (RK4 across them at once), stacked."""
        from trailersim.planning._kernels import passive_hitch

        out = passive_hitch(self.kappa, self.ds, self.gear, self.p.d,
                            np.asarray(beta0, dtype=float))
        return np.concatenate([out[i, 1: p.xy.shape[0]] for i, p in enumerate(self.prims)])

    def setback(self, delta: float) -> float:
        """The setback of the route corner turning by ``delta`` (memoised per search, by the
        turn to 1e-12 rad: sums of lattice steps differ in their last bits)."""
        key = round(delta, 12)
        e = self._setbacks.get(key)
        if e is None:
            st = self.p.settings
            e = self._setbacks[key] = corner_shape(delta, st.min_radius,
                                                   st.transition_length).setback
        return e

    def _end(self, q_end: np.ndarray, beta: np.ndarray):
        """R's pose and the hitches ``(x, y, heading, hitches)`` at the configuration
        ``q_end`` (K in "trailer" mode, where the hitch is straight there; else P)."""
        if self.p.mode == "trailer":
            d, th = self.p.d[0], q_end[3]
            return (q_end[0] - d * math.cos(th), q_end[1] - d * math.sin(th), q_end[2],
                    np.zeros(1))
        return q_end[0], q_end[1], q_end[2], beta.copy()

    def expand(self, pose, beta0: np.ndarray):
        """``[(primitive, (x, y, heading, hitches))]`` for every clear primitive from R's
        ``pose``, its end as R's."""
        if self.sweep is not None:
            ok = self.p.checker.free_at(self.sweep, pose) & (self.worst <= self.p.jackknife)
            ends = self.last[ok]
            q_end = self.p.checker.place(self.q[ends], pose)
            return [(self.prims[i], self._end(qe, self.beta[j]))
                    for i, j, qe in zip(np.flatnonzero(ok), ends, q_end, strict=True)]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        x = pose[0] + c * self.xy[:, 0] - s * self.xy[:, 1]
        y = pose[1] + s * self.xy[:, 0] + c * self.xy[:, 1]
        phi = pose[2] + self.phi
        beta = self._passive_hitch(beta0)
        q = np.column_stack([x, y, phi, phi[:, None] - np.cumsum(beta, axis=1)])
        ok = self.p.checker.free_segments(q, self.seg, len(self.prims))
        ok &= np.maximum.reduceat(np.abs(beta).max(axis=1), self.first) <= self.p.jackknife
        return [(self.prims[i], self._end(q[j], beta[j]))
                for i, j in zip(np.flatnonzero(ok), self.last[ok], strict=True)]

    def configurations(self, prim: Primitive, pose, beta0):
        """``(q (n, 3 + N), hitches (n, N))`` along ``prim`` from R's ``pose = [x, y,
        heading]``."""
        if self.p.mode == "trailer":
            p, phi, beta = trailer_along(prim, self.p.d[0])
            c, s = math.cos(pose[2]), math.sin(pose[2])
            x = pose[0] + c * p[:, 0] - s * p[:, 1]
            y = pose[1] + s * p[:, 0] + c * p[:, 1]
            phi = pose[2] + phi
            return np.column_stack([x, y, phi, phi - beta]), beta[:, None]
        psi = pose[2] + (0.0 if prim.gear > 0 else math.pi)
        xy, phi, kappa = along(prim, np.array([pose[0], pose[1], psi]))
        if self.p.steered:
            beta = hitch_along(kappa, prim.ds, prim.gear, self.p.d, True)
        else:
            from trailersim.planning._kernels import passive_hitch

            beta = passive_hitch(kappa[None], prim.ds[None], np.array([prim.gear]), self.p.d,
                                 np.asarray(beta0, dtype=float))[0]
        q = np.column_stack([xy, phi, phi[:, None] - np.cumsum(beta, axis=1)])
        return q, beta

    def clear(self, prim: Primitive, pose, beta0):
        """The end state's ``(x, y, phi, beta)`` when ``prim`` is feasible from ``pose``, else
        None."""
        q, beta = self.configurations(prim, pose, beta0)
        if not self.p.steered and np.max(np.abs(beta)) > self.p.jackknife:
            return None
        if not self.p.checker.free(q[1:]):
            return None
        return self._end(q[-1], beta[-1])


def _lattice(settings) -> list[Primitive]:
    step = 2.0 * math.pi / settings.heading_bins
    turns = [0] + [s * k for k in settings.turns for s in (1, -1)]
    return [Primitive.make(k * step, settings.straight, g, settings.min_radius,
                           settings.transition_length)
            for g in (1.0, -1.0) for k in turns]


def _solve2(u, v, r):
    """``(a, b)`` with ``a u + b v = r`` (2-vectors; u, v not parallel)."""
    det = u[0] * v[1] - u[1] * v[0]
    return (r[0] * v[1] - r[1] * v[0]) / det, (u[0] * r[1] - u[1] * r[0]) / det


def _shot_geometry(prob: SearchProblem, ex: _Expander, heading: float, gear: float):
    """What the shots from a state of lattice heading ``heading`` in ``gear`` share, whatever
    its position (memoised per search): the unit vectors along the state's and the goal's
    motion, the one-corner turn and its setback, and for every intermediate heading of the
    two-corner shots the turns, setbacks and direction."""
    st = prob.settings
    step = 2.0 * math.pi / st.heading_bins
    index = round((heading - float(prob.start[2])) / step) % st.heading_bins
    key = (index, gear)
    geo = ex._shot_geo.get(key)
    if geo is not None:
        return geo
    turn_back = 0.0 if gear > 0 else math.pi
    gphi = float(prob.goal[2])
    psi_m, psi_g = heading + turn_back, gphi + turn_back
    um = (math.cos(psi_m), math.sin(psi_m))
    ug = (math.cos(psi_g), math.sin(psi_g))
    delta = float(wrap_angle(psi_g - psi_m))
    one = None if abs(delta) < 1e-9 or abs(delta) >= 0.9 * math.pi else ex.setback(delta)
    rows = []
    for k in range(1, st.heading_bins):
        psi_1 = psi_m + k * step
        d1 = float(wrap_angle(psi_1 - psi_m))
        d2 = float(wrap_angle(psi_g - psi_1))
        if abs(d1) >= 0.9 * math.pi or abs(d2) >= 0.9 * math.pi or abs(d2) < 1e-6:
            continue
        rows.append((d1, d2, ex.setback(d1), ex.setback(d2), math.cos(psi_1), math.sin(psi_1)))
    two = np.array(rows, dtype=float).reshape(-1, 6)
    geo = ex._shot_geo[key] = (um, ug, delta, one, two)
    return geo


#: The straight before the first of a two-corner shot's corners [m].
_LEADS = np.array([0.0, 0.25, 0.5])


def _shots(prob: SearchProblem, ex: _Expander, pose, beta0, last_gear,
           rest: float = 0.0) -> list | None:
    """A clear chain of primitives from ``pose`` ending exactly at the goal, or None."""
    st = prob.settings
    gx, gy, _ = prob.goal
    smin = st.straight
    cands = []
    x, y, heading = float(pose[0]), float(pose[1]), float(pose[2])
    rel = (gx - x, gy - y)
    for gear in (1.0, -1.0):
        um, ug, delta, e, two = _shot_geometry(prob, ex, heading, gear)
        extra = st.cusp_cost if (last_gear is not None and gear != last_gear) else 0.0
        w = 1.0 if gear > 0 else st.reverse_cost
        if abs(delta) < 1e-9:
            along_ = rel[0] * um[0] + rel[1] * um[1]
            if abs(um[0] * rel[1] - um[1] * rel[0]) < 1e-9 and along_ > smin:
                cands.append((w * along_ + extra, [(0.0, along_, gear)]))
        elif e is not None:
            a, c = _solve2(um, ug, rel)
            if a >= e - 1e-12 and c >= e + smin:
                chain = ([(0.0, a - e, gear)] if a - e > 1e-6 else []) + [(delta, c - e, gear)]
                cands.append((w * (a + c) + extra, chain))
        if not two.size:
            continue
        # the two-corner shots through every intermediate heading and lead at once: b u1 +
        # c ug = rel - (a0 + e1) um, for the rows of ``two`` (axis 0) and the leads (axis 1)
        d1, d2, e1, e2, u1x, u1y = (col[:, None] for col in two.T)
        lead = e1 + _LEADS[None, :]
        rx, ry = rel[0] - lead * um[0], rel[1] - lead * um[1]
        det = u1x * ug[1] - u1y * ug[0]
        b = (rx * ug[1] - ry * ug[0]) / det
        c = (u1x * ry - u1y * rx) / det
        ok = (b >= e1 + e2 + smin) & (c >= e2 + smin)
        for i, j in zip(*np.nonzero(ok), strict=True):
            a0 = float(_LEADS[j])
            di1, di2, ei1, ei2 = float(d1[i, 0]), float(d2[i, 0]), float(e1[i, 0]), float(e2[i, 0])
            bi, ci = float(b[i, j]), float(c[i, j])
            chain = (([(0.0, a0, gear)] if a0 > 0 else [])
                     + [(di1, bi - ei1 - ei2, gear), (di2, ci - ei2, gear)])
            cands.append((w * (a0 + ei1 + bi + ci) + extra + st.turn_cost
                          * (abs(di1) + abs(di2)), chain))
    cands.sort(key=lambda c: c[0])
    if prob.lead > 0.0:  # the run rules of "trailer" mode (advance)
        cands = [c for c in cands if _chain_allowed(prob, last_gear, rest, c[1])]
    for _, chain in cands[: st.shots_per_state]:
        out, cur, beta = [], np.array(pose, dtype=float), beta0
        for delta, s, gear in chain:
            prim = Primitive.make(delta, s, gear, st.min_radius, st.transition_length)
            end = ex.clear(prim, cur, beta)
            if end is None:
                break
            out.append((prim, cur))
            cur, beta = np.array(end[:3]), end[3]
        else:
            if prob.steered or np.all(np.abs(wrap_angle(beta - prob.goal_hitch))
                                      <= prob.tolerance[1]):
                return out
    return None


def _chain_allowed(prob: SearchProblem, last_gear, rest: float, chain) -> bool:
    gear = last_gear
    for delta, straight, g in chain:
        rest = advance(prob, gear, rest, delta, straight, g)
        if rest is None:
            return False
        gear = g
    return ends_ok(prob, gear, rest)


def search(prob: SearchProblem) -> SearchResult:
    """Run the search (see the module's text)."""
    steps = _steps(prob)
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value


def search_first(problems: list[SearchProblem]) -> tuple[int, list[SearchResult | None]]:
    """Run the searches of ``problems`` (the same request on different lattices) side by side,
    one state expanded by each in turn, until one of them finds a route or all have ended
    (each stops at its own deadline). Interleaved by expansions, not by time, so which lattice
    finds the route depends on the problem alone, not on the machine's load. Returns the index
    of the search that found a route (or, when none did, of the first that timed out, else of
    the first) and every search's result (None for one stopped because another had found a
    route)."""
    steps = [_steps(p) for p in problems]
    results: list[SearchResult | None] = [None] * len(problems)
    running = list(range(len(problems)))
    while running:
        for i in list(running):
            try:
                next(steps[i])
            except StopIteration as done:
                results[i] = done.value
                running.remove(i)
                if done.value.status == "ok":
                    return i, results
    timed_out = [i for i, r in enumerate(results) if r.status == "timeout"]
    return (timed_out[0] if timed_out else 0), results


def _steps(prob: SearchProblem):
    """:func:`search` as a generator: it yields before each state it pops and returns the
    :class:`SearchResult`."""
    st = prob.settings
    t0 = time.perf_counter()
    prims = _lattice(st)
    ex = _Expander(prob, prims)
    step = 2.0 * math.pi / st.heading_bins
    R = st.min_radius
    gphi = float(prob.goal[2])

    def heuristic(x, y, phi):
        # the grid distance, and the arc a turn of the heading needs at min_radius (either gear)
        return max(prob.heuristic(x, y), R * abs(wrap_angle(phi - gphi)))

    h0 = heuristic(*prob.start)
    stats = {"expanded": 0, "generated": 0, "shots_tried": 0,
             "heuristic_blocked_cells": prob.heuristic.blocked_cells, "capped": False}
    if not math.isfinite(h0):
        return SearchResult("no_path", "the goal cannot be reached from the start: P's free "
                            "space (the heuristic's grid) does not connect them", stats=stats)
    # node arrays: pose, beta, cost, parent, primitive
    poses = [np.array(prob.start, dtype=float)]
    betas = [np.asarray(prob.start_hitch, dtype=float)]
    costs = [0.0]
    parents = [-1]
    via: list = [None]
    gears: list = [None]
    rests: list = [0.0]
    best: dict = {}
    heap = [(st.heuristic_weight * h0, 0, 0)]
    counter = 1
    phi0 = prob.start[2]

    def key(x, y, phi, gear, beta, rest):
        k = (round(x / st.position_resolution), round(y / st.position_resolution),
             round((phi - phi0) / step) % st.heading_bins, gear)
        if prob.mode == "trailer":
            return k + (round(rest / st.straight),)
        return k if prob.steered else k + tuple(round(b / st.hitch_resolution) for b in beta)

    def chain(i, tail=()):
        out = []
        while parents[i] >= 0:
            out.append((via[i], poses[parents[i]]))
            i = parents[i]
        return out[::-1] + list(tail)

    def at_goal(x, y, phi, beta):
        tol_m, tol_a = prob.tolerance
        gx, gy, gphi = prob.goal
        return (math.hypot(x - gx, y - gy) <= tol_m and abs(wrap_angle(phi - gphi)) <= tol_a
                and (prob.steered or bool(np.all(np.abs(wrap_angle(beta - prob.goal_hitch))
                                                 <= tol_a))))

    while heap:
        yield
        if time.perf_counter() > prob.deadline:
            stats["search_time_s"] = time.perf_counter() - t0
            return SearchResult("timeout", f"no route found within the time limit "
                                f"({stats['expanded']} states expanded)", stats=stats)
        _, _, i = heapq.heappop(heap)
        pose, beta, g, rest = poses[i], betas[i], costs[i], rests[i]
        k = key(pose[0], pose[1], pose[2], gears[i], beta, rest)
        if k in best and best[k] < g - 1e-9:
            continue
        stats["expanded"] += 1
        h = heuristic(*pose)
        if h <= st.shot_distance and stats["expanded"] % st.shot_every == 1:
            stats["shots_tried"] += 1
            found = _shots(prob, ex, pose, beta, gears[i], rest)
            if found is not None:
                stats["search_time_s"] = time.perf_counter() - t0
                return SearchResult("ok", "reached the goal exactly (a shot)", chain(i, found),
                                    stats, ex)
        for prim, (x, y, phi, b) in ex.expand(pose, beta):
            gear = prim.gear
            r = advance(prob, gears[i], rest, prim.delta, prim.straight, gear)
            if r is None:
                continue
            cost = (g + prim.length * (1.0 if gear > 0 else st.reverse_cost)
                    + st.turn_cost * abs(prim.delta)
                    + (st.cusp_cost if gears[i] is not None and gear != gears[i] else 0.0))
            kk = key(x, y, phi, gear, b, r)
            if kk in best and best[kk] <= cost + 1e-9:
                continue
            hh = heuristic(x, y, phi)
            if not math.isfinite(hh):
                continue
            best[kk] = cost
            poses.append(np.array([x, y, phi]))
            betas.append(b)
            costs.append(cost)
            parents.append(i)
            via.append(prim)
            gears.append(gear)
            rests.append(r)
            j = len(poses) - 1
            stats["generated"] += 1
            if at_goal(x, y, phi, b) and ends_ok(prob, gear, r):
                stats["search_time_s"] = time.perf_counter() - t0
                return SearchResult("ok", "reached the goal within its tolerance", chain(j),
                                    stats, ex)
            if len(poses) >= st.max_nodes:
                stats["capped"] = True
                stats["search_time_s"] = time.perf_counter() - t0
                return SearchResult("no_path", f"no route found within the node cap "
                                    f"({st.max_nodes} states)", stats=stats)
            heapq.heappush(heap, (cost + st.heuristic_weight * hh, counter, j))
            counter += 1
    stats["search_time_s"] = time.perf_counter() - t0
    return SearchResult("no_path", f"no route exists on the lattice: every reachable state "
                        f"was expanded ({stats['expanded']})", stats=stats)
