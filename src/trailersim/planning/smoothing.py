"""Smoothing a planned chain of primitives: its corners' turns and its straights made continuous
and optimised (CasADi, IPOPT), the route's structure, its cusps and its goal kept.

The search's route is a chain of primitives, each a route corner turning by ``δ_i`` (a whole
number of lattice steps) and a straight ``s_i`` (``straight`` or a shot's) in gear ``g_i``. The
smoothing frees ``δ_i`` (same sign, within ``[δ_i / 2, 0.9 π)``) and ``s_i`` (at least
:data:`MIN_STRAIGHT`, or the ``d`` of straight a trailer route's run ends need) and minimises
the route's cost, ``Σ w_i (c(δ_i) + s_i)`` (``c`` the corner's arc length, ``w`` 1 forwards and
``reverse_cost`` in reverse), subject to

- the goal: the chain, composed from the start, ends at the goal's point and heading (the
  turns keep their sum);
- the clearance: at every sample near the site (within :data:`BAND` of the margin plus buffer),
  the nearest points of the vehicle's outlines and of the site give a half-plane the body point
  must stay beyond, ``n · (p − q) ≥ margin + buffer``, the point held in its primitive's frame
  (its shape at the current turn);
- a trust region ``|Δδ| ≤ τ_δ``, ``|Δs| ≤ τ_s`` within which those half-planes stand for the
  site.

Each solution is checked **exactly** as the search checks a primitive (every outline at every
1-cm sample keeps the margin plus the buffer, the extent, the hitch limit): a chain that fails,
or is not cheaper, is refused and the trust region halved; an accepted one is the start of the
next round. The curvature bounds hold by construction (every corner is the route's own, at
``min_radius`` with its blends: a steered trailer's eq. 14 and a trailer route's
``arctan(d c)`` stay as bounded as in the search). What comes out is a chain of the same form,
so it is a :class:`~trailersim.paths.Route` point for point, with the same runs and cusps; it is
never worse than the search's (refused rounds leave it as it was).

The lattice whose trailer is integrated (``mode = "integrated"``: a bent start or goal hitch, a
passive train) is not smoothed: its configurations depend on the whole history, not on a
primitive's frame alone.
"""

from __future__ import annotations

import math
import time

import numpy as np

from trailersim.errors import SettingsError
from trailersim.paths.route import corner_geometry
from trailersim.planning.primitives import Primitive

__all__ = ["smooth_chain", "casadi_module", "MIN_STRAIGHT", "BAND"]

#: Shortest straight after a smoothed corner [m].
MIN_STRAIGHT = 0.01
#: Samples whose outlines come within this of the margin plus buffer give half-planes [m].
BAND = 0.05
#: Samples along a primitive between two that give half-planes (1-cm samples: every 2 cm).
WITNESS_EVERY = 2
#: Kept above a trailer route's run-end straight of d [m]: IPOPT may end on a bound to within
#: its relaxation (1e-8), and the route's leg must hold the corner's setback there.
LEAD_SLACK = 1e-6


def casadi_module():
    """``import casadi``, or a one-line :class:`SettingsError` naming the extra to install."""
    try:
        import casadi
    except ImportError as exc:
        raise SettingsError(f"plan: smooth = true needs CasADi >= 3.6.7 ({exc}): install the "
                            "extra, pip install 'trailersim[smooth]'") from None
    return casadi


def _items(chain) -> list[list]:
    """``[[delta, straight, gear]]`` of the chain, consecutive straights of one gear merged
    into the primitive before them."""
    out: list[list] = []
    for prim, _ in chain:
        if out and prim.delta == 0.0 and out[-1][2] == prim.gear:
            out[-1][1] += prim.straight
        else:
            out.append([float(prim.delta), float(prim.straight), float(prim.gear)])
    return out


def _chain(prob, items) -> list | None:
    """The primitives of ``items`` from the start, each with its start pose, or None when a
    corner is out of range."""
    st = prob.settings
    pose = np.array(prob.start, dtype=float)
    out = []
    for delta, s, gear in items:
        if abs(delta) >= 0.9 * math.pi or s < 0.0:
            return None
        prim = Primitive.make(delta, s, gear, st.min_radius, st.transition_length)
        out.append((prim, pose))
        psi = pose[2] + (0.0 if gear > 0 else math.pi)
        c, si = math.cos(psi), math.sin(psi)
        ex, ey = prim.end[0], prim.end[1]
        pose = np.array([pose[0] + c * ex - si * ey, pose[1] + si * ex + c * ey,
                         pose[2] + delta])
    return out


def _close(prob, items, target_turn: float, low) -> list | None:
    """``items`` made to end exactly at the goal (the optimiser's model of a corner is an
    interpolation, within about 1e-6 m of the route's): the turns' residual taken off the
    largest turn, then the position's by two straights whose directions are farthest from
    parallel (a straight's length only translates what follows it, so this is exact).
    None when no such pair exists or it would leave a straight below its bound."""
    items = [list(it) for it in items]
    free = [i for i, it in enumerate(items) if it[0] != 0.0]
    if free:
        k = max(free, key=lambda i: abs(items[i][0]))
        items[k][0] -= sum(items[i][0] for i in free) - target_turn
    chain = _chain(prob, items)
    if chain is None:
        return None
    ends = [(prim.end, pose) for prim, pose in chain]
    last_prim, last_pose = chain[-1]
    psi = last_pose[2] + (0.0 if last_prim.gear > 0 else math.pi)
    c, si = math.cos(psi), math.sin(psi)
    end = (last_pose[0] + c * last_prim.end[0] - si * last_prim.end[1],
           last_pose[1] + si * last_prim.end[0] + c * last_prim.end[1])
    gap = np.array([prob.goal[0] - end[0], prob.goal[1] - end[1]])
    if np.hypot(*gap) < 1e-12:
        return items
    dirs = []
    for (prim_end, pose), (_, _, gear) in zip(ends, items, strict=True):
        a = pose[2] + prim_end[2] + (0.0 if gear > 0 else math.pi)
        dirs.append((math.cos(a), math.sin(a)))
    best, pair = 0.0, None
    for i in range(len(items)):
        for j in range(i + 1, len(items)):
            cross = abs(dirs[i][0] * dirs[j][1] - dirs[i][1] * dirs[j][0])
            if cross > best:
                best, pair = cross, (i, j)
    if pair is None or best < 1e-3:
        return None
    i, j = pair
    det = dirs[i][0] * dirs[j][1] - dirs[i][1] * dirs[j][0]
    a = (gap[0] * dirs[j][1] - gap[1] * dirs[j][0]) / det
    b = (dirs[i][0] * gap[1] - dirs[i][1] * gap[0]) / det
    items[i][1] += a
    items[j][1] += b
    if items[i][1] < low[i] - 1e-9 or items[j][1] < low[j] - 1e-9:
        return None
    return items


def _cost(prob, items) -> float:
    st = prob.settings
    total = 0.0
    for delta, s, gear in items:
        c = float(corner_geometry(delta, st.min_radius, st.transition_length)[1][0]) \
            if delta != 0.0 else 0.0
        total += (1.0 if gear > 0 else st.reverse_cost) * (c + s)
    return total


def _feasible(prob, ex, chain) -> bool:
    """The chain passes the search's own checks, primitive by primitive."""
    beta = np.asarray(prob.start_hitch, dtype=float)
    for prim, pose in chain:
        end = ex.clear(prim, pose, beta)
        if end is None:
            return False
        beta = end[3]
    return True


def _witnesses(prob, ex, chain):
    """``[(item index, p_local (2,), n (2,), q (2,))]``: for the samples near the site, the
    nearest points of their outlines (``p``, in its primitive's start frame) and of the site
    (``q``) and the unit normal ``n`` from ``q`` to ``p``."""
    import shapely

    checker = ex.p.checker
    union = checker._union
    if union is None:
        return []
    layout = checker.layout
    near_clear = checker.clear + BAND
    out = []
    for i, (prim, pose) in enumerate(chain):
        q, _ = ex.configurations(prim, pose, np.zeros(len(prob.d)))
        q = q[1::WITNESS_EVERY]
        placed = layout.place(q)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for corners in placed.values():
            polys = shapely.polygons(corners)
            dist = shapely.distance(polys, union)
            for k in np.flatnonzero(dist < near_clear):
                line = shapely.shortest_line(polys[k], union)
                (px, py), (qx, qy) = np.asarray(line.coords)
                gap = math.hypot(px - qx, py - qy)
                if gap < 1e-9:
                    continue
                n = np.array([(px - qx) / gap, (py - qy) / gap])
                rx, ry = px - pose[0], py - pose[1]
                out.append((i, np.array([c * rx + s * ry, -s * rx + c * ry]), n,
                            np.array([qx, qy])))
    return out


def smooth_chain(prob, ex, chain, rounds: int = 8, deadline: float | None = None):
    """The smoothed chain (see the module's text) and what the smoothing did:
    ``(chain, {"rounds", "accepted", "cost_before", "cost_after", "time_s"})``.

    ``prob``: the search's :class:`~trailersim.planning.search.SearchProblem`, ``ex`` its
    expander, ``chain`` ``[(Primitive, start pose of R)]`` ending at the goal; ``deadline``: a
    ``time.perf_counter()`` after which no further round starts.
    """
    ca = casadi_module()
    t0 = time.perf_counter()
    st = prob.settings
    items = _items(chain)
    n = len(items)
    cost0 = _cost(prob, items)
    info = {"rounds": 0, "accepted": 0, "cost_before": cost0, "cost_after": cost0,
            "time_s": 0.0}
    if n == 0 or prob.mode == "integrated":
        info["time_s"] = time.perf_counter() - t0
        return chain, info
    grid = np.linspace(0.02, 0.9 * math.pi, 400)
    e_tab, c_tab = corner_geometry(grid, st.min_radius, st.transition_length)
    e_fun = ca.interpolant("setback", "bspline", [grid], e_tab)
    c_fun = ca.interpolant("corner", "bspline", [grid], c_tab)
    free = [items[i][0] != 0.0 for i in range(n)]
    turn = sum(it[0] for it in items if it[0] != 0.0)
    # the straights a trailer route's run ends need (search.advance): d at the start of a
    # forward run, at the end of a reverse one
    lead = prob.lead
    low = np.full(n, MIN_STRAIGHT)
    for i, (_, _, gear) in enumerate(items):
        first = i == 0 or items[i - 1][2] != gear
        last = i == n - 1 or items[i + 1][2] != gear
        if lead > 0.0 and ((gear > 0 and first) or (gear < 0 and last)):
            low[i] = lead + LEAD_SLACK
    # keep what the search's chain had if it was below (a shot's or the lattice's straight)
    low = np.minimum(low, [it[1] for it in items])
    tau_delta, tau_s = 0.2, 0.2
    merged = _chain(prob, items)  # the same geometry, one primitive per item
    chain_now, cost_now = (merged if merged is not None else chain), cost0
    for _ in range(rounds):
        if deadline is not None and time.perf_counter() > deadline:
            break
        info["rounds"] += 1
        witnesses = _witnesses(prob, ex, chain_now)
        d = ca.SX.sym("delta", n)
        s = ca.SX.sym("s", n)
        x, y, phi = float(prob.start[0]), float(prob.start[1]), float(prob.start[2])
        frames, cost = [], 0
        for i, (_, _, gear) in enumerate(items):
            frames.append((x, y, phi))
            di = d[i] if free[i] else 0.0
            mag = ca.fabs(di) if free[i] else None
            e = e_fun(mag) if free[i] else 0.0
            cl = c_fun(mag) if free[i] else 0.0
            X0 = e * (1 + ca.cos(di)) + s[i] * ca.cos(di)
            X1 = e * ca.sin(di) + s[i] * ca.sin(di)
            psi = phi + (0.0 if gear > 0 else math.pi)
            x = x + ca.cos(psi) * X0 - ca.sin(psi) * X1
            y = y + ca.sin(psi) * X0 + ca.cos(psi) * X1
            phi = phi + di
            cost = cost + (1.0 if gear > 0 else st.reverse_cost) * (cl + s[i])
        g = [x - float(prob.goal[0]), y - float(prob.goal[1])]
        lbg, ubg = [0.0, 0.0], [0.0, 0.0]
        if any(free):
            g.append(ca.sum1(ca.vertcat(*[d[i] for i in range(n) if free[i]])) - turn)
            lbg.append(0.0)
            ubg.append(0.0)
        for i, p_loc, nrm, q in witnesses:
            fx, fy, fphi = frames[i]
            px = fx + ca.cos(fphi) * p_loc[0] - ca.sin(fphi) * p_loc[1]
            py = fy + ca.sin(fphi) * p_loc[0] + ca.cos(fphi) * p_loc[1]
            g.append(nrm[0] * (px - q[0]) + nrm[1] * (py - q[1]))
            lbg.append(ex.p.checker.clear)
            ubg.append(ca.inf)
        z = ca.vertcat(d, s)
        z0, lbz, ubz = [], [], []
        for i, (delta, _, _) in enumerate(items):
            z0.append(delta)
            if free[i]:
                a, b = sorted((0.5 * delta, math.copysign(0.9 * math.pi - 1e-3, delta)))
                lbz.append(max(a, delta - tau_delta))
                ubz.append(min(b, delta + tau_delta))
            else:
                lbz.append(0.0)
                ubz.append(0.0)
        for i, (_, si, _) in enumerate(items):
            z0.append(si)
            lbz.append(max(low[i], si - tau_s))
            ubz.append(si + tau_s)
        solver = ca.nlpsol("smooth", "ipopt", {"x": z, "f": cost, "g": ca.vertcat(*g)},
                           {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10,
                            "ipopt.max_iter": 200, "ipopt.sb": "yes"})
        sol = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=lbg, ubg=ubg)
        ok = solver.stats()["success"]
        zs = np.clip(np.asarray(sol["x"]).ravel(), lbz, ubz)  # IPOPT relaxes its bounds
        trial = [[float(zs[i]) if free[i] else 0.0, float(zs[n + i]), items[i][2]]
                 for i in range(n)]
        trial = _close(prob, trial, turn, low) if ok else None
        new = _chain(prob, trial) if trial is not None else None
        cost_new = _cost(prob, trial) if new is not None else math.inf
        if new is not None and cost_new < cost_now - 1e-6 and _feasible(prob, ex, new):
            items, chain_now, cost_now = trial, new, cost_new
            info["accepted"] += 1
        else:
            tau_delta, tau_s = 0.5 * tau_delta, 0.5 * tau_s
            if tau_s < 1e-3:
                break
    info["cost_after"] = float(cost_now)
    info["time_s"] = time.perf_counter() - t0
    return (chain_now if info["accepted"] else chain), info
