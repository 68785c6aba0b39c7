"""Runs with a site, a route and a reversing controller, timed in one or more source trees, each
case in a fresh process with a warm compilation cache (one warm-up run first):

- ``aisle``: ``ts.simulate`` of examples/aisle_90.toml (the corridor MPC, the collision check
  of every block of samples), median of 7;
- ``screen``: the collision check of one block of 100 samples (``CollisionCheck.first`` over the
  aisle run's recorded configurations), median over the run's blocks, 3 passes;
- ``docking``: examples/route_docking.toml with the passive vehicle and ``HitchCascade()``, one
  run;
- ``reference``: the reference of examples/aisle_90.toml and of examples/tugger_train.toml
  planned afresh (``make_reference`` in a fresh process: no cache), once each;
- ``studio``: the studio's answer to one edit of the aisle (``run_scene`` after a waypoint moved
  by 0.1 mm, so the reference is planned afresh), median of 7 (trees without the studio say so).

    git worktree add /tmp/before <commit>
    python benchmarks/site_runs.py /tmp/before/src src --rounds 2

Prints one line per case, tree and round, and the load; these machines differ 2-4x in speed, so
compare trees within one run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

CASES = {
    "aisle": """
import time, numpy as np, trailersim as ts
from trailersim.files import load_scenario
sc = load_scenario("examples/aisle_90.toml"); ts.simulate(sc)
t = []
for _ in range(7):
    t0 = time.perf_counter(); ts.simulate(sc); t.append(time.perf_counter() - t0)
print(f"aisle run {np.median(t) * 1e3:.0f} ms (median of 7)")
""",
    "screen": """
import time, numpy as np, trailersim as ts
from trailersim.files import load_scenario
from trailersim.sim.collision import CollisionCheck
sc = load_scenario("examples/aisle_90.toml"); q = np.asarray(ts.simulate(sc).q)
cc = CollisionCheck.for_scenario(sc); cc.first(q, 0, 100)
t = []
for _ in range(3):
    for lo in range(0, len(q) - 100, 100):
        t0 = time.perf_counter(); cc.first(q, lo, lo + 100); t.append(time.perf_counter() - t0)
print(f"collision screen {np.median(t) * 1e6:.0f} us per block of 100 samples (median)")
""",
    "docking": """
import time, trailersim as ts
from trailersim.files import load_scenario
sc = load_scenario("examples/route_docking.toml").replace(vehicle="passive")
ts.simulate(sc.replace(duration=1.0), controller=ts.HitchCascade())
t0 = time.perf_counter(); r = ts.simulate(sc, controller=ts.HitchCascade())
print(f"passive docking, HitchCascade {time.perf_counter() - t0:.1f} s ({r.status})")
""",
    "reference": """
import time, trailersim as ts
from trailersim.files import load_scenario
out = []
for name in ("aisle_90", "tugger_train"):
    sc = load_scenario(f"examples/{name}.toml")
    t0 = time.perf_counter(); sc.make_reference(); dt = time.perf_counter() - t0
    out.append(f"{name} {dt * 1e3:.0f} ms")
print("reference planned afresh: " + ", ".join(out))
""",
    "studio": """
import time, tomllib, numpy as np
try:
    from trailersim.studio.scene import run_scene
except ImportError:
    print("studio: not in this tree"); raise SystemExit
data = tomllib.load(open("examples/aisle_90.toml", "rb"))
run_scene(data)
t = []
for _ in range(7):
    data["path"]["points"][9][0] += 1e-4
    t0 = time.perf_counter(); run_scene(data); t.append(time.perf_counter() - t0)
print(f"studio edit answered in {np.median(t) * 1e3:.0f} ms (median of 7)")
""",
}


def _run(tree: str, code: str) -> str:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree), MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if out.returncode:
        return "failed: " + (out.stderr.strip().splitlines() or ["?"])[-1]
    return out.stdout.strip().splitlines()[-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="*", default=["src"], help="src folders of the trees")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated: "
                        + ", ".join(CASES))
    args = parser.parse_args()
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown or not 1 <= args.rounds <= 20:
        parser.error(f"--cases {unknown} unknown (give {', '.join(CASES)}) or --rounds "
                     f"{args.rounds} outside 1..20")
    print(f"load average at start: {os.getloadavg()}", flush=True)
    for r in range(args.rounds):
        for case in cases:
            for tree in args.trees:
                print(f"round {r + 1} {tree}: {_run(tree, CASES[case])}", flush=True)
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
