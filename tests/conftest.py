"""Fixtures shared by test modules: short output folders of each kind, with their reports."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

TINY_STUDY = """name = "tiny"
[base]
file = "{paper}"
duration = 1.5
[sweep]
mode = "grid"
[[sweep.axis]]
field = "mpc.Q"
values = [10.0, 100.0, 1000.0]
[report]
metrics = ["iae.ef", "iae.er", "swept_path_width_m"]
"""


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: a worker per core, at most four (each loads the compiled kernels and many
    tests start processes of their own)."""
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(4, cores or 1))


def _ok(result):
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="session")
def view_folders(tmp_path_factory):
    """``{"paper": dir, "run": dir, "study": dir}``: a 3 s paper experiment and a 3 s run of
    examples/paper.toml (both with ``--animate``), a three-run study; each with report.html."""
    from trailersim.cli import main

    root = tmp_path_factory.mktemp("views")
    run = CliRunner()
    folders = {"paper": root / "paper", "run": root / "run", "study": root / "study"}
    _ok(run.invoke(main, ["paper", "--out", str(folders["paper"]), "--duration", "3",
                          "--animate"]))
    _ok(run.invoke(main, ["run", str(EXAMPLES / "paper.toml"), "--out", str(folders["run"]),
                          "--duration", "3", "--animate"]))
    study = root / "tiny.toml"
    study.write_text(TINY_STUDY.format(paper=(EXAMPLES / "paper.toml").as_posix()))
    _ok(run.invoke(main, ["sweep", str(study), "--out", str(folders["study"]), "--workers",
                          "1"]))
    for folder in folders.values():
        _ok(run.invoke(main, ["report", str(folder)]))
    return folders
