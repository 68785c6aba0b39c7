"""Two source trees of trailersim measured one after the other in fresh processes: the paper
experiment as ``trailersim bench`` times it (``_paper_compute``: both 80-s runs, the reference
planned afresh, median of 7) with a warm compilation cache, and the first ``simulate`` of the
paper's scenario with an empty one (the compilation).

    git worktree add /tmp/before <commit>
    python benchmarks/ab_trees.py /tmp/before/src src --rounds 2

Prints one line per tree and round; these machines differ 2-4x in speed, so compare the trees
within one run, not with another machine's figures.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

WARM = """
import numpy as np
from trailersim.bench.suite import _paper_compute
from trailersim.sim import Scenario, simulate
simulate(Scenario.paper(duration=1.0))
t = _paper_compute("fast", 7)
print(f"paper_compute_ms median {np.median(t) * 1e3:.1f}")
"""

COLD = """
import time
t0 = time.perf_counter()
import trailersim as ts
ts.simulate(ts.Scenario.paper(duration=0.2))
print(f"first_simulate_cold_s {time.perf_counter() - t0:.1f}")
"""


def _run(tree: str, code: str, cache: str | None = None) -> str:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(tree))
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return out.stdout.strip().splitlines()[-1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="+", help="src folders of the trees to compare")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    for r in range(args.rounds):
        for tree in args.trees:
            with tempfile.TemporaryDirectory() as cache:
                cold = _run(tree, COLD, cache)
            print(f"round {r + 1} {tree}: {_run(tree, WARM)}, {cold}", flush=True)


if __name__ == "__main__":
    main()
