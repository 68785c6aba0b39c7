"""The command line's contract (docs/robustness.md): every refusal is one line before the
work, every output path is checked first, Ctrl-C is one line and exit 130, and no leftover
blocks a rerun."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import trailersim.batch as study_mod
import trailersim.bench.suite as bench_suite
import trailersim.experiments.paper as paper_mod
import trailersim.experiments.robustness as robustness_mod
import trailersim.sim as simulation_mod
from trailersim.cli import main
from trailersim.errors import SettingsError
from trailersim.output.write import MANIFEST
from trailersim.sim import Scenario, loop, simulate
from trailersim.sim import disturbance as dist
from trailersim.sim.compiled import CompiledStepper
from trailersim.sim.faults import MAX_LISTED_QP_FAILURES, Faults

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def invoke(args, **kw):
    return CliRunner().invoke(main, [str(a) for a in args], **kw)


def one_line_error(result, status: int = 2) -> str:
    """Exit ``status``, exactly one non-empty line, ``trailersim: error: …``, no traceback."""
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == status, (result.exit_code, result.output, result.exception)
    assert isinstance(result.exception, SystemExit), result.exception
    assert len(lines) == 1, result.output
    assert lines[0].startswith("trailersim: error: ") and "Traceback" not in result.output
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Every expensive entry point fails the test if it is reached."""

    def forbidden(*a, **k):
        raise AssertionError("the work started before the refusal")

    monkeypatch.setattr(paper_mod, "run_paper", forbidden)
    monkeypatch.setattr(robustness_mod, "run_robustness", forbidden)
    monkeypatch.setattr(bench_suite, "run_benchmarks", forbidden)
    monkeypatch.setattr(simulation_mod, "simulate", forbidden)
    monkeypatch.setattr(study_mod, "run_study", forbidden)


# -- 16: click's own usage errors are one line ----------------------------------------------


@pytest.mark.parametrize("args, fragment", [
    (["paper", "--bogus"], "--bogus"),
    (["paper", "--seed", "-3"], "--seed"),
    (["paper", "--duration"], "--duration"),
    (["robustness", "--workers", "0"], "--workers"),
    (["run"], "SCENARIO.toml"),
    (["sweep", "a.toml", "b.toml"], "b.toml"),
    (["bench", "--json", "."], "--json"),
    (["no-such-command"], "no-such-command"),
])
def test_click_usage_errors_are_one_line_naming_the_option(args, fragment):
    line = one_line_error(invoke(args))
    assert fragment in line and "--help" in line


def test_bare_command_shows_the_help_not_an_error_line():
    result = invoke([])
    assert "Usage: trailersim" in result.output and "Commands:" in result.output
    assert "trailersim: error" not in result.output


def test_help_and_version_still_work():
    assert invoke(["--help"]).exit_code == 0 and invoke(["paper", "--help"]).exit_code == 0
    assert "version" in invoke(["--version"]).output


def test_no_message_says_numberss(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[path]\nkind = "waypoints"\nspeed = 0.2\npoints = "x"\n')
    line = one_line_error(invoke(["run", path, "--out", tmp_path / "o"]))
    message = line.split("path.points", 1)[1]  # the file's path names this test
    assert "numbers" in message and "numberss" not in message


# -- 6: robustness --duration -----------------------------------------------------------------


@pytest.mark.parametrize("value", ["0.0005", "nan", "inf", "1e300", "-1", "0"])
def test_robustness_refuses_a_bad_duration_in_one_line(tmp_path, no_work, value):
    line = one_line_error(invoke(["robustness", "--out", tmp_path / "r", "--duration", value]))
    assert "--duration" in line and (value in line or f"{float(value):g}" in line)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "1e300", "0.0005"])
def test_paper_refuses_a_bad_duration_in_one_line(tmp_path, no_work, value):
    line = one_line_error(invoke(["paper", "--out", tmp_path / "p", "--duration", value]))
    assert "--duration" in line


# -- 4: every output path is checked before the work ------------------------------------------


def _impossible(tmp_path: Path, kind: str) -> Path:
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    return {"proc": Path("/proc/trailersim-no/out"), "sys": Path("/sys/trailersim-no"),
            "file": blocker / "sub", "is-file": blocker}[kind]


@pytest.mark.parametrize("kind", ["proc", "sys", "file", "is-file"])
@pytest.mark.parametrize("command", ["paper", "robustness", "run", "sweep", "bench"])
def test_an_impossible_output_path_is_refused_before_the_work(tmp_path, no_work, command, kind):
    out = _impossible(tmp_path, kind)
    args = {
        "paper": ["paper", "--out", out, "--duration", "1"],
        "robustness": ["robustness", "--out", out, "--duration", "1"],
        "run": ["run", EXAMPLES / "paper.toml", "--out", out, "--duration", "1"],
        "sweep": ["sweep", EXAMPLES / "study_seeds.toml", "--out", out],
        "bench": ["bench", "--json", out / "b.json" if kind != "is-file" else out / "x"],
    }[command]
    line = one_line_error(invoke(args))
    assert ("--out" in line or "--json" in line) and str(out) in line


def test_bench_json_is_checked_before_the_benchmarks(tmp_path, no_work):
    (tmp_path / "a-dir").mkdir()
    line = one_line_error(invoke(["bench", "--json", tmp_path / "a-dir", "--quick"]))
    assert "--json" in line


# -- 5: robustness reruns into its own folder -------------------------------------------------


@pytest.fixture
def two_cases(monkeypatch):
    real = robustness_mod.default_cases
    monkeypatch.setattr(robustness_mod, "default_cases", lambda duration: real(duration)[:2])


def test_robustness_reruns_into_its_own_folder_and_with_force(tmp_path, two_cases):
    out = tmp_path / "rob"
    args = ["robustness", "--out", out, "--duration", "0.3", "--workers", "1"]
    assert invoke(args).exit_code == 0
    again = invoke(args)
    assert again.exit_code == 0, again.output
    forced = invoke(args + ["--force"])
    assert forced.exit_code == 0, forced.output
    other = invoke(["robustness", "--out", out, "--duration", "0.2", "--workers", "1"])
    assert "different run" in one_line_error(other)
    other = invoke(["robustness", "--out", out, "--duration", "0.2", "--workers", "1", "--force"])
    assert other.exit_code == 0, other.output
    assert json.loads((out / "robustness.json").read_text())["run"]["duration"] == 0.2


def test_robustness_accepts_its_output_written_before_the_manifest(tmp_path, two_cases):
    out = tmp_path / "rob"
    args = ["robustness", "--out", out, "--duration", "0.3", "--workers", "1"]
    assert invoke(args).exit_code == 0
    (out / MANIFEST).unlink()  # a folder written by an earlier version: robustness.json only
    assert invoke(args).exit_code == 0


# -- 11: one Ctrl-C convention, and no leftover that blocks a rerun ---------------------------


def _interrupt(*a, **k):
    raise KeyboardInterrupt


def _interrupted_line(result) -> str:
    """Exit 130 and one line on stderr (beside the progress bar's label), no traceback."""
    lines = [line for line in result.stderr.splitlines()
             if line.strip() and not line.startswith("cases")]
    assert "Traceback" not in result.output
    assert result.exit_code == 130, (result.exit_code, result.output)
    assert len(lines) == 1 and lines[0].startswith("trailersim: interrupted"), result.output
    return lines[0]


def test_interrupted_run_while_writing_can_be_rerun(tmp_path, monkeypatch):
    import trailersim.plotting as plotting

    out = tmp_path / "o"
    args = ["run", EXAMPLES / "paper.toml", "--out", out, "--duration", "0.3"]
    real = plotting.run_figures
    monkeypatch.setattr(plotting, "run_figures", _interrupt)
    _interrupted_line(invoke(args))
    assert (out / "scenario.toml").exists() and not (out / "metrics.json").exists()
    monkeypatch.setattr(plotting, "run_figures", real)
    rerun = invoke(args)
    assert rerun.exit_code == 0, rerun.output
    assert (out / "metrics.json").exists()


def test_interrupted_run_simulation_exits_130_keeping_the_completed_part(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = CompiledStepper.run_fused

    def interrupt_at_3(self, *a, **k):  # Ctrl-C at the 3th MPC sample: one sample per call
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(loop, "WHOLE_CHUNK", 100)
    monkeypatch.setattr(CompiledStepper, "run_fused", interrupt_at_3)
    out = tmp_path / "o"
    args = ["run", EXAMPLES / "paper.toml", "--out", out, "--duration", "1", "--no-figures"]
    result = invoke(args)
    assert result.exit_code == 130, result.output
    assert json.loads((out / "metrics.json").read_text())["status"] == "interrupted"
    assert "trailersim: interrupted; the completed part of the run is kept" in result.output
    monkeypatch.setattr(CompiledStepper, "run_fused", real)
    assert invoke(args).exit_code == 0


def test_interrupted_paper_writes_nothing_and_leaves_no_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(paper_mod, "run_paper", _interrupt)
    out = tmp_path / "new" / "o"
    assert "nothing was written" in _interrupted_line(invoke(["paper", "--out", out]))
    assert not (tmp_path / "new").exists()


def test_interrupted_paper_in_a_used_folder_leaves_it_as_it_was(tmp_path, monkeypatch):
    out = tmp_path / "o"
    assert invoke(["paper", "--out", out, "--duration", "0.2", "--no-figures"]).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    monkeypatch.setattr(paper_mod, "run_paper", _interrupt)
    _interrupted_line(invoke(["paper", "--out", out, "--duration", "0.3", "--force"]))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_interrupted_robustness_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(robustness_mod, "run_robustness", _interrupt)
    out = tmp_path / "r"
    _interrupted_line(invoke(["robustness", "--out", out, "--duration", "1"]))
    assert not out.exists()


def test_interrupted_bench_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(bench_suite, "run_benchmarks", _interrupt)
    _interrupted_line(invoke(["bench", "--json", tmp_path / "b.json"]))
    assert not (tmp_path / "b.json").exists()


def test_ctrl_c_outside_a_commands_handler_is_one_line(tmp_path, monkeypatch):
    import trailersim.files as sf

    monkeypatch.setattr(sf, "load_scenario", _interrupt)
    _interrupted_line(invoke(["run", EXAMPLES / "paper.toml", "--out", tmp_path / "o"]))


# -- 15: after --force only the new run's files remain, never a foreign file -----------------


def _scenario(tmp_path: Path, vehicle: str) -> Path:
    text = (EXAMPLES / "paper.toml").read_text().replace('vehicle = "active"',
                                                           f'vehicle = "{vehicle}"')
    path = tmp_path / f"{vehicle}.toml"
    path.write_text(text)
    return path


def test_forced_run_removes_the_previous_runs_files_and_keeps_foreign_ones(tmp_path):
    out = tmp_path / "o"
    first = invoke(["run", _scenario(tmp_path, "active"), "--out", out, "--duration", "0.3"])
    assert first.exit_code == 0, first.output
    active_files = {p.name for p in out.iterdir() if p.name.startswith(("active", "timeseries"))}
    assert "timeseries_active.csv" in active_files and len(active_files) > 2
    (out / "notes.txt").write_text("mine")
    passive = ["run", _scenario(tmp_path, "passive"), "--out", out, "--duration", "0.3"]
    assert "--force" in one_line_error(invoke(passive))
    forced = invoke(passive + ["--force"])
    assert forced.exit_code == 0, forced.output
    names = {p.name for p in out.iterdir()}
    assert not names & active_files, names & active_files
    assert "timeseries_passive.csv" in names and "metrics.json" in names
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "metrics.json").read_text())["run"]["scenario"].endswith(
        "passive.toml")


def test_rerun_of_the_same_run_without_figures_keeps_its_figures(tmp_path):
    out = tmp_path / "o"
    args = ["run", EXAMPLES / "paper.toml", "--out", out, "--duration", "0.3"]
    assert invoke(args).exit_code == 0
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs and invoke(args + ["--no-figures"]).exit_code == 0
    assert {p.name for p in out.glob("*.png")} == pngs


def test_a_manifest_never_makes_trailersim_remove_a_file_outside_the_folder(tmp_path):
    out = tmp_path / "o"
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    args = ["run", EXAMPLES / "paper.toml", "--out", out, "--duration", "0.3", "--no-figures"]
    assert invoke(args).exit_code == 0
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["files"] += ["../victim.txt", str(victim), ".", ".."]
    (out / MANIFEST).write_text(json.dumps(manifest))
    other = ["run", EXAMPLES / "paper.toml", "--out", out, "--duration", "0.2", "--no-figures",
             "--force"]
    assert invoke(other).exit_code == 0
    assert victim.read_text() == "keep"


# -- 15: a run shorter than the transient -----------------------------------------------------


def test_metrics_of_a_run_shorter_than_the_transient_use_the_whole_run_and_say_so():
    res = simulate(Scenario.paper(duration=5.0))
    m = res.metrics()
    assert m["after_transient_from_s"] == 0.0 and "whole run" in m["notes"][0]
    # the trailer starts 0.2 m off the path (eq. 46 initial error): over the whole run, not at
    # the last sample only
    late_only = res.metrics(transient=4.999)
    assert m["max_trailer_offset_m"] > late_only["max_trailer_offset_m"]
    assert "notes" not in late_only and "after_transient_from_s" not in late_only


def test_paper_tables_say_when_the_run_is_shorter_than_the_transient(tmp_path):
    result = invoke(["paper", "--out", tmp_path / "p", "--duration", "2", "--no-figures"])
    assert result.exit_code == 0 and "over the whole run" in result.output


# -- 3: knobs that multiply work or memory are bounded ---------------------------------------


@pytest.mark.parametrize("cls", [dist.UniformNoise, dist.PaperDisturbance])
@pytest.mark.parametrize("hold", [1e-8, 1e-300, 5e-324])
def test_a_hold_below_the_limit_is_refused_at_construction(cls, hold):
    with pytest.raises(SettingsError, match=rf"{cls.__name__}\.hold .*{dist.MIN_HOLD_S:g}"):
        cls(hold=hold)


def test_the_number_of_draws_is_bounded_with_the_fix_in_the_message():
    with pytest.raises(SettingsError, match="more than the limit.*use a hold of at least"):
        dist.UniformNoise(high=1.0, hold=1e-6).sample(np.array([0.0, 200.0]))
    with pytest.raises(SettingsError, match="PaperDisturbance.hold"):
        dist.PaperDisturbance(start=-1e9, end=1e9).sample(np.array([0.0, 80.0]))


def test_draws_generated_in_blocks_equal_the_draws_generated_at_once():
    t = np.linspace(0.0, 3.0, 3001)
    got = dist.UniformNoise(high=1.0, hold=1e-6, seed=3).sample(t)
    k = np.maximum(np.floor(t / 1e-6 + 1e-9), 0).astype(int)
    want = np.random.default_rng(3).random((k.max() + 1, 3))[k]
    np.testing.assert_array_equal(got, want)


def test_a_scenario_file_with_a_tiny_hold_is_refused_in_one_line(tmp_path, no_work):
    path = tmp_path / "s.toml"
    path.write_text("duration = 1.0\n[[disturbance]]\nkind = \"uniform_noise\"\nhigh = 0.1\n"
                    "hold = 1e-8\n")
    line = one_line_error(invoke(["run", path, "--out", tmp_path / "o"]))
    assert "hold" in line and "1e-08" in line


def test_listed_qp_failures_are_bounded():
    with pytest.raises(SettingsError, match="qp_failure_rate"):
        Faults(qp_failures=range(MAX_LISTED_QP_FAILURES + 1))
    assert len(Faults(qp_failures=range(10)).qp_failures) == 10


def test_faults_have_no_dead_any_property():
    assert not hasattr(Faults, "any")


@pytest.mark.parametrize("command,marker", [
    (["paper", "--duration", "2"], "metrics.json"),
    (["robustness", "--duration", "1", "--workers", "1"], "robustness.json"),
])
def test_sigint_in_a_real_process_is_one_line_130_nothing_posing_as_complete_and_reruns(
        tmp_path, command, marker):
    """Ctrl-C (SIGINT to a real process, inside its first simulation): exit 130 with one line,
    no file that marks a complete output, and the same command then completes."""
    from _helpers import interrupt_cli

    out = tmp_path / "o"
    code, stdout, err = interrupt_cli([*command, "--out", out], simulation=1)
    assert code == 130, err
    lines = [ln for ln in err.splitlines() if ln.strip()]  # a progress bar's lines before it
    assert lines[-1].startswith("trailersim: interrupted") and sum(
        "interrupted" in ln or "rror" in ln for ln in lines) == 1, err
    assert "Traceback" not in err and not (out / marker).exists()
    again = CliRunner().invoke(main, [*command, "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert (out / marker).is_file()


def _interrupted_once(err: str) -> None:
    """Ctrl-C's one line: the last of stderr (a progress bar's lines may come before it), the
    only one that speaks of an interruption or an error, and no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("trailersim: interrupted"), err
    assert sum("interrupted" in ln or "rror" in ln for ln in lines) == 1, err
    assert "Traceback" not in err, err


def test_sigint_in_a_real_sweep_is_one_line_130_no_tables_and_the_rerun_resumes(tmp_path):
    """Ctrl-C (to the whole process group, as a terminal sends it: the workers too) once the
    first run is recorded: exit 130 with one line; the finished rows are kept in runs.jsonl,
    and no table (results.parquet, results.csv, summary.csv) poses as the study's; the same
    command then reuses them and computes the rest."""
    from _helpers import interrupt_cli
    from trailersim.batch import read_rows

    study = tmp_path / "s.toml"
    # enough runs that the signal lands before the last (a 2-s run takes some 3 ms)
    n = 600
    study.write_text('base = {duration = 2.0}\n[sweep]\n[[sweep.axis]]\nfield = "seed"\n'
                     f"low = 0\nhigh = {n - 1}\ninteger = true\n")
    out = tmp_path / "o"
    command = ["sweep", study, "--out", out, "--workers", "1", "--no-plots"]
    rows = out / "runs.jsonl"
    recorded = lambda: rows.is_file() and b"\n" in rows.read_bytes()  # noqa: E731 (a row)
    code, _, err = interrupt_cli(command, when=recorded, group=True)
    assert code == 130, err
    _interrupted_once(err)
    kept = read_rows(out)
    assert 1 <= len(kept) < n, len(kept)
    assert not any((out / n).exists() for n in ("results.parquet", "results.csv",
                                                "summary.csv"))
    again = CliRunner().invoke(main, [str(a) for a in command])
    assert again.exit_code == 0, again.output
    assert f"{n - len(kept)} runs computed" in again.output
    assert f"{len(kept)} reused" in again.output
    import pandas as pd

    table = pd.read_parquet(out / "results.parquet")
    assert sorted(table["seed"]) == list(range(n)) and (table["status"] == "ok").all()


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    """A run folder of ``trailersim run`` (4 s of the paper's scenario, 40 frames at 10 fps)."""
    out = tmp_path_factory.mktemp("animate") / "run"
    result = CliRunner().invoke(main, ["run", str(Path(__file__).resolve().parents[1]
                                                  / "examples" / "paper.toml"),
                                       "--duration", "4", "--no-figures", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


@pytest.mark.parametrize("frame", [1, 25])
def test_sigint_in_a_real_animate_is_one_line_130_no_animation_and_the_rerun_completes(
        run_folder, frame):
    """Ctrl-C (to the process group: ffmpeg too) before a frame is drawn: exit 130 with one
    line; no animation (MP4, GIF or their temporary files) is left, and the folder's manifest
    is as before; the same command then writes both."""
    from _helpers import interrupt_cli
    from trailersim.plotting.animation import ANIMATION_FILES

    for name in ANIMATION_FILES:  # (from the other moment's rerun)
        (run_folder / name).unlink(missing_ok=True)
    before = sorted(p.name for p in run_folder.iterdir())
    manifest = (run_folder / MANIFEST).read_bytes()
    code, _, err = interrupt_cli(["animate", run_folder], frame=frame, group=True)
    assert code == 130, err
    _interrupted_once(err)
    assert sorted(p.name for p in run_folder.iterdir()) == before
    assert (run_folder / MANIFEST).read_bytes() == manifest
    again = CliRunner().invoke(main, ["animate", str(run_folder)])
    assert again.exit_code == 0, again.output
    assert all((run_folder / name).stat().st_size > 0 for name in ANIMATION_FILES)
    assert set(ANIMATION_FILES) <= set(json.loads((run_folder / MANIFEST).read_text())["files"])


# -- a folder where a rerun writes a file: refused before the work, not a traceback after it --


@pytest.mark.parametrize("command,name", [
    ("run", "metrics.json"), ("run", "timeseries_active.csv"), ("sweep", "results.csv"),
    ("sweep", ".lock"), ("sweep", "summary.csv"), ("tune", "best.toml"),
])
def test_a_folder_in_place_of_an_output_file_is_refused_before_the_work(
        tmp_path, no_work, monkeypatch, command, name):
    import trailersim.batch.tuning as tuning_mod

    monkeypatch.setattr(tuning_mod, "run_tuning", lambda *a, **k: pytest.fail("tuned"))
    out = tmp_path / "o"
    out.mkdir()
    if command == "run":  # the folder of an earlier run of the same command
        args = ["run", EXAMPLES / "paper.toml", "--out", out, "--duration", "0.3"]
        manifest = {"run": None, "complete": True, "files": ["metrics.json",
                                                             "timeseries_active.csv"]}
        (out / MANIFEST).write_text(json.dumps(manifest))
    elif command == "sweep":
        args = ["sweep", EXAMPLES / "study_seeds.toml", "--out", out]
        import trailersim.batch.runner as runner  # (run_study itself checks the folder)

        monkeypatch.setattr(study_mod, "run_study", runner.run_study)
        import trailersim.batch.engines as engines

        monkeypatch.setattr(engines, "run_processes", lambda *a, **k: pytest.fail("ran"))
    else:
        args = ["tune", EXAMPLES / "dob.toml", "--trials", "2", "--out", out]
    (out / name).mkdir()
    line = one_line_error(invoke(args))
    assert f"{name} is a folder" in line and str(out) in line


@pytest.mark.parametrize("group", [True, False], ids=["the group", "trailersim alone"])
def test_sigint_while_the_gif_is_made_is_130_and_leaves_the_animation_there_as_it_was(
        run_folder, group):
    """Ctrl-C once the MP4's frames are drawn and ffmpeg makes the GIF (to the process group,
    as a terminal sends it, or to trailersim alone, which then ends ffmpeg): exit 130 and one
    line; the animation already in the folder (MP4 and GIF of an earlier command), the
    manifest and the listing are as they were — no MP4 of the new rendering beside the old
    GIF, no temporary file; the same command then replaces both."""
    from _helpers import interrupt_cli
    from trailersim.plotting.animation import ANIMATION_FILES

    if not all((run_folder / n).is_file() for n in ANIMATION_FILES):
        assert CliRunner().invoke(main, ["animate", str(run_folder)]).exit_code == 0
    before = {p.name: p.read_bytes() for p in run_folder.iterdir()}
    args = ["animate", run_folder, "--fps", "4" if group else "5"]  # (not what is there)
    code, _, err = interrupt_cli(args, gif=True, group=group)
    assert code == 130, err
    _interrupted_once(err)
    assert {p.name: p.read_bytes() for p in run_folder.iterdir()} == before
    if group:  # (once is enough)
        again = CliRunner().invoke(main, [str(a) for a in args])
        assert again.exit_code == 0, again.output
        assert all((run_folder / n).read_bytes() != before[n] for n in ANIMATION_FILES)
