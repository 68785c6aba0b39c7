"""The planner side by side with OMPL on the one-trailer example problems (the active vehicle):
success within the time limit and time to the first solution.

OMPL (``pip install trailersim[ompl]``, its Python bindings) plans the tractor's pose in a
Reeds–Shepp state space of the same turning radius (``PlannerSettings.min_radius``) with
RRTConnect, the fastest of its planners to a first solution. Its validity checker tests every
outline of the tractor and of the trailer straight behind it with the same checker as ours
(``planning.collision.SiteChecker``: the site's margin plus the same buffer), the motion
validator every 5 mm of the Reeds–Shepp curves. A solution counts when the trailer, placed where
eq. 14 puts it on the solution (the hitch of each piece's curvature: 0 on the straights,
±arcsin(d / 2R) on the arcs), is clear too, checked every 5 mm; otherwise OMPL searches again in
the time left. The time is to the first solution that counts. Each problem is given to OMPL with
several seeds; ours is deterministic.

    python examples/plan_vs_ompl.py --seeds 5 --time-limit 10

The table of docs/planning.md §8 comes from here.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

import trailersim as ts
from trailersim.files.plan import load_plan_file
from trailersim.geometry import VehicleLayout
from trailersim.planning import PlannerSettings
from trailersim.planning.collision import SiteChecker

EXAMPLES = Path(__file__).resolve().parent
PROBLEMS = ("bay_reversal", "turnaround", "parallel_park", "rack_warehouse")


def _trailer_on_path(states, d: float, radius: float) -> np.ndarray:
    """``q = [x, y, phi, theta]`` along a dense Reeds–Shepp path: the trailer at eq. 14's hitch
    for the curvature of each piece as the vehicle sees it (0 on straights, ±1/R on arcs)."""
    xy = np.array([[s.getX(), s.getY()] for s in states])
    phi = np.unwrap([s.getYaw() for s in states])
    step = np.diff(xy, axis=0)
    ds = np.hypot(*step.T)
    gear = np.sign(step[:, 0] * np.cos(phi[:-1]) + step[:, 1] * np.sin(phi[:-1]))
    c = np.diff(phi) / np.where(ds > 1e-12, gear * ds, np.inf)   # dphi / dsigma
    c = np.clip(np.r_[c, c[-1:]], -1.0 / radius, 1.0 / radius)
    theta = phi - np.arcsin(np.clip(d * c / 2.0, -1.0, 1.0))
    return np.column_stack([xy, phi, theta])


def ompl_plan(scenario, start, goal, time_limit: float, seed: int,
              settings: PlannerSettings | None = None):
    """(solved, seconds to the first valid solution, its length, solutions refused because
    eq. 14's trailer on them is not clear) of OMPL's RRTConnect."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    settings = PlannerSettings() if settings is None else settings
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(seed)
    x0, y0, x1, y1 = scenario.site.bounds()
    checker = SiteChecker(scenario.site, VehicleLayout.for_scenario(scenario), (x0, y0, x1, y1),
                          buffer=settings.buffer)
    d, radius = scenario.params.d, settings.min_radius
    space = ob.ReedsSheppStateSpace(radius)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, x0)
    bounds.setHigh(0, x1)
    bounds.setLow(1, y0)
    bounds.setHigh(1, y1)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)

    def valid(state) -> bool:  # the tractor, and the trailer straight behind it
        x, y, phi = state.getX(), state.getY(), state.getYaw()
        return checker.free(np.array([[x, y, phi, phi]]))

    ss.setStateValidityChecker(valid)
    extent = max(x1 - x0, y1 - y0)
    ss.getSpaceInformation().setStateValidityCheckingResolution(0.005 / extent)
    s, g = space.allocState(), space.allocState()
    s.setX(start[0]), s.setY(start[1]), s.setYaw(start[2])
    g.setX(goal[0]), g.setY(goal[1]), g.setYaw(goal[2])
    ss.setStartAndGoalStates(s, g)
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    t0 = time.perf_counter()
    refused = 0
    while (left := time_limit - (time.perf_counter() - t0)) > 0:
        if not (ss.solve(left) and ss.haveExactSolutionPath()):
            break
        path = ss.getSolutionPath()
        length = path.length()
        path.interpolate(max(int(length / 0.005), 2))
        q = _trailer_on_path([path.getState(i) for i in range(path.getStateCount())], d,
                             radius)
        if checker.free(q):  # the trailer where eq. 14 puts it on the path: a valid solution
            return True, time.perf_counter() - t0, length, refused
        refused += 1
        ss.clear()  # a route the trailer cannot follow: search again in the time left
    return False, time.perf_counter() - t0, math.nan, refused


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--time-limit", type=float, default=10.0)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f} at the start; time limit {args.time_limit:g} s")
    print("| problem | ours: plan | ours: time [s] | ours: length [m] | OMPL RRTConnect: solved "
          "| OMPL: median time [s] | OMPL: median length [m] | OMPL: solutions refused |")
    print("|---|---|---|---|---|---|---|---|")
    totals = {"ours": 0, "ompl": 0, "ompl_runs": 0}
    for name in PROBLEMS:
        scenario, request = load_plan_file(EXAMPLES / f"plan_{name}.toml")
        request["time_limit"] = args.time_limit
        ours = ts.plan(scenario, **request)
        totals["ours"] += ours.status == "ok"
        runs = [ompl_plan(scenario, request["start"], request["goal"], args.time_limit, seed)
                for seed in range(args.seeds)]
        solved = [r for r in runs if r[0]]
        totals["ompl"] += len(solved)
        totals["ompl_runs"] += len(runs)
        med_t = statistics.median(r[1] for r in solved) if solved else math.nan
        med_l = statistics.median(r[2] for r in solved) if solved else math.nan
        print(f"| {name} | {ours.status} | {ours.planning_time_s:.2f} | {ours.length_m:.2f} | "
              f"{len(solved)}/{len(runs)} | {med_t:.2f} | {med_l:.2f} | "
              f"{sum(r[3] for r in runs)} |", flush=True)
    print(f"success: ours {totals['ours']}/{len(PROBLEMS)}, OMPL {totals['ompl']}/"
          f"{totals['ompl_runs']}; load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
