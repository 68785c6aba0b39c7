"""The output folder of a study: the ``runs.jsonl`` resume store, and the tables.

Every finished row is appended to ``out/runs.jsonl`` at once (flushed and fsynced); a rerun skips
the runs found there, so an interrupted study resumes where it stopped. At the end
``results.parquet``, ``results.csv`` and ``summary.csv`` are written atomically.
"""

from __future__ import annotations

import json
import os
from pathlib import Path as FsPath

from trailersim.batch.study import RunSpec, Study

__all__ = ["read_rows", "RUNS_FILE", "TIMING_COLUMNS"]

#: Columns that hold wall times: they differ between runs of the same spec, nothing else does.
TIMING_COLUMNS = ("compute_time_s", "qp.median_solve_us", "qp.p99_solve_us")

#: Columns that are not metrics (besides the inputs).
_HEAD = ("run", "run_id")
_STATUS = ("status", "message")

RUNS_FILE = "runs.jsonl"


def read_rows(out) -> dict[str, dict]:
    """The finished rows recorded in ``out/runs.jsonl``, by run id (a torn last line, left by a
    crash in the middle of a write, is ignored)."""
    path = FsPath(out) / RUNS_FILE
    rows: dict[str, dict] = {}
    if not path.is_file():
        return rows
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict) and "run_id" in row:
                rows[row["run_id"]] = row
    return rows


class _Recorder:
    """Appends each finished row to runs.jsonl, flushed and fsynced at once."""

    def __init__(self, out):
        self.path = None if out is None else FsPath(out) / RUNS_FILE
        self.fh = None

    def __enter__(self):
        if self.path is not None:
            torn = self.path.is_file() and self.path.stat().st_size > 0 and (
                self.path.read_bytes()[-1:] != b"\n")
            self.fh = open(self.path, "a", encoding="utf-8")
            if torn:
                self.fh.write("\n")
        return self

    def write(self, row: dict, input_names) -> None:
        if self.fh is None:
            return
        self.fh.write(json.dumps({**row, "_inputs": list(input_names)}, allow_nan=True) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def __exit__(self, *exc):
        if self.fh is not None:
            self.fh.close()


def _prepare_out(out: FsPath, study: Study, resume: bool, force: bool) -> dict[str, dict]:
    import tomli_w

    from trailersim.io import atomic_write_text
    from trailersim.report import OutputExistsError

    record = out / "study.toml"
    current = study.to_dict()
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"--out {out}: exists and is not a folder; choose another path")
    if out.is_dir() and not force:
        if record.is_file():
            try:
                import tomllib

                old = tomllib.loads(record.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = None
            if old != current:
                raise OutputExistsError(
                    f"--out {out}: holds the results of a different study ({record}); pass "
                    "--force to replace its tables (finished runs with the same inputs are "
                    "still reused), or choose another folder")
        elif any(not p.name.startswith(".") for p in out.iterdir()):
            raise OutputExistsError(f"--out {out}: is not empty and holds no study of trailersim; "
                                    "pass --force or choose another folder")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(record, tomli_w.dumps(current))
    if not resume:
        atomic_write_text(out / RUNS_FILE, "")
    return read_rows(out)


def _table(specs: list[RunSpec], rows: dict[str, dict]):
    import pandas as pd

    records, inputs, rest = [], [], []
    for spec in specs:
        stored = rows.get(spec.run_id)
        if stored is None:
            continue
        old_inputs = set(stored.get("_inputs", ()))
        rec = {"run": spec.index, "run_id": spec.run_id, **spec.inputs}
        for k, v in stored.items():
            if k not in rec and k not in old_inputs and k != "_inputs":
                rec[k] = v
        records.append(rec)
        for k in spec.inputs:
            if k not in inputs:
                inputs.append(k)
        for k in rec:
            if k not in rest and k not in spec.inputs and k not in _HEAD and k not in _STATUS:
                rest.append(k)
    rest = [k for k in rest if k != "compute_time_s"] + ["compute_time_s"]
    columns = [*_HEAD, *inputs, *_STATUS, *rest] if records else [*_HEAD, *_STATUS]
    df = pd.DataFrame.from_records(records, columns=columns)
    return df


def _write_tables(out: FsPath, df, summary) -> list[FsPath]:
    import io

    from trailersim.io import atomic_write_bytes, atomic_write_text

    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return [
        atomic_write_bytes(out / "results.parquet", buf.getvalue()),
        atomic_write_text(out / "results.csv", df.to_csv(index=False)),
        atomic_write_text(out / "summary.csv", summary.to_csv()),
    ]

