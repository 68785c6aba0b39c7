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


# ------------------------------------------------------------------ the bench's Monte Carlo


@pytest.mark.parametrize("field, value", [("n_runs", 0), ("n_runs", 10_001), ("n_runs", True),
                                          ("n_runs", 2.0), ("workers", 0), ("repeats", 0)])
def test_the_monte_carlo_refuses_bad_counts_naming_them(field, value):
    from trailersim.bench.monte_carlo import monte_carlo
    from trailersim.errors import SettingsError

    with pytest.raises(SettingsError, match=rf"^{field} = {value!r} is invalid") as err:
        monte_carlo(**{field: value})
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("n", [1, 3])
def test_the_monte_carlo_study_holds_one_run_per_seed(n):
    """The smallest count the bench allows (``--mc-runs 1``) is a study of one seed."""
    import tomllib

    from trailersim.batch.study import expand
    from trailersim.batch.study_file import study_from_dict
    from trailersim.bench.monte_carlo import study_text

    runs = expand(study_from_dict(tomllib.loads(study_text(n))))
    assert [r.scenario["seed"] for r in runs] == list(range(n))


def test_bench_mc_runs_out_of_range_is_one_line():
    from click.testing import CliRunner

    from trailersim.cli import main

    res = CliRunner().invoke(main, ["bench", "--mc-only", "--mc-runs", "0"])
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and "--mc-runs" in lines[0]


def test_bench_mc_only_runs_that_figure_alone(tmp_path, monkeypatch):
    import json

    from click.testing import CliRunner

    import trailersim.bench.monte_carlo as mc
    import trailersim.bench.suite as suite
    from trailersim.cli import main

    asked = []

    def fake(n_runs, workers=2, repeats=5):
        asked.append((n_runs, workers))
        return {"wall_s": 3.0, "floor_s": 2.0, "ratio": 1.5, "simulate_ms": 40.0, "runs": n_runs,
                "rows": n_runs, "ok": n_runs, "workers": workers, "cpu_s": 5.0,
                "simulate_cpu_ms": 40.0, "cpu_ratio": 1.25, "run_in_worker_ms_median": 45.0,
                "load_average_1min_at_start": 0.1}

    monkeypatch.setattr(mc, "monte_carlo", fake)
    monkeypatch.setattr(suite, "run_benchmarks", lambda **kw: pytest.fail("the whole suite ran"))
    res = CliRunner().invoke(main, ["bench", "--mc-only", "--mc-runs", "50", "--json",
                                    str(tmp_path / "b.json")])
    assert res.exit_code == 0, res.output
    assert asked == [(50, 2)]
    data = json.loads((tmp_path / "b.json").read_text())
    assert data["mc50_s"] == 3.0 and data["mc50_floor_s"] == 2.0 and data["mc50_ratio"] == 1.5
    assert "sweep ÷ floor: 1.50" in res.output


def test_the_probe_starts_every_worker_at_once():
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from trailersim.batch import engines

    ex = ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn"),
                             initializer=engines._worker_init)
    try:
        probes = engines._start_probes(ex, 2)
        assert len(ex._processes) == 2  # both started before the first run is submitted
        engines._probe(probes)
    finally:
        ex.shutdown()


@pytest.fixture
def started_pools(monkeypatch):
    """Every StartedPool that run_study makes, recorded."""
    from trailersim.batch import engines

    made = []

    class Recorded(engines.StartedPool):
        def __init__(self, workers):
            super().__init__(workers)
            made.append(self)

    monkeypatch.setattr(engines, "StartedPool", Recorded)
    return made


def test_the_workers_start_before_the_study_is_expanded_and_run_it(started_pools):
    study = study_from_dict(study_dict([{"field": "seed", "values": [0, 1, 2]}],
                                       {"duration": 0.3}))
    df = run_study(study, engine="processes", workers=2, progress=False)
    serial = run_study(study, engine="serial", progress=False)
    assert len(started_pools) == 1 and started_pools[0].taken
    pd.testing.assert_frame_equal(_rows(df), _rows(serial))


def test_a_started_pool_ends_when_the_study_is_refused(started_pools, tmp_path):
    import multiprocessing

    from trailersim.errors import OutputExistsError

    (tmp_path / "other.txt").write_text("not a study")
    study = study_from_dict(study_dict([{"field": "seed", "values": [0, 1]}], {"duration": 0.3}))
    with pytest.raises(OutputExistsError):
        run_study(study, engine="processes", workers=2, out=tmp_path, progress=False)
    assert len(started_pools) == 1
    assert not started_pools[0].executor._processes
    assert not multiprocessing.active_children()


def test_no_pool_is_started_ahead_for_a_resumed_study(started_pools, tmp_path):
    study = study_from_dict(study_dict([{"field": "seed", "values": [0, 1]}], {"duration": 0.3}))
    run_study(study, engine="serial", out=tmp_path, progress=False, plots=False)
    again = run_study(study, engine="processes", out=tmp_path, progress=False, plots=False)
    assert started_pools == [] and again.attrs["timing"]["computed"] == 0


def test_runs_sharing_a_plan_are_computed_together_whatever_the_axis_order(planner_calls,
                                                                          monkeypatch):
    # the path is the fastest axis: in index order every run would change the plan
    monkeypatch.setattr(setup, "REF_CACHE_MAX_ENTRIES", 1)
    scales = [1.0, 1.05, 1.1]
    study = study_from_dict(study_dict(
        [{"field": "seed", "values": [0, 1, 2]}, {"field": "path.scale", "values": scales}],
        SHORT))
    df = run_study(study, engine="serial", progress=False)
    assert len(planner_calls) == 3  # one per path, not one per run
    assert list(df["run"]) == list(range(9))  # the table in index order all the same
    assert list(df["path.scale"]) == scales * 3
