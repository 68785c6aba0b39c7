"""Planning times of the example problems (examples/plan_*.toml) in two or more source trees,
measured in fresh processes one after the other, round by round (so the trees share the
machine's load), with the ratio of each tree's time to the first tree's.

    git archive <commit> src | tar -x -C /tmp/before      # the tree to compare against
    python benchmarks/plan_speed.py /tmp/before/src src --rounds 3
    python benchmarks/plan_speed.py src --vehicles active passive --problems turnaround

Each process plans every problem once to load the compiled kernels and build the corner
shapes, then ``--repeats`` times; a problem's figure is the smallest wall time and the
smallest CPU time of the process over its repeats and the rounds, with the lattice that planned
it (the plan's ``mode``). Prints the machine, the load averages at the start and the end, one
row per problem and tree.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

PROBLEMS = ("bay_reversal", "bay_reversal_train", "parallel_park", "rack_warehouse",
            "turnaround")

CODE = """
import json, sys, time
from pathlib import Path
import trailersim as ts
from trailersim.files.plan import load_plan_file
from trailersim.model import with_trailers
examples, problems, vehicles, repeats = sys.argv[1], sys.argv[2].split(","), \\
    sys.argv[3].split(","), int(sys.argv[4])
out = []
for name in problems:
    for vehicle in vehicles:
        sc, req = load_plan_file(Path(examples) / f"plan_{name}.toml")
        sc = sc.replace(vehicle=with_trailers(vehicle, sc.model.n_trailers, sc.params))
        ts.plan(sc, **req)  # the kernels loaded, the corner shapes built
        wall, cpu = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            plan = ts.plan(sc, **req)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        out.append({"problem": name, "vehicle": vehicle, "status": plan.status,
                    "mode": getattr(plan, "mode", "-") if plan.status == "ok" else "-",
                    "expanded": plan.stats.get("expanded"), "wall": min(wall), "cpu": min(cpu)})
print(json.dumps(out))
"""


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        cpu = f"{names[0]} x {len(names)}" if names else cpu
    except OSError:
        pass
    return f"{cpu}, {platform.system()}, Python {platform.python_version()}"


def _load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def _run(tree: str, examples: str, problems, vehicles, repeats: int) -> list:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree))
    out = subprocess.run([sys.executable, "-c", CODE, examples, ",".join(problems),
                          ",".join(vehicles), str(repeats)], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="+", help="src folders of the trees to compare")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--problems", nargs="+", default=list(PROBLEMS), choices=PROBLEMS)
    parser.add_argument("--vehicles", nargs="+", default=["active"],
                        choices=["active", "passive"])
    args = parser.parse_args()
    examples = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples")
    print(f"machine: {_machine()}; load averages at the start: {_load()}", flush=True)
    best: dict = {}
    for r in range(args.rounds):
        for tree in args.trees:
            for row in _run(tree, examples, args.problems, args.vehicles, args.repeats):
                key = (tree, row["problem"], row["vehicle"])
                prev = best.get(key)
                best[key] = row if prev is None else {
                    **row, "wall": min(prev["wall"], row["wall"]),
                    "cpu": min(prev["cpu"], row["cpu"])}
            print(f"round {r + 1} of {args.rounds}: {tree} done (load {_load()})", flush=True)
    print(f"load averages at the end: {_load()}")
    print(f"{'problem':20s} {'vehicle':8s} {'tree':28s} {'status':8s} {'lattice':9s} "
          f"{'expanded':>8s} {'wall [s]':>9s} {'cpu [s]':>8s} {'cpu / first':>11s}")
    first = args.trees[0]
    for name in args.problems:
        for vehicle in args.vehicles:
            base = best[(first, name, vehicle)]["cpu"]
            for tree in args.trees:
                row = best[(tree, name, vehicle)]
                print(f"{name:20s} {vehicle:8s} {tree[-28:]:28s} {row['status']:8s} "
                      f"{row.get('mode', '-'):9s} {row['expanded']!s:>8s} {row['wall']:9.3f} "
                      f"{row['cpu']:8.3f} {row['cpu'] / base:11.2f}")


if __name__ == "__main__":
    main()
