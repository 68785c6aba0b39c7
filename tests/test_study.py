"""Studies: expansion, one run, engines, resume, outputs (trailersim.batch)."""

from __future__ import annotations

import json
import math
import runpy
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import trailersim.batch.engines as engines
from _helpers import study_dict
from trailersim.batch import (
    TIMING_COLUMNS,
    Axis,
    RunSpec,
    StudyError,
    benchmark_study,
    expand,
    format_summary,
    load_study,
    read_rows,
    run_one,
    run_study,
    study_from_dict,
    summarize,
)
from trailersim.cli.study import sweep
from trailersim.files import ScenarioFileError, scenario_from_dict
from trailersim.output.write import OutputExistsError
from trailersim.plotting import plot_study

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: a short base scenario: the paper's experiment cut to 1 s
SHORT = {"duration": 1.0}


def _study(axes: list[dict], mode: str = "grid", base: dict | None = None, **sweep) -> dict:
    return study_dict(axes, {**SHORT, **(base or {})}, mode, **sweep)


def _comparable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])


# ------------------------------------------------------------------------------- expansion


def test_grid_expansion_order_inputs_and_ids():
    study = load_study(EXAMPLES / "study_weights.toml")
    specs = expand(study)
    assert [s.index for s in specs] == list(range(9))
    assert [(s.inputs["mpc.Q"], s.inputs["params.d"]) for s in specs] == [
        (q, d) for q in (10.0, 100.0, 1000.0) for d in (0.3, 0.4, 0.5)]  # first axis slowest
    assert len({s.run_id for s in specs}) == 9
    assert [s.run_id for s in expand(load_study(EXAMPLES / "study_weights.toml"))] == [
        s.run_id for s in specs]  # stable
    built = scenario_from_dict(specs[5].scenario)
    assert built.controller.mpc.Q == (100.0,) * 4 and built.params.d == 0.5
    assert built.path == scenario_from_dict({}).path  # the rest is the base's (paper.toml)


def test_run_id_is_a_hash_of_the_canonical_scenario():
    one = study_from_dict(_study([{"field": "mpc.Q", "values": [100]}]))
    four = study_from_dict(_study([{"field": "mpc.Q", "values": [[100, 100, 100, 100]]}]))
    other = study_from_dict(_study([{"field": "mpc.Q", "values": [101]}]))
    assert expand(one)[0].run_id == expand(four)[0].run_id  # the same run, written two ways
    assert expand(one)[0].run_id != expand(other)[0].run_id
    with_report = study_from_dict({**_study([{"field": "mpc.Q", "values": [100]}]),
                                   "report": {"transient": 0.5}})
    assert expand(with_report)[0].run_id != expand(one)[0].run_id  # metrics settings count


def test_range_axes_grid_and_random():
    grid = study_from_dict(_study([{"field": "seed", "low": 3, "high": 6, "integer": True},
                                   {"field": "smc.surface_gain", "low": 1.0, "high": 100.0,
                                    "num": 3, "log": True}]))
    specs = expand(grid)
    assert [s.inputs["seed"] for s in specs[::3]] == [3, 4, 5, 6]
    assert [s.inputs["smc.surface_gain"] for s in specs[:3]] == pytest.approx([1.0, 10.0, 100.0])
    rnd = _study([{"field": "params.d", "low": 0.3, "high": 0.5},
                  {"field": "mpc.Q", "low": 1.0, "high": 1000.0, "log": True},
                  {"field": "seed", "low": 0, "high": 9, "integer": True}],
                 mode="random", samples=20, seed=1)
    a, b = expand(study_from_dict(rnd)), expand(study_from_dict(rnd))
    assert [s.run_id for s in a] == [s.run_id for s in b]  # deterministic
    d = np.array([s.inputs["params.d"] for s in a])
    q = np.array([s.inputs["mpc.Q"] for s in a])
    seeds = [s.inputs["seed"] for s in a]
    assert np.all((d >= 0.3) & (d <= 0.5)) and np.all((q >= 1) & (q <= 1000))
    assert all(isinstance(x, int) and 0 <= x <= 9 for x in seeds)
    rnd["sweep"]["seed"] = 2
    assert [s.run_id for s in expand(study_from_dict(rnd))] != [s.run_id for s in a]


def test_fields_swept_together_and_labels():
    study = study_from_dict(_study([{
        "field": ["path", "duration"],
        "values": [[{"kind": "circle", "radius": 2.0, "speed": 0.4}, 2.0],
                   [{"kind": "lotus"}, 1.5]],
        "labels": ["circle", "lotus"],
    }]))
    specs = expand(study)
    assert [s.inputs["path,duration"] for s in specs] == ["circle", "lotus"]
    assert [scenario_from_dict(s.scenario).duration for s in specs] == [2.0, 1.5]
    assert scenario_from_dict(specs[0].scenario).path.radius == 2.0


@pytest.mark.parametrize("change, fragment", [
    ({"sweep": {"axis": [{"field": "mpc.Qq", "values": [1]}]}},
     r"sweep\.axis\.0\.field: 'mpc\.Qq' is not a field of the base scenario .*did you mean 'Q'"),
    ({"sweep": {"axis": [{"field": "path.radius", "values": [1.0]}]}},
     r"sweep\.axis\.0\.field: 'path\.radius' is not a field .*unknown key"),
    ({"sweep": {"mode": "random", "axis": [{"field": "seed", "values": [1]}]}},
     r"sweep\.samples: missing"),
    ({"sweep": {"axis": [{"field": "seed", "values": [1], "low": 0, "high": 1}]}},
     r"sweep\.axis\.0: both values and low/high"),
    ({"sweep": {"axis": [{"field": "params.d", "low": 0.3, "high": 0.5}]}},
     r"sweep\.axis\.0\.num: missing"),
    ({"sweep": {"axis": [{"field": "seed", "values": [1]}], "mdoe": "grid"}},
     r"sweep\.mdoe: unknown key .*did you mean 'mode'"),
    ({"sweep": {"axis": [{"field": "seed", "values": [1]}, {"field": "seed", "values": [2]}]}},
     r"field 'seed' is swept twice"),
    ({"base": {"duration": -1.0}}, r"base\.duration: Scenario\.duration = -1\.0 is invalid"),
])
def test_study_file_errors_name_the_key(change, fragment):
    data = {**_study([{"field": "seed", "values": [1]}]), **change}
    with pytest.raises(ScenarioFileError, match=fragment):
        study_from_dict(data, source="s.toml")


def test_base_file_and_overrides(tmp_path):
    paper = (EXAMPLES / "paper.toml").as_posix()
    (tmp_path / "st.toml").write_text(
        f'[base]\nfile = "{paper}"\nduration = 3.0\n[base.path]\nscale = 0.2\n'
        '[sweep]\n[[sweep.axis]]\nfield = "seed"\nvalues = [0, 1]\n')
    study = load_study(tmp_path / "st.toml")
    scenario = scenario_from_dict(expand(study)[1].scenario)
    assert scenario.duration == 3.0 and scenario.seed == 1
    assert scenario.path.scale == 0.2 and scenario.path.turn_rate == 0.08  # merged into the lotus


# ------------------------------------------------------------------------------- one run


def test_run_one_row():
    spec = expand(study_from_dict(_study([{"field": "seed", "values": [4]}])))[0]
    row = run_one(spec)
    assert list(row)[:5] == ["run", "run_id", "seed", "status", "message"]
    assert row["status"] == "ok" and row["seed"] == 4
    for key in ("iae.er", "signed_area.ef", "swept_path_width_m", "qp.failures",
                "peak_torque_Nm.2", "final_window_rms.theta", "compute_time_s"):
        assert isinstance(row[key], (int, float)), key
    assert list(row)[-1] == "compute_time_s"


def test_a_failed_run_is_a_row():
    base = {"path": {"kind": "lane_change", "speed": 0.2, "offset": 1.0, "length": 1.5,
                     "start_x": 0.2}, "duration": 6.0, "disturbance": []}
    study = study_from_dict(_study([{"field": ["path.length", "mpc.Q"],
                                     "values": [[1.5, 100.0], [0.9, 100.0], [1.5, -1.0]]}],
                                   base=base))
    df = run_study(study, engine="serial", progress=False)
    assert df["status"].tolist() == ["ok", "refused", "invalid"]
    assert "turning radius" in df.loc[1, "message"]
    assert "mpc.Q" in df.loc[2, "message"] and "weights must be >= 0" in df.loc[2, "message"]
    assert math.isfinite(df.loc[0, "iae.er"]) and df.loc[1:, "iae.er"].isna().all()
    text = format_summary(df, study)
    assert text.splitlines()[0] == "3 runs: 1 ok, 1 refused, 1 invalid"
    assert "refused: runs 1; e.g. run 1: the path's turning radius" in text


def test_an_unexpected_exception_is_a_row(monkeypatch):
    spec = expand(study_from_dict(_study([{"field": "seed", "values": [0]}])))[0]

    def boom(scenario, controller=None):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr("trailersim.sim.simulate", boom)
    row = run_one(spec)
    assert row["status"] == "error" and row["message"] == "RuntimeError: solver exploded"


# ------------------------------------------------------------------------------- resume


def test_resume_skips_finished_runs(tmp_path, monkeypatch):
    calls = []
    real = engines.run_one

    def counting(spec: RunSpec):
        calls.append(spec.index)
        return real(spec)

    monkeypatch.setattr(engines, "run_one", counting)
    study = study_from_dict(_study([{"field": "seed", "values": [0, 1, 2, 3, 4]}]))
    out = tmp_path / "out"
    first = run_study(study, engine="serial", out=out, progress=False, plots=False)
    assert calls == [0, 1, 2, 3, 4]
    assert len(read_rows(out)) == 5

    calls.clear()
    again = run_study(study, engine="serial", out=out, progress=False, plots=False)
    assert calls == [] and again.attrs["timing"]["reused"] == 5
    pd.testing.assert_frame_equal(again, first)

    # a crash in the middle of a write: two rows lost, the last line torn
    lines = (out / "runs.jsonl").read_text().splitlines(keepends=True)
    (out / "runs.jsonl").write_text("".join(lines[:3]) + lines[3][:40])
    calls.clear()
    resumed = run_study(study, engine="serial", out=out, progress=False, plots=False)
    assert calls == [3, 4]
    pd.testing.assert_frame_equal(_comparable(resumed), _comparable(first))
    assert len(read_rows(out)) == 5

    # --no-resume recomputes everything
    calls.clear()
    run_study(study, engine="serial", out=out, progress=False, plots=False, resume=False)
    assert calls == [0, 1, 2, 3, 4]


def test_an_interrupted_study_resumes(tmp_path, monkeypatch):
    real = engines.run_one
    calls = []

    def interrupted_at_third(spec):
        calls.append(spec.index)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(spec)

    monkeypatch.setattr(engines, "run_one", interrupted_at_third)
    study = study_from_dict(_study([{"field": "seed", "values": [0, 1, 2, 3]}]))
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_study(study, engine="serial", out=out, progress=False)
    assert sorted(r["seed"] for r in read_rows(out).values()) == [0, 1]
    assert not (out / "results.parquet").exists()
    calls.clear()
    monkeypatch.setattr(engines, "run_one", lambda spec: (calls.append(spec.index),
                                                            real(spec))[1])
    df = run_study(study, engine="serial", out=out, progress=False)
    assert calls == [2, 3] and df["status"].tolist() == ["ok"] * 4


def test_a_different_study_in_the_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    a = study_from_dict(_study([{"field": "seed", "values": [0]}]))
    b = study_from_dict(_study([{"field": "seed", "values": [0, 1]}]))
    run_study(a, engine="serial", out=out, progress=False, plots=False)
    with pytest.raises(OutputExistsError, match="different study"):
        run_study(b, engine="serial", out=out, progress=False)
    df = run_study(b, engine="serial", out=out, progress=False, force=True, plots=False)
    assert df.attrs["timing"]["reused"] == 1 and df.attrs["timing"]["computed"] == 1


# ------------------------------------------------------------------------------- engines


@pytest.fixture(scope="module")
def small_study():
    return study_from_dict(_study(
        [{"field": "seed", "values": [0, 1, 2]}, {"field": "params.d", "values": [0.35, 0.45]}],
        base={"duration": 2.0, "disturbance": [{"kind": "uniform_noise", "low": -0.05,
                                                "high": 0.05, "hold": 0.1}]}))


@pytest.fixture(scope="module")
def serial_table(small_study):
    return run_study(small_study, engine="serial", progress=False)


def test_processes_engine_gives_the_serial_table(small_study, serial_table, tmp_path):
    df = run_study(small_study, engine="processes", workers=2, out=tmp_path, progress=False)
    assert df["status"].tolist() == ["ok"] * 6
    assert df["iae.er"].nunique() == 6  # the seeds and d matter
    pd.testing.assert_frame_equal(_comparable(df), _comparable(serial_table))
    back = pd.read_parquet(tmp_path / "results.parquet")
    pd.testing.assert_frame_equal(back, df)
    csv = pd.read_csv(tmp_path / "results.csv")
    assert list(csv.columns) == list(df.columns) and len(csv) == 6
    assert np.array_equal(csv["iae.er"].to_numpy(), df["iae.er"].to_numpy())  # full precision
    summary = pd.read_csv(tmp_path / "summary.csv", index_col="metric")
    assert summary.loc["iae.er", "n"] == 6
    assert summary.loc["iae.er", "max"] == df["iae.er"].max()
    assert sorted(p.name for p in tmp_path.glob("plot_*.png")) == ["plot_hist.png",
                                                                   "plot_vs_params.d.png"]


def test_dask_local_cluster_gives_the_same_table(small_study, serial_table):
    df = run_study(small_study, engine="dask", scheduler="local", workers=2, progress=False)
    pd.testing.assert_frame_equal(_comparable(df), _comparable(serial_table))
    assert df.attrs["timing"]["engine"] == "dask"


def crash_on_run_1(spec: RunSpec) -> dict:
    """Runs in a spawned worker: run 1 kills its process, as a segfault would."""
    if spec.index == 1:
        import os

        os._exit(3)
    return run_one(spec)


def test_a_run_that_kills_its_worker_is_a_row_and_the_others_complete(small_study):
    specs = expand(small_study)[:3]
    rows = sorted(engines.run_processes(specs, 2, func=crash_on_run_1), key=lambda r: r["run"])
    assert [r["run"] for r in rows] == [0, 1, 2]
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert "worker process died" in rows[1]["message"]


def test_an_existing_cluster_by_address(small_study, serial_table, tmp_path):
    """What docs/scenarios.md tells a cluster's users: `dask scheduler`, `dask worker`, then
    --scheduler tcp://host:port (here all on the loopback interface)."""
    import subprocess
    import sys

    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard", "--host", "127.0.0.1"]
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--port", "0",
                               "--scheduler-file", str(sched_file), *common],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(300):
            if sched_file.is_file() and sched_file.stat().st_size > 0:
                break
            assert procs[0].poll() is None, "dask scheduler exited"
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address,
                                       "--nworkers", "1", "--nthreads", "1", *common],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
        df = run_study(small_study, scheduler=address, progress=False)
        pd.testing.assert_frame_equal(_comparable(df), _comparable(serial_table))
        assert df.attrs["timing"]["workers"] is None  # the cluster's own
    finally:
        for proc in reversed(procs):
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_an_unreachable_scheduler_is_a_clear_error(small_study):
    import dask

    with (dask.config.set({"distributed.comm.timeouts.connect": "1s"}),
          pytest.raises(StudyError, match="nothing listens there")):
        run_study(small_study, scheduler="tcp://127.0.0.1:1", progress=False)


def test_benchmark_function(small_study):
    timing = benchmark_study(small_study, engine="serial")
    assert timing["computed"] == 6 and timing["ok"] == 6 and timing["runs_per_s"] > 0


# ------------------------------------------------------------------------------- summary, plots


def test_summary_statistics(serial_table):
    s = summarize(serial_table, ["iae.er", "swept_path_width_m"])
    x = serial_table["iae.er"]
    assert s.loc["iae.er", "mean"] == pytest.approx(x.mean())
    assert s.loc["iae.er", "std"] == pytest.approx(x.std())
    assert s.loc["iae.er", "worst_run"] == serial_table.loc[x.idxmax(), "run"]
    text = format_summary(serial_table, metrics=["iae.er"])
    worst = serial_table.loc[x.idxmax()]
    assert f"{int(worst['run'])} (seed={worst['seed']}, params.d={worst['params.d']})" in text


def test_plot_study_figures(small_study, serial_table):
    figs = plot_study(serial_table, small_study, metrics=["iae.er", "iae.ef"])
    assert len(figs) == 2  # the histogram over the seeds, the metrics against d
    hist, vs_d = figs
    assert hist.axes[0].get_xlabel() == "iae.er"
    assert vs_d.axes[0].get_xlabel() == "params.d"
    import matplotlib.pyplot as plt

    for f in figs:
        plt.close(f)


# ------------------------------------------------------------------------------- CLI, script


def test_sweep_command(tmp_path):
    paper = (EXAMPLES / "paper.toml").as_posix()
    (tmp_path / "st.toml").write_text(
        f'name = "cli"\nbase = "{paper}"\n[sweep]\n[[sweep.axis]]\nfield = "mpc.Q"\n'
        'values = [50.0, 200.0]\n')
    out = tmp_path / "out"
    args = [str(tmp_path / "st.toml"), "--out", str(out), "--workers", "1", "--duration", "1",
            "--no-plots"]
    res = CliRunner().invoke(sweep, args)
    assert res.exit_code == 0, res.output
    assert "2 runs: 2 ok" in res.output and "iae.er" in res.output
    assert {"results.parquet", "results.csv", "summary.csv", "runs.jsonl",
            "study.toml"} <= {p.name for p in out.iterdir()}
    res = CliRunner().invoke(sweep, args)  # nothing left to do
    assert res.exit_code == 0 and "0 runs computed, 2 reused" in res.output
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\n[[sweep.axis]]\nfield = "mpc.Qq"\nvalues = [1]\n')
    res = CliRunner().invoke(sweep, [str(bad), "--out", str(tmp_path / "o2")])
    assert res.exit_code == 2
    assert res.output.strip().startswith(f"trailersim: error: {bad}: sweep.axis.0.field:")


def test_example_studies_load():
    seeds = load_study(EXAMPLES / "study_seeds.toml")
    assert len(expand(seeds)) == 100 and seeds.axes[0].fields == ("seed",)
    base = scenario_from_dict(seeds.base)
    assert base.duration == 40.0 and len(base.disturbance.terms) == 2
    assert len(expand(load_study(EXAMPLES / "study_weights.toml"))) == 9


def test_notebook_script_runs(capsys):
    namespace = runpy.run_path(str(EXAMPLES / "notebook_study.py"), run_name="example")
    df, figures = namespace["main"](seeds=3, duration=1.0, progress=False)
    assert df["status"].tolist() == ["ok"] * 3 and len(figures) == 1
    assert "3 runs: 3 ok" in capsys.readouterr().out
    import matplotlib.pyplot as plt

    plt.close("all")


def test_axis_dataclass_in_python():
    study = study_from_dict(_study([{"field": "seed", "values": [0]}]))
    bigger = study.replace(axes=(Axis(fields=("seed",), values=(0, 1, 2)),))
    assert [s.inputs["seed"] for s in expand(bigger)] == [0, 1, 2]
    assert json.loads(json.dumps(bigger.to_dict()))["sweep"]["axis"][0]["values"] == [0, 1, 2]
