"""Studies at the per-run floor: one reference plan per distinct path, reused across the runs that
differ only in seed, gains or faults, bounded, and without changing a number."""

from __future__ import annotations

import pandas as pd
import pytest

from _helpers import study_dict
from trailersim.batch import TIMING_COLUMNS, run_study, study_from_dict
from trailersim.sim import scenario as scenario_module
from trailersim.sim import setup

SHORT = {"duration": 1.0}


@pytest.fixture
def planner_calls(monkeypatch):
    """Count the reference plans (``Scenario.make_reference`` calls) made in this process."""
    calls = []
    plan = scenario_module.Scenario.make_reference

    def counted(self):
        calls.append((self.path, self.seed))
        return plan(self)

    monkeypatch.setattr(scenario_module.Scenario, "make_reference", counted)
    setup.clear_reference_cache()
    yield calls
    setup.clear_reference_cache()


def _rows(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])


def _seeds_and_gains():
    return study_from_dict(study_dict(
        [{"field": "seed", "values": [0, 1, 2]},
         {"field": "mpc.Q", "values": [10.0, 100.0]},
         {"field": "faults.measurement_delay", "values": [0.0, 0.002]}], SHORT))


def test_runs_that_differ_in_seed_gains_and_faults_share_one_plan(planner_calls):
    df = run_study(_seeds_and_gains(), engine="serial", progress=False)
    assert len(df) == 12 and (df["status"] == "ok").all()
    assert len(planner_calls) == 1


def test_each_distinct_path_is_planned_once(planner_calls):
    study = study_from_dict(study_dict(
        [{"field": "path.scale", "values": [1.0, 1.1]}, {"field": "seed", "values": [0, 1, 2]}],
        SHORT))
    run_study(study, engine="serial", progress=False)
    assert len(planner_calls) == 2
    assert len({p for p, _ in planner_calls}) == 2


def test_a_warm_cache_gives_the_cold_cache_rows(planner_calls):
    study = _seeds_and_gains()
    cold = run_study(study, engine="serial", progress=False)
    assert len(planner_calls) == 1
    warm = run_study(study, engine="serial", progress=False)
    assert len(planner_calls) == 1  # every run of the second pass reused the plan
    setup.clear_reference_cache()
    cold_again = run_study(study, engine="serial", progress=False)
    assert len(planner_calls) == 2
    pd.testing.assert_frame_equal(_rows(cold), _rows(warm))
    pd.testing.assert_frame_equal(_rows(cold), _rows(cold_again))


def test_the_cache_keeps_its_bounds(planner_calls, monkeypatch):
    scales = [1.0, 1.05, 1.1, 1.15]
    study = study_from_dict(study_dict([{"field": "path.scale", "values": scales}], SHORT))
    monkeypatch.setattr(setup, "REF_CACHE_MAX_ENTRIES", 2)
    run_study(study, engine="serial", progress=False)
    assert len(setup._REF_CACHE) == 2
    assert len(planner_calls) == 4
    # the two most recent stay: rerunning the last scale reuses its plan, the first replans
    last = study_from_dict(study_dict([{"field": "path.scale", "values": scales[-1:]}], SHORT))
    run_study(last, engine="serial", progress=False)
    assert len(planner_calls) == 4
    first = study_from_dict(study_dict([{"field": "path.scale", "values": scales[:1]}], SHORT))
    run_study(first, engine="serial", progress=False)
    assert len(planner_calls) == 5
    one = next(iter(setup._REF_CACHE.values()))
    monkeypatch.setattr(setup, "REF_CACHE_MAX_ENTRIES", 16)
    monkeypatch.setattr(setup, "REF_CACHE_MAX_BYTES", setup._nbytes(one))  # room for one
    run_study(study, engine="serial", progress=False)
    assert len(setup._REF_CACHE) == 1


def test_rows_are_synced_in_batches_and_all_kept(tmp_path, monkeypatch):
    from trailersim.batch import store

    syncs = []
    real_fsync = store.os.fsync
    monkeypatch.setattr(store.os, "fsync", lambda fd: (syncs.append(fd), real_fsync(fd)))
    monkeypatch.setattr(store, "SYNC_S", 3600.0)  # the row bound alone
    with store._Recorder(tmp_path) as rec:
        for i in range(2 * store.SYNC_ROWS + 7):
            rec.write({"run": i, "run_id": f"id{i}", "status": "ok"}, [])
        assert len(syncs) == 2
        # written through before any sync: a killed study keeps every row
        assert len(store.read_rows(tmp_path)) == 2 * store.SYNC_ROWS + 7
    assert len(syncs) == 3  # the last partial batch when the study ends
    monkeypatch.setattr(store, "SYNC_S", 0.0)  # the time bound alone: every row
    with store._Recorder(tmp_path) as rec:
        rec.write({"run": 0, "run_id": "again", "status": "ok"}, [])
        assert len(syncs) == 4
