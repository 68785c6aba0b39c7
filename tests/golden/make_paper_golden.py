"""Regenerate ``paper_metrics_seed0.json``: the paper experiment's metrics (seed 0), the floor
that no refactoring may move.

Run from the repository root: ``python tests/golden/make_paper_golden.py``. Only regenerate it on
purpose, for a change that is meant to move the numbers, and say so in the commit message.
Wall-time statistics (``qp.median_solve_us``, ``qp.p99_solve_us``) are left out: they are
measurements of the machine, not of the model.
"""

from __future__ import annotations

import json
from pathlib import Path

from trailersim.experiments.paper import run_paper

TIMING_KEYS = ("median_solve_us", "p99_solve_us")
GOLDEN = Path(__file__).with_name("paper_metrics_seed0.json")


def strip_timing(d):
    if isinstance(d, dict):
        return {k: strip_timing(v) for k, v in d.items() if k not in TIMING_KEYS}
    return d


def golden_metrics(run) -> dict:
    m = run.metrics
    return strip_timing({k: m[k] for k in ("active", "passive", "improvement_percent")})


if __name__ == "__main__":
    GOLDEN.write_text(json.dumps(golden_metrics(run_paper(seed=0)), indent=1, sort_keys=True)
                      + "\n")
    print(f"wrote {GOLDEN}")
