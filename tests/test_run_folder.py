"""Reading a run folder back (animate, export, report): a damaged or edited file is one line,
exit status 2, before any work; the work is bounded by the run's own scenario."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from trailersim.cli import main
from trailersim.output.write import record_files

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CSV = "timeseries_active.csv"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("rf") / "run"
    res = CliRunner().invoke(main, ["run", str(EXAMPLES / "paper.toml"), "--out", str(out),
                                    "--duration", "1", "--no-figures"])
    assert res.exit_code == 0, res.output
    return out


def _copy(run_dir, tmp_path) -> Path:
    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    return folder


def _edit_csv(folder: Path, column: str, edit) -> None:
    """``edit(values)`` -> the column's new values (strings), written back in place."""
    path = folder / CSV
    lines = path.read_text().splitlines()
    names = [h.partition(" [")[0] for h in lines[0].split(",")]
    i = names.index(column)
    rows = [ln.split(",") for ln in lines[1:]]
    for r, v in zip(rows, edit([r[i] for r in rows])):
        r[i] = v
    path.write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n")


def _one_line(args, *words):
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trailersim: error: "), res.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _both(folder, tmp_path, *words):
    """animate and export refuse the folder in one line (nothing written)."""
    _one_line(["animate", str(folder), "--fps", "1", "--out", str(tmp_path / "a.mp4")], *words)
    _one_line(["export", str(folder), "--format", "commonroad", "--rate", "1", "--out",
               str(tmp_path / "c.xml")], *words)
    assert not (tmp_path / "a.mp4").exists() and not (tmp_path / "c.xml").exists()


@pytest.mark.parametrize("edit,words", [
    (lambda v: [*v[:-1], "30"], ("column t", "30.0", "past the run's duration of 1 s")),
    (lambda v: [*v[:-1], "1e12"], ("column t", "1000000000000.0", "past the run's duration")),
    (lambda v: [*v[:3], "nan", *v[4:]], ("column t, row 4", "nan", "not a finite number")),
    (lambda v: [v[0], *("-" + x for x in v[1:])], ("column t, row 2", "must increase")),
    (lambda v: [*v[:5], v[3], *v[6:]], ("column t, row 6", "must increase")),
])
def test_an_edited_time_column_is_refused_in_one_line(run_dir, tmp_path, edit, words):
    folder = _copy(run_dir, tmp_path)
    _edit_csv(folder, "t", edit)
    _both(folder, tmp_path, CSV, *words)
    _one_line(["report", str(folder), "--no-animation"], CSV, *words)


def test_a_non_finite_position_is_refused_in_one_line(run_dir, tmp_path):
    folder = _copy(run_dir, tmp_path)
    _edit_csv(folder, "x1", lambda v: [*v[:2], "inf", *v[3:]])
    _both(folder, tmp_path, CSV, "column x1, row 3", "inf")


def test_a_trains_scenario_beside_a_one_trailer_time_series_is_refused(run_dir, tmp_path):
    """Another run's scenario.toml: not the one whose id the metrics record; in a folder whose
    metrics record none (an older version's), the time series has not the train's columns."""
    import json

    from trailersim.files import dump_scenario, load_scenario

    folder = _copy(run_dir, tmp_path)
    dump_scenario(load_scenario(EXAMPLES / "tugger_train.toml"), folder / "scenario.toml")
    _both(folder, tmp_path, "scenario.toml: is not the scenario of the run", "run.scenario_id")
    m = json.loads((folder / "metrics.json").read_text())
    del m["run"]["scenario_id"]
    (folder / "metrics.json").write_text(json.dumps(m))
    _both(folder, tmp_path, CSV, "has no column theta1")


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("rfs")
    (root / "s.toml").write_text(
        f'name = "s"\n[base]\nfile = "{(EXAMPLES / "paper.toml").as_posix()}"\nduration = 0.5\n'
        '[sweep]\nmode = "grid"\n[[sweep.axis]]\nfield = "seed"\nvalues = [0, 1]\n')
    res = CliRunner().invoke(main, ["sweep", str(root / "s.toml"), "--out", str(root / "study"),
                                    "--workers", "1", "--no-plots"])
    assert res.exit_code == 0, res.output
    return root / "study"


@pytest.mark.parametrize("name", ["summary.csv", "study.toml", "results.csv"])
def test_a_study_file_that_is_not_utf8_is_one_line_for_report(study_dir, tmp_path, name):
    folder = tmp_path / "study"
    shutil.copytree(study_dir, folder)
    path = folder / name
    path.write_bytes(path.read_bytes()[:20] + b"\xff\xfe" + path.read_bytes()[20:])
    _one_line(["report", str(folder)], str(path), "not UTF-8 text: byte 0xff at offset 20")
    assert not (folder / "report.html").exists()


@pytest.mark.parametrize("name", ["metrics.json", CSV, "scenario.toml"])
def test_a_run_folder_file_past_the_input_cap_is_refused_before_reading(run_dir, tmp_path,
                                                                        name):
    from trailersim.files.inputs import MAX_INPUT_BYTES

    folder = _copy(run_dir, tmp_path)
    with open(folder / name, "r+b") as fh:  # sparse: no disk, and never read
        fh.truncate(MAX_INPUT_BYTES + 1)
    for args in (["report", str(folder), "--no-animation"],
                 ["animate", str(folder), "--out", str(tmp_path / "a.mp4")],
                 ["export", str(folder), "--format", "commonroad", "--out",
                  str(tmp_path / "c.xml")]):
        _one_line(args, name, f"{MAX_INPUT_BYTES + 1:,} bytes, larger than the 64 MiB")


def test_a_read_only_run_folder_exports_and_animates_to_another_folder(run_dir, tmp_path,
                                                                      monkeypatch):
    from trailersim import report

    def read_only(out, data):  # what writing into a read-only folder does (as root: it would not)
        raise PermissionError(13, "Permission denied", str(out))

    monkeypatch.setattr(report, "_write_manifest", read_only)
    folder = _copy(run_dir, tmp_path)
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for args in (["export", str(folder), "--format", "commonroad", "--out",
                  str(elsewhere / "c.xml")],
                 ["animate", str(folder), "--fps", "2", "--out", str(elsewhere / "a.mp4")]):
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 0, res.output
    assert {p.name for p in elsewhere.iterdir()} == {"c.xml", "a.mp4", "a.gif"}
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


@pytest.mark.parametrize("args,words", [
    (["animate", "{run}", "--fps", "1e-300", "--out", "{tmp}/a.mp4"], ("--fps", "[0.1, 60]")),
    (["animate", "{run}", "--fps", "0.05", "--out", "{tmp}/a.mp4"], ("--fps", "[0.1, 60]")),
    (["export", "{run}", "--format", "commonroad", "--rate", "1e-300", "--out", "{tmp}/c.xml"],
     ("--rate 1e-300 is invalid", "at least 0.1")),
])
def test_frame_and_state_rates_are_bounded_below(run_dir, tmp_path, args, words):
    _one_line([a.format(run=run_dir, tmp=tmp_path) for a in args], *words)
    assert not list(tmp_path.iterdir())


def test_report_says_which_metrics_are_not_finite(run_dir, tmp_path):
    import json

    folder = _copy(run_dir, tmp_path)
    m = json.loads((folder / "metrics.json").read_text())
    m["iae"]["ef"], m["swept_path_width_m"] = math.nan, math.inf
    (folder / "metrics.json").write_text(json.dumps(m))
    record_files(folder, [folder / "metrics.json"])  # (as if its run had written them)
    res = CliRunner().invoke(main, ["report", str(folder), "--no-animation"])
    assert res.exit_code == 0, res.output
    warnings = [ln for ln in res.output.splitlines() if ln.startswith("trailersim: warning:")]
    assert len(warnings) == 1 and "metrics.json: 2 value(s) are not finite" in warnings[0]
    assert "iae.ef = nan" in warnings[0] and "swept_path_width_m = inf" in warnings[0]
    html = (folder / "report.html").read_text()
    assert 'id="non-finite"' in html and "iae.ef = nan" in html


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("rfp") / "paper"
    res = CliRunner().invoke(main, ["paper", "--out", str(out), "--duration", "0.5",
                                    "--no-figures"])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.parametrize("seed", ["x", -1, 1.5])
def test_a_bad_recorded_seed_names_metrics_json(paper_dir, tmp_path, seed):
    import json

    folder = tmp_path / "paper"
    shutil.copytree(paper_dir, folder)
    m = json.loads((folder / "metrics.json").read_text())
    m["run"]["seed"] = seed
    (folder / "metrics.json").write_text(json.dumps(m))
    for args in (["report", str(folder), "--no-animation"],
                 ["animate", str(folder), "--out", str(tmp_path / "a.mp4")]):
        _one_line(args, str(folder / "metrics.json"), f"run.seed = {seed!r}")


# -- damage that kept the files readable: cut at a row, a digit changed, an emptied file ------


def _commands(folder, tmp_path):
    return [["report", str(folder), "--no-animation"],
            ["animate", str(folder), "--fps", "1", "--out", str(tmp_path / "a.mp4")],
            ["export", str(folder), "--format", "commonroad", "--rate", "1", "--out",
             str(tmp_path / "c.xml")]]


def test_a_time_series_cut_at_a_row_is_refused_as_cut_short(run_dir, tmp_path):
    folder = _copy(run_dir, tmp_path)
    lines = (folder / CSV).read_text().splitlines(keepends=True)
    (folder / CSV).write_text("".join(lines[:len(lines) // 2]))
    for args in _commands(folder, tmp_path):
        _one_line(args, CSV, "is not 1.0 s, where the run ended", "cut short")


def test_a_digit_changed_in_a_file_the_run_wrote_is_refused_naming_it(run_dir, tmp_path):
    """The time series and metrics still parse, and are still plausible, with one digit
    changed: the SHA-256 the manifest records tells them from what the run wrote."""
    folder = _copy(run_dir, tmp_path)
    for name in (CSV, "metrics.json"):
        path = folder / name
        data = path.read_bytes()
        i = data.index(b"0.", len(data) // 2) + 2  # a digit after a decimal point
        path.write_bytes(data[:i] + (b"1" if data[i:i + 1] != b"1" else b"2") + data[i + 1:])
        for args in _commands(folder, tmp_path):
            _one_line(args, str(path), "is not the file trailersim wrote", "SHA-256",
                      ".trailersim-files.json")
        path.write_bytes(data)
    assert CliRunner().invoke(main, _commands(folder, tmp_path)[2]).exit_code == 0


def test_an_emptied_scenario_is_refused_not_read_as_the_default(run_dir, tmp_path):
    """An empty scenario.toml loads as the default scenario (the paper's: here the same
    vehicle): the run's metrics record the id of the scenario that ran."""
    folder = _copy(run_dir, tmp_path)
    (folder / "scenario.toml").write_text("")
    for args in _commands(folder, tmp_path):
        _one_line(args, "scenario.toml: is not the scenario of the run", "run.scenario_id")


def test_an_empty_time_series_is_one_line_without_numpys_warning(run_dir, tmp_path):
    import warnings

    folder = _copy(run_dir, tmp_path)
    (folder / CSV).write_text("")
    for args in _commands(folder, tmp_path):
        with warnings.catch_warnings(record=True) as caught:  # (a line of its own on stderr)
            warnings.simplefilter("always")
            _one_line(args, CSV, "not a trailersim time series", "missing")
        assert not caught, [str(w.message) for w in caught]


def test_a_paper_folder_without_one_of_its_time_series_is_refused(paper_dir, tmp_path):
    folder = tmp_path / "paper"
    shutil.copytree(paper_dir, folder)
    (folder / "timeseries_active.csv").unlink()
    for args in _commands(folder, tmp_path):
        _one_line(args, "a paper folder holds timeseries_active.csv and timeseries_passive.csv",
                  "not timeseries_passive.csv")


def test_a_run_folder_without_its_time_series_names_the_file(run_dir, tmp_path):
    folder = _copy(run_dir, tmp_path)
    (folder / CSV).unlink()
    for args in _commands(folder, tmp_path):
        _one_line(args, f"holds no {CSV}, the time series of its run")


def test_notes_that_are_not_a_list_are_shown_not_a_traceback(run_dir, tmp_path):
    import json

    folder = _copy(run_dir, tmp_path)
    m = json.loads((folder / "metrics.json").read_text())
    m["notes"] = 5
    (folder / "metrics.json").write_text(json.dumps(m))
    record_files(folder, [folder / "metrics.json"])  # (as if its run had written them)
    res = CliRunner().invoke(main, ["report", str(folder), "--no-animation"])
    assert res.exit_code == 0, res.output
    assert '<p class="meta">5</p>' in (folder / "report.html").read_text()


@pytest.mark.parametrize("name,edit,words", [
    ("results.csv", lambda t: "x\n1\n", "no column run, status"),
    ("results.csv", lambda t: t.replace("\n0,", "\nzero,", 1), "column run, row 1: 'zero'"),
    ("summary.csv", lambda t: t.replace("metric,", "measure,", 1), "no column metric"),
    ("summary.csv", lambda t: t[:t.index("\n", t.index("\n") + 1)] + ",x\n",
     "more values than the header"),
    ("study.toml", lambda t: 'name = "s"\n[report]\nmetrics = 5\n', "report.metrics = 5"),
])
def test_a_damaged_study_table_is_one_line_for_report(study_dir, tmp_path, name, edit, words):
    """In a study folder without its digests (written by run_study, not the command)."""
    folder = tmp_path / "study"
    shutil.copytree(study_dir, folder)
    (folder / ".trailersim-files.json").unlink()
    (folder / name).write_text(edit((folder / name).read_text()))
    _one_line(["report", str(folder)], name, words)
    assert not (folder / "report.html").exists()


def test_a_digit_changed_in_a_study_table_is_refused_naming_it(study_dir, tmp_path):
    folder = tmp_path / "study"
    shutil.copytree(study_dir, folder)
    path = folder / "summary.csv"
    text = path.read_text()
    i = text.index("0.", len(text) // 2) + 2
    path.write_text(text[:i] + ("1" if text[i] != "1" else "2") + text[i + 1:])
    _one_line(["report", str(folder), "--no-animation"], str(path),
              "is not the file trailersim wrote")
    assert not (folder / "report.html").exists()


def test_a_rerun_of_a_study_records_the_digests_of_what_it_rewrote(study_dir, tmp_path):
    """The sweep drops the study's digests before its files change and records them anew when
    it ends: an interrupted or refused rerun never leaves digests of other files standing."""
    import json

    folder = tmp_path / "study"
    shutil.copytree(study_dir, folder)
    before = json.loads((folder / ".trailersim-files.json").read_text())["sha256"]
    assert {"study.toml", "runs.jsonl", "results.csv", "results.parquet",
            "summary.csv"} <= set(before)
    study = tmp_path / "s.toml"
    study.write_text((study_dir.parent / "s.toml").read_text())
    res = CliRunner().invoke(main, ["sweep", str(study), "--out", str(folder), "--workers", "1",
                                    "--no-plots"])
    assert res.exit_code == 0, res.output
    after = json.loads((folder / ".trailersim-files.json").read_text())["sha256"]
    from trailersim.output.write import file_digest

    assert after == {n: file_digest(folder / n) for n in after}
    assert CliRunner().invoke(main, ["report", str(folder)]).exit_code == 0


@pytest.mark.parametrize("args,words", [
    (["animate", "{run}", "--out", "{tmp}/a.mp4/"], ("--out", "ends with a slash")),
    (["export", "{run}", "--format", "commonroad", "--out", "{tmp}/c.xml/"],
     ("--out", "ends with a slash")),
    (["run", str(EXAMPLES / "paper.toml"), "--duration", "nan", "--out", "{tmp}/o"],
     ("--duration nan", "Scenario.duration = nan")),
    (["compare", str(EXAMPLES / "paper.toml"), "--duration", "inf", "--out", "{tmp}/o"],
     ("--duration inf", "Scenario.duration = inf")),
])
def test_an_option_that_names_no_file_or_no_duration_is_one_line(run_dir, tmp_path, args,
                                                                 words):
    _one_line([a.format(run=run_dir, tmp=tmp_path) for a in args], *words)
    assert not list(tmp_path.iterdir())
