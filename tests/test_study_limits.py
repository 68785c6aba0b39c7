"""Studies and input files at their limits (docs/robustness.md): refused in one line before
any run, never a traceback, a lost table or an orphaned process."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pandas as pd
import psutil
import pytest
from click.testing import CliRunner

import trailersim.batch.engines as engines
import trailersim.batch.runner as runner
from _helpers import study_dict
from trailersim.batch import (
    MAX_RUNS,
    METRIC_NAMES,
    Axis,
    Study,
    load_study,
    read_rows,
    run_study,
    study_from_dict,
)
from trailersim.batch.runner import MAX_WORKERS
from trailersim.batch.store import LOCK_FILE
from trailersim.cli import main
from trailersim.errors import ScenarioFileError, SettingsError, StudyError, TrailersimWarning
from trailersim.files import load_scenario, read_waypoints_csv
from trailersim.files.inputs import MAX_INPUT_BYTES, MAX_NESTING

SRC = Path(__file__).resolve().parents[1] / "src"

#: the paper's experiment cut short
SHORT = {"duration": 0.3}


def _study(axes: list[dict], mode: str = "grid", report: dict | None = None, **sweep) -> dict:
    return study_dict(axes, SHORT, mode, report, **sweep)


def _cli(args: list[str]):
    result = CliRunner().invoke(main, args)
    return result, [line for line in result.output.splitlines() if line.strip()]


def _one_line_error(args: list[str], *fragments: str) -> str:
    """Run the CLI; assert exit status 2 and one line ``trailersim: error: ...``."""
    result, lines = _cli(args)
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    errors = [line for line in lines if line.startswith("trailersim: error:")]
    assert len(errors) == 1, result.output
    for f in fragments:
        assert f in errors[0], errors[0]
    return errors[0]


# ----------------------------------------------------------------------- 1: mixed-type columns


def test_an_axis_of_mixed_types_is_written_as_text(tmp_path):
    study = study_from_dict(_study([{"field": "mpc.Q", "values": [100.0, [100, 100, 50, 50]]},
                                    {"field": "planner", "values": ["paper"]}]))
    out = tmp_path / "out"
    df = run_study(study, engine="serial", out=out, progress=False, plots=False)
    assert df["status"].tolist() == ["ok", "ok"]
    table = pd.read_parquet(out / "results.parquet")
    assert table["mpc.Q"].tolist() == ["100.0", "[100, 100, 50, 50]"]
    assert table["iae.er"].tolist() == df["iae.er"].tolist()  # the metrics as they were
    csv = pd.read_csv(out / "results.csv")
    assert len(csv) == 2 and csv["mpc.Q"].tolist() == ["100.0", "[100, 100, 50, 50]"]


def test_a_number_and_a_string_in_one_column_are_written(tmp_path):
    study = study_from_dict(_study([{"field": "duration", "values": [0.3, "path"]}]))
    out = tmp_path / "out"
    run_study(study, engine="serial", out=out, progress=False, plots=False)
    assert pd.read_parquet(out / "results.parquet")["duration"].tolist() == ["0.3", "path"]


# ----------------------------------------------------------------------- 2: size of a study


@pytest.mark.parametrize("data, count", [
    (_study([{"field": "seed", "values": [1]}], mode="random", samples=1_000_000_000),
     "1,000,000,000 runs"),
    (_study([{"field": "seed", "low": 0, "high": 1e9, "integer": True}]), "1,000,000,001 runs"),
    (_study([{"field": "seed", "low": 0, "high": 99_999, "integer": True},
             {"field": "mpc.rho", "low": 0.0, "high": 1.0, "num": 100_000}]),
     "10,000,000,000 runs"),
    (_study([{"field": "seed", "low": 0, "high": 1, "num": 10**40}]), "more than 10^15 runs"),
])
def test_a_study_too_large_is_refused_before_anything_is_built(data, count):
    t0 = time.perf_counter()
    with pytest.raises(ScenarioFileError, match=f"more than the limit of {MAX_RUNS:,}") as exc:
        study_from_dict(data)
    assert count in str(exc.value) and len(str(exc.value).splitlines()) == 1
    assert time.perf_counter() - t0 < 5  # counted, not built


def test_a_study_built_in_python_is_bounded_too():
    """A study checks itself when it is made: in Python as from a file, and when replaced."""
    study = study_from_dict(_study([{"field": "seed", "values": [0]}]))
    axes = (Axis(("seed",), low=0, high=1e9, integer=True),)
    with pytest.raises(ScenarioFileError, match=f"more than the limit of {MAX_RUNS:,}"):
        Study(base=study.base, axes=axes)
    with pytest.raises(ScenarioFileError, match=f"more than the limit of {MAX_RUNS:,}"):
        study.replace(axes=axes)


def test_a_study_at_the_limit_is_accepted():
    study = study_from_dict(_study([{"field": "seed", "low": 0, "high": MAX_RUNS - 1,
                                     "integer": True}]))
    assert study.run_count == MAX_RUNS


# ----------------------------------------------------------------------- 8: the scheduler


@pytest.mark.parametrize("address", ["tcp://", "tcp://127.0.0.1", "tcp://127.0.0.1:99999",
                                     "http://127.0.0.1:8786", "127.0.0.1:port", "::::"])
def test_a_malformed_scheduler_address_is_one_line(tmp_path, address):
    study_file = tmp_path / "s.toml"
    study_file.write_text('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                          'values = [0]\n')
    _one_line_error(["sweep", str(study_file), "--out", str(tmp_path / "o"), "--scheduler",
                     address], "not a scheduler address", "tcp://HOST:PORT")
    assert not (tmp_path / "o").exists()  # refused before anything


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_refused_connection_fails_fast():
    study = study_from_dict(_study([{"field": "seed", "values": [0]}]))
    port = _free_port()
    t0 = time.perf_counter()
    with pytest.raises(StudyError, match="connection refused"):
        run_study(study, scheduler=f"tcp://127.0.0.1:{port}", progress=False)
    assert time.perf_counter() - t0 < 5


# ----------------------------------------------------------------------- 9: signals


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_workers_end_with_the_sweep(tmp_path, sig):
    study_file = tmp_path / "s.toml"
    study_file.write_text('base = {duration = 20.0}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                          'low = 0\nhigh = 399\ninteger = true\n')  # (still running at the signal)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(SRC), "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "trailersim.cli", "sweep", str(study_file),
                             "--out", str(out), "--workers", "2", "--no-plots"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    children: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # until the workers have finished a run
            children = _descendants(proc.pid)
            if (out / "runs.jsonl").is_file() and (out / "runs.jsonl").stat().st_size > 0:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.2)
        children = _descendants(proc.pid)
        assert len(children) >= 2  # the pool's workers (and the resource tracker)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
        assert proc.returncode == (143 if sig == signal.SIGTERM else 130)
        assert "Traceback" not in err
        assert ("terminated" if sig == signal.SIGTERM else "interrupted") in err
        gone, alive = psutil.wait_procs(children, timeout=5)
        assert alive == [], [p.cmdline() for p in alive]
        assert len(read_rows(out)) >= 1  # the finished rows are kept
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for p in children:
            if p.is_running():
                p.kill()


def test_ctrl_c_on_a_local_dask_cluster_is_quiet(tmp_path):
    pytest.importorskip("distributed")
    study_file = tmp_path / "s.toml"
    study_file.write_text('base = {duration = 20.0}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                          'low = 0\nhigh = 399\ninteger = true\n')  # (still running at the signal)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(SRC), "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "trailersim.cli", "sweep", str(study_file),
                             "--out", str(out), "--workers", "2", "--no-plots", "--scheduler",
                             "local"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # its own group, as in a terminal
    children: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if (out / "runs.jsonl").is_file() and (out / "runs.jsonl").stat().st_size > 0:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.2)
        children = _descendants(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: every process of the group
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "Traceback" not in err and " - WARNING - " not in err, err
        assert err.rstrip().splitlines()[-1].startswith(
            "trailersim: interrupted; the finished runs")
        _, alive = psutil.wait_procs(children, timeout=10)
        assert alive == []
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for p in children:
            if p.is_running():
                p.kill()


# ----------------------------------------------------------------------- 10: workers


def test_workers_are_bounded(tmp_path):
    study = study_from_dict(_study([{"field": "seed", "values": [0]}]))
    with pytest.raises(SettingsError, match=f"from 1 to {MAX_WORKERS}"):
        run_study(study, workers=MAX_WORKERS + 1, progress=False)
    study_file = tmp_path / "s.toml"
    study_file.write_text('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                          'values = [0]\n')
    _one_line_error(["sweep", str(study_file), "--out", str(tmp_path / "o"), "--workers",
                     "1000"], "workers = 1000", str(MAX_WORKERS))


def test_robustness_workers_are_bounded(tmp_path):
    _one_line_error(["robustness", "--out", str(tmp_path / "o"), "--duration", "1",
                     "--workers", "1000"], "workers = 1000", str(MAX_WORKERS))
    assert not (tmp_path / "o").exists()


def test_workers_are_capped_at_the_runs_and_warned_above_the_cores(monkeypatch):
    study = study_from_dict(_study([{"field": "seed", "values": [0, 1]}]))
    monkeypatch.setattr(runner.os, "cpu_count", lambda: 1)
    with pytest.warns(TrailersimWarning, match="more than the 1 cores"):
        df = run_study(study, engine="serial", workers=8, progress=False)
    assert df.attrs["timing"]["workers"] == 2


def test_the_warning_is_one_line_on_the_command_line(tmp_path, monkeypatch):
    monkeypatch.setattr(runner.os, "cpu_count", lambda: 1)
    study_file = tmp_path / "s.toml"
    study_file.write_text('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                          'values = [0, 1]\n')
    monkeypatch.setattr(engines, "run_processes", engines.run_serial)  # no pool in the test
    result, lines = _cli(["sweep", str(study_file), "--out", str(tmp_path / "o"), "--workers",
                          "2", "--no-plots"])
    assert result.exit_code == 0, result.output
    warned = [line for line in lines if line.startswith("trailersim: warning")]
    assert warned == ["trailersim: warning: workers = 2 is more than the 1 cores of this "
                      "machine: the runs will not go faster, and each worker takes memory"]


# ----------------------------------------------------------------------- 12: --no-resume


def test_no_resume_replaces_the_rows_only_when_the_new_ones_exist(tmp_path, monkeypatch):
    study = study_from_dict(_study([{"field": "seed", "values": [0, 1, 2]}]))
    out = tmp_path / "out"
    run_study(study, engine="serial", out=out, progress=False, plots=False)
    before = (out / "runs.jsonl").read_bytes()
    table = (out / "results.parquet").read_bytes()
    real, calls = engines.run_one, []

    def interrupted_at_second(spec):
        calls.append(spec.index)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(spec)

    monkeypatch.setattr(engines, "run_one", interrupted_at_second)
    with pytest.raises(KeyboardInterrupt):
        run_study(study, engine="serial", out=out, progress=False, plots=False, resume=False)
    assert (out / "runs.jsonl").read_bytes() == before  # the finished rows are all there
    assert (out / "results.parquet").read_bytes() == table
    assert len(read_rows(out)) == 3
    monkeypatch.setattr(engines, "run_one", real)
    df = run_study(study, engine="serial", out=out, progress=False, plots=False, resume=False)
    assert df.attrs["timing"]["computed"] == 3
    after = (out / "runs.jsonl").read_bytes()
    assert after != before and len(after.splitlines()) == 3  # the new rows, once each
    assert not (out / "runs.jsonl.new").exists()


# ----------------------------------------------------------------------- 13, 14: study values


@pytest.mark.parametrize("data, fragment", [
    (_study([{"field": "seed", "values": [1]}], mode="random", samples=2, seed=-1),
     "sweep.seed: negative (got -1"),
    (_study([{"field": "seed", "low": 0, "high": float("inf"), "integer": True}]),
     "sweep.axis.0.high: not a finite number (got inf"),
    (_study([{"field": "params.d", "low": 0.3, "high": float("inf"), "num": 3}]),
     "sweep.axis.0.high: not a finite number (got inf"),
    (_study([{"field": "params.d", "low": float("-inf"), "high": 0.5, "num": 3}]),
     "sweep.axis.0.low: not a finite number (got -inf"),
    (_study([{"field": "seed", "low": 0, "high": 1e30, "integer": True}]),
     "integer range beyond 2^53"),
    (_study([{"field": "seed", "low": 0, "high": 1e30, "integer": True}], mode="random",
            samples=3), "integer range beyond 2^53"),
    (_study([{"field": "seed", "low": 0.2, "high": 0.7, "integer": True}]),
     "no integer from low to high (got low = 0.2, high = 0.7"),
    (_study([{"field": "seed", "values": [0]}], report={"metrics": ["no.such"]}),
     "report.metrics.0: unknown metric (got 'no.such'"),
    (_study([{"field": "seed", "values": [0]}], report={"metrics": ["iae.err"]}),
     "did you mean 'iae.er'?"),
    (_study([{"field": "seed", "values": [0]}], report={"final_window": float("nan")}),
     "report.final_window: not a finite time >= 0 (got nan"),
    (_study([{"field": "seed", "values": [0]}], report={"transient": -1.0}),
     "report.transient: not a finite time >= 0 (got -1.0"),
])
def test_study_values_that_would_crash_or_mislead_are_refused(data, fragment):
    with pytest.raises(ScenarioFileError) as exc:
        study_from_dict(data)
    assert fragment in str(exc.value), str(exc.value)


def test_a_grid_of_repeated_integers_is_warned():
    with pytest.warns(TrailersimWarning, match="num = 7 points of 0 .. 2 rounded to integers "
                                               "are 3 distinct values"):
        study = study_from_dict(_study([{"field": "seed", "low": 0, "high": 2, "num": 7,
                                         "integer": True}]))
    assert study.run_count == 7
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrailersimWarning)
        study_from_dict(_study([{"field": "seed", "low": 0, "high": 10, "num": 6,
                                 "integer": True}]))  # 0, 2, ..., 10: no repeat


def test_every_metric_of_a_run_is_a_known_name():
    from trailersim.batch.engines import _flatten
    from trailersim.geometry.site import Site
    from trailersim.sim import Scenario, simulate

    names = set()
    # with a site (the site.* keys) and one trailer wheel pair (its wheels' swept.* keys)
    site = Site([{"name": "a", "kind": "rack", "polygon": [[0, 0], [1, 0], [1, 1], [0, 1]]}])
    for vehicle in ("active", "passive"):
        sc = Scenario.paper(vehicle=vehicle, duration=0.5)
        one_pair = sc.replace(site=site, geometry=sc.vehicle_geometry.replace(
            trailer_wheelbase=0.0))
        for s in (sc, one_pair):
            names |= {k for k, _ in _flatten(simulate(s).metrics()) if k != "status"}
    assert names | {"compute_time_s"} == set(METRIC_NAMES)


TOML_CASES = {
    "random_seed_negative": ('base = {duration = 0.3}\n[sweep]\nmode = "random"\nsamples = 2\n'
                             'seed = -1\n[[sweep.axis]]\nfield = "seed"\nvalues = [1]\n',
                             "sweep.seed"),
    "integer_inf": ('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\nlow = 0\n'
                    'high = inf\ninteger = true\n', "sweep.axis.0.high"),
    "integer_1e30": ('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                     'low = 0\nhigh = 1e30\ninteger = true\n', "sweep.axis.0"),
    "low_310_digits": ('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "params.d"'
                       '\nlow = 1' + "0" * 310 + '\nhigh = 2\nnum = 2\n',
                       "sweep.axis.0.low: too large for a number"),
    "integer_5000_digits": ('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                            'low = 0\nhigh = 1\nnum = 1' + "0" * 5000 + '\n', "4300 digits"),
    "nested_2000": ("a = " + "[" * 2000 + "]" * 2000 + "\n", "nested too deeply"),
}


@pytest.mark.parametrize("name", sorted(TOML_CASES))
def test_study_files_that_crashed_are_one_line(tmp_path, name):
    text, fragment = TOML_CASES[name]
    path = tmp_path / "s.toml"
    path.write_text(text)
    _one_line_error(["sweep", str(path), "--out", str(tmp_path / "o")], fragment)


def test_a_310_digit_integer_for_a_float_key_of_a_scenario(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[params]\nd = 1" + "0" * 310 + "\n")
    with pytest.raises(ScenarioFileError, match="params.d: too large for a number"):
        load_scenario(path)
    _one_line_error(["run", str(path), "--out", str(tmp_path / "o")], "params.d")


def test_nesting_up_to_the_limit_is_read(tmp_path):
    from trailersim.files import read_toml

    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * (MAX_NESTING - 1) + "]" * (MAX_NESTING - 1) + "\n")
    assert read_toml(path)["a"] is not None
    path.write_text("a = " + "[" * MAX_NESTING + "]" * MAX_NESTING + "\n")
    with pytest.raises(ScenarioFileError, match="nested too deeply"):
        read_toml(path)


@pytest.mark.parametrize("line", [b'{"run_id": "x", "status": "ok"\xff}', b'\xff\xfe',
                                  b'{"run_id": [1, 2]}', b'[1, 2]', b'{"run_id": "a", '
                                  b'"_inputs": 5}', b'[' * 5000 + b']' * 5000])
def test_a_bad_line_of_runs_jsonl_is_skipped_with_a_warning(tmp_path, line):
    study = study_from_dict(_study([{"field": "seed", "values": [0, 1]}]))
    out = tmp_path / "out"
    run_study(study, engine="serial", out=out, progress=False, plots=False)
    rows = (out / "runs.jsonl").read_bytes().splitlines(keepends=True)
    (out / "runs.jsonl").write_bytes(rows[0] + line + b"\n")  # run 1's row replaced
    with pytest.warns(TrailersimWarning, match="line 2"):
        assert len(read_rows(out)) == 1
    with pytest.warns(TrailersimWarning):
        df = run_study(study, engine="serial", out=out, progress=False, plots=False)
    assert df.attrs["timing"]["computed"] == 1 and df["status"].tolist() == ["ok", "ok"]


def test_a_bad_line_is_one_warning_line_on_the_command_line(tmp_path):
    study_file = tmp_path / "s.toml"
    study_file.write_text('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                          'values = [0]\n')
    out = tmp_path / "out"
    run_study(load_study(study_file), engine="serial", out=out, progress=False, plots=False)
    with open(out / "runs.jsonl", "ab") as fh:
        fh.write(b'{"run_id": [1, 2]}\n')
    result, lines = _cli(["sweep", str(study_file), "--out", str(out), "--no-plots"])
    assert result.exit_code == 0, result.output
    assert [line for line in lines if line.startswith("trailersim: warning")] == [
        f"trailersim: warning: {out / 'runs.jsonl'}: skipped 1 line(s) that are not rows of a "
        "study (first: line 2); their runs are computed again"]


def test_a_torn_last_line_is_dropped_without_a_warning(tmp_path):
    study = study_from_dict(_study([{"field": "seed", "values": [0, 1]}]))
    out = tmp_path / "out"
    run_study(study, engine="serial", out=out, progress=False, plots=False)
    data = (out / "runs.jsonl").read_bytes()
    (out / "runs.jsonl").write_bytes(data[: len(data) - 20])  # a crash mid-write
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrailersimWarning)
        run_study(study, engine="serial", out=out, progress=False, plots=False)
        assert len(read_rows(out)) == 2
    assert all(json.loads(x) for x in (out / "runs.jsonl").read_bytes().splitlines())


# ----------------------------------------------------------------------- 16: the output lock


def test_a_second_study_on_one_folder_is_refused(tmp_path):
    study = study_from_dict(_study([{"field": "seed", "values": [0]}]))
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time\n"
         f"fd = os.open({str(out / LOCK_FILE)!r}, os.O_RDWR | os.O_CREAT)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX)\nos.write(fd, str(os.getpid()).encode())\n"
         "print('locked', flush=True)\ntime.sleep(60)\n"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(StudyError, match=f"another study is running in this folder "
                                             f"\\(process {holder.pid}\\)"):
            run_study(study, engine="serial", out=out, progress=False, plots=False)
        assert not (out / "runs.jsonl").exists() and not (out / "study.toml").exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone, and with it the lock
    df = run_study(study, engine="serial", out=out, progress=False, plots=False)
    assert df["status"].tolist() == ["ok"]
    fd = os.open(out / LOCK_FILE, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # released when the study ended
    finally:
        os.close(fd)


def test_the_lock_is_one_line_on_the_command_line(tmp_path):
    study_file = tmp_path / "s.toml"
    study_file.write_text('base = {duration = 0.3}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                          'values = [0]\n')
    out = tmp_path / "out"
    out.mkdir()
    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        _one_line_error(["sweep", str(study_file), "--out", str(out)],
                        "another study is running in this folder")
    finally:
        os.close(fd)


# ----------------------------------------------------------------------- 16: input files


def test_dev_zero_is_refused_after_the_limit(tmp_path):
    t0 = time.perf_counter()
    _one_line_error(["run", "/dev/zero", "--out", str(tmp_path / "o")],
                    "/dev/zero: larger than 64 MiB")
    scenario = tmp_path / "s.toml"
    scenario.write_text('[path]\nkind = "waypoints"\ncsv = "/dev/zero"\nspeed = 0.3\n')
    _one_line_error(["run", str(scenario), "--out", str(tmp_path / "o")],
                    "path.csv: /dev/zero: larger than 64 MiB")
    assert time.perf_counter() - t0 < 20
    assert MAX_INPUT_BYTES == 64 * 1024 * 1024


def test_a_file_at_the_limit_is_read(tmp_path):
    path = tmp_path / "big.csv"
    head, points = b"x,y\n", b"0.0,0.0\n1.0,0.5\n"
    lines, rest = divmod(MAX_INPUT_BYTES - len(head) - len(points), 1024)
    with open(path, "wb") as fh:
        fh.write(head + (b"#" * 1023 + b"\n") * lines + b"#" * (rest - 1) + b"\n" + points)
    assert path.stat().st_size == MAX_INPUT_BYTES
    assert read_waypoints_csv(path).tolist() == [[0.0, 0.0], [1.0, 0.5]]


def test_a_latin1_waypoint_file_names_the_file_and_the_byte(tmp_path):
    (tmp_path / "route.csv").write_bytes(b"x,y\n0,0\n1,2 # caf\xe9\n")
    scenario = tmp_path / "s.toml"
    scenario.write_text('[path]\nkind = "waypoints"\ncsv = "route.csv"\nspeed = 0.3\n')
    _one_line_error(["run", str(scenario), "--out", str(tmp_path / "o")],
                    "route.csv: not UTF-8 text: byte 0xe9 at offset 17")
    with pytest.raises(ScenarioFileError, match="byte 0xe9 at offset 17"):
        read_waypoints_csv(tmp_path / "route.csv")


def test_a_latin1_scenario_names_the_file_and_the_byte(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_bytes(b'# caf\xe9\nduration = 1.0\n')
    _one_line_error(["run", str(scenario), "--out", str(tmp_path / "o")],
                    "s.toml: not UTF-8 text: byte 0xe9 at offset 5")


def test_a_csv_field_beyond_the_csv_module_limit_is_one_line(tmp_path):
    (tmp_path / "route.csv").write_text("x,y\n" + '"' + "1" * 200_000 + "\n")
    with pytest.raises(ScenarioFileError, match="not a CSV file"):
        read_waypoints_csv(tmp_path / "route.csv")


@pytest.mark.parametrize("data, kept", [
    (b"", b""), (b"a\n", b"a\n"), (b"a\nbc", b"a\n"), (b"abcdefghij", b""),
    (b"row one\n" + b"x" * 50, b"row one\n"), (b"1\n2\n" + b"y" * 7, b"1\n2\n"),
])
def test_a_torn_tail_is_cut_at_the_last_newline(tmp_path, data, kept):
    from trailersim.batch.store import _drop_torn_tail

    path = tmp_path / "runs.jsonl"
    path.write_bytes(data)
    _drop_torn_tail(path, chunk=3)  # several chunks back
    assert path.read_bytes() == kept
