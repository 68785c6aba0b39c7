"""The command line: `trailersim paper` end to end, its outputs and its refusals."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from trailersim.cli import main


@pytest.fixture(scope="module")
def paper_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "res"
    result = CliRunner().invoke(main, ["paper", "--out", str(out), "--duration", "4"])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_paper_writes_tables_metrics_csv_and_figures(paper_out):
    out, output = paper_out
    assert "Table 4" in output and "Table 5" in output and "67.5850" in output
    names = sorted(p.name for p in out.iterdir())
    figs = [n for n in names if n.startswith("fig")]
    assert [f[:5] for f in figs] == [f"fig{i:02d}" for i in range(5, 13)]
    assert "timeseries_active.csv" in names and "timeseries_passive.csv" in names
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) >= {"paper", "active", "passive", "run"}
    keys = {"x1", "y1", "phi", "x2", "y2", "theta", "v", "w1", "w2", "ef", "er", "em"}
    for v in ("active", "passive"):
        assert keys <= set(m[v]["signed_area"]) and keys <= set(m[v]["iae"])
        for k in ("em_smc", "swept_path_width_m", "max_trailer_offset_m", "max_abs_ubar",
                  "max_abs_dubar", "peak_torque_Nm", "qp"):
            assert k in m[v]
        assert {"solves", "failures", "median_solve_us"} <= set(m[v]["qp"])
    assert len(m["active"]["max_abs_ubar"]) == 3
    assert m["run"]["duration"] == 4.0 and m["run"]["seed"] == 0
    header = (out / "timeseries_active.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],x1 [m],y1 [m],phi [rad]")


def test_paper_refuses_to_overwrite_a_different_run(paper_out, tmp_path):
    out, _ = paper_out
    before = (out / "metrics.json").read_bytes()
    result = CliRunner().invoke(main, ["paper", "--out", str(out), "--duration", "3",
                                       "--no-figures"])
    assert result.exit_code == 2
    assert "different run" in result.output and "--force" in result.output
    assert (out / "metrics.json").read_bytes() == before  # nothing touched
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    forced = CliRunner().invoke(main, ["paper", "--out", str(copy), "--duration", "3",
                                       "--no-figures", "--force"])
    assert forced.exit_code == 0, forced.output
    assert json.loads((copy / "metrics.json").read_text())["run"]["duration"] == 3.0


def test_paper_refuses_a_foreign_folder(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    result = CliRunner().invoke(main, ["paper", "--out", str(tmp_path), "--duration", "1"])
    assert result.exit_code == 2 and "holds no trailersim run" in result.output
    assert (tmp_path / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("args", [["--seed", "-3"], ["--duration", "0"], ["--duration", "x"],
                                  ["--bogus"]])
def test_bad_options_exit_2_without_traceback(args, tmp_path):
    result = CliRunner().invoke(main, ["paper", "--out", str(tmp_path / "o"), *args])
    assert result.exit_code == 2
    assert "Traceback" not in result.output


def test_console_script_is_installed():
    # the script installed beside this interpreter (the venv's bin/)
    exe = shutil.which("trailersim", path=str(Path(sys.executable).parent))
    assert exe is not None
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, check=True).stdout
    assert "paper" in out


def test_run_says_how_far_the_run_got_and_the_metrics_notes(tmp_path):
    """A run that ends early says where ("simulated 8.874 of 18.9354 s (ended collision ...)"),
    not the scenario's duration; a run shorter than the transient prints the metrics' note."""
    from click.testing import CliRunner

    from trailersim.cli import main

    text = (Path(__file__).resolve().parents[1] / "examples" / "aisle_90.toml").read_text()
    text = text.replace('vehicle = "active"', 'vehicle = "passive"').replace(
        'kind = "corridor"', 'kind = "paper"')
    text = "\n".join(line for line in text.splitlines()
                     if not line.startswith(("margin = 0.03", "circles", "activation")))
    f = tmp_path / "aisle.toml"
    f.write_text(text)
    r = CliRunner().invoke(main, ["run", str(f), "--out", str(tmp_path / "o"), "--no-figures"])
    assert r.exit_code == 1, r.output  # a run that ended early: its partial results kept
    assert "simulated 8.874 of 18.9354 s (ended collision at 8.874 s)" in r.output
    assert "note: the run (8.874 s) is not longer than the transient" in r.output
