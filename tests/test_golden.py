"""The paper experiment's numbers are the floor: every index of the stored golden file is in
``metrics.json`` (seed 0) and equal to 1e-9 relative (``tests/golden/make_paper_golden.py``
regenerates it). Keys added since (``swept.*``) are allowed: they add measures, they move none."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from trailersim.experiments.paper import run_paper

HERE = Path(__file__).parent / "golden"


def _load_maker():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_paper_golden",
                                                  HERE / "make_paper_golden.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, prefix + k + ".")
        elif isinstance(v, list):
            for i, x in enumerate(v):
                yield f"{prefix}{k}[{i}]", x
        else:
            yield prefix + k, v


@pytest.fixture(scope="module")
def computed():
    return _load_maker().golden_metrics(run_paper(seed=0))


def test_paper_metrics_equal_the_golden_file(computed):
    golden = json.loads((HERE / "paper_metrics_seed0.json").read_text())
    want = dict(_leaves(golden))
    got = dict(_leaves(computed))
    missing = set(want) - set(got)
    assert not missing, sorted(missing)
    assert len(want) > 150  # every index, both vehicles, both readings
    for key, w in want.items():
        g = got[key]
        if isinstance(w, (int, float)) and not isinstance(w, bool):
            assert math.isclose(g, w, rel_tol=1e-9, abs_tol=1e-12), (key, g, w)
        else:
            assert g == w, (key, g, w)


def test_the_new_keys_are_only_added(computed):
    """The keys beyond the golden file are the swept-path analysis's, nothing else."""
    golden = json.loads((HERE / "paper_metrics_seed0.json").read_text())
    extra = set(dict(_leaves(computed))) - set(dict(_leaves(golden)))
    assert extra and all(k.split(".")[1] == "swept" for k in extra), sorted(extra)[:5]
