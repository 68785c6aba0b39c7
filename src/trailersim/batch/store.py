"""The output folder of a study: the ``runs.jsonl`` resume store, and the tables.

Every finished row is appended to ``out/runs.jsonl`` at once and made durable in batches
(fsynced every :data:`SYNC_ROWS` rows or :data:`SYNC_S` seconds, and when the study ends or is
interrupted); a rerun skips the runs found there, so an interrupted study resumes where it stopped
(a crash of the machine loses at most the last batch, whose runs a resume computes again).
Without resume the new rows go to ``runs.jsonl.new``, which replaces ``runs.jsonl``
(atomically) only when every run has finished: interrupted, the old rows stay. At the end
``results.parquet``, ``results.csv`` and ``summary.csv`` are written atomically. One study at a
time writes a folder: it holds the lock file ``.lock`` (released when the study ends, or its
process dies).
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from pathlib import Path as FsPath

from trailersim.batch.study import RunSpec, Study
from trailersim.errors import OutputExistsError, StudyError, TrailersimWarning

__all__ = ["read_rows", "check_study_folder", "RUNS_FILE", "LOCK_FILE", "TABLE_FILES",
           "TIMING_COLUMNS", "SYNC_ROWS", "SYNC_S"]

#: Columns that hold wall times: they differ between runs of the same spec, nothing else does.
TIMING_COLUMNS = ("compute_time_s", "qp.median_solve_us", "qp.p99_solve_us")

#: Columns that are not metrics (besides the inputs).
_HEAD = ("run", "run_id")
_STATUS = ("status", "message")

RUNS_FILE = "runs.jsonl"
#: Rows written between two fsyncs of runs.jsonl at most, and seconds between them at most (an
#: fsync per row waited on the disk once per run).
SYNC_ROWS = 100
SYNC_S = 1.0
#: The lock file of an output folder (a dot file: not counted as content).
LOCK_FILE = ".lock"
#: The tables written when every run has finished.
TABLE_FILES = ("results.parquet", "results.csv", "summary.csv")


def _valid_row(row) -> bool:
    inputs = row.get("_inputs", []) if isinstance(row, dict) else None
    return (isinstance(row, dict) and isinstance(row.get("run_id"), str)
            and isinstance(inputs, list) and all(isinstance(k, str) for k in inputs))


def read_rows(out) -> dict[str, dict]:
    """The finished rows recorded in ``out/runs.jsonl``, by run id.

    A torn last line, left by a crash in the middle of a write, is ignored; any other line that
    is not a row (not UTF-8, not JSON, no string ``run_id``) is skipped with one
    :class:`~trailersim.errors.TrailersimWarning` naming the first such line (its run is
    computed again)."""
    path = FsPath(out) / RUNS_FILE
    rows: dict[str, dict] = {}
    if not path.is_file():
        return rows
    bad = []
    with open(path, "rb") as fh:
        for lineno, raw in enumerate(fh, start=1):
            if not raw.strip():
                continue
            try:
                row = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, ValueError, RecursionError):
                row = None
            if not _valid_row(row):
                if raw.endswith(b"\n"):  # not the torn last line
                    bad.append(lineno)
                continue
            rows[row["run_id"]] = row
    if bad:
        warnings.warn(f"{path}: skipped {len(bad)} line(s) that are not rows of a study (first: "
                      f"line {bad[0]}); their runs are computed again", TrailersimWarning,
                      stacklevel=2)
    return rows


def _drop_torn_tail(path: FsPath, chunk: int = 1 << 16) -> None:
    """Cut a last line without its newline (torn by a crash mid-write) off ``path``."""
    with open(path, "r+b") as fh:
        end = fh.seek(0, os.SEEK_END)
        if end == 0:
            return
        fh.seek(end - 1)
        if fh.read(1) == b"\n":
            return
        pos = end
        while pos > 0:  # back to the last newline
            start = max(0, pos - chunk)
            fh.seek(start)
            i = fh.read(pos - start).rfind(b"\n")
            if i >= 0:
                fh.truncate(start + i + 1)
                return
            pos = start
        fh.truncate(0)


class _Recorder:
    """Appends each finished row to runs.jsonl (written through at once, fsynced in batches: see
    :data:`SYNC_ROWS`, :data:`SYNC_S`).

    With ``fresh``, the rows go to a new file, ``runs.jsonl.new``, which :meth:`commit` moves
    over runs.jsonl (atomically): the old rows are replaced only when the new ones exist."""

    def __init__(self, out, fresh: bool = False):
        self.path = None if out is None else FsPath(out) / RUNS_FILE
        self.fresh = fresh
        self.fh = None
        self.pending = 0
        self.synced = time.monotonic()

    @property
    def _target(self) -> FsPath:
        return self.path.with_name(RUNS_FILE + ".new") if self.fresh else self.path

    def __enter__(self):
        if self.path is not None and self.fresh:
            self.fh = open(self._target, "w", encoding="utf-8")
        elif self.path is not None:
            if self.path.is_file():
                _drop_torn_tail(self.path)
            self.fh = open(self.path, "a", encoding="utf-8")
        return self

    def commit(self) -> None:
        """Every run has finished: a fresh file replaces runs.jsonl."""
        if self.fh is None or not self.fresh:
            return
        self.fh.flush()
        os.fsync(self.fh.fileno())
        self.fh.close()
        self.fh = None
        os.replace(self._target, self.path)

    def write(self, row: dict, input_names) -> None:
        if self.fh is None:
            return
        self.fh.write(json.dumps({**row, "_inputs": list(input_names)}, allow_nan=True) + "\n")
        self.fh.flush()  # in the file at once: a killed study keeps the row
        self.pending += 1
        if self.pending >= SYNC_ROWS or time.monotonic() - self.synced >= SYNC_S:
            self.sync()

    def sync(self) -> None:
        """Make the rows written so far durable (fsync)."""
        if self.fh is not None and self.pending:
            os.fsync(self.fh.fileno())
        self.pending, self.synced = 0, time.monotonic()

    def __exit__(self, *exc):
        if self.fh is not None:
            self.sync()
            self.fh.close()


class _OutLock:
    """An exclusive lock on the output folder (``fcntl.flock`` of ``out/.lock``; an ``O_EXCL``
    file where there is no fcntl), so that two studies never write one folder. The kernel
    releases a flock when its process ends, however it ends."""

    def __init__(self, out: FsPath):
        self.path = out / LOCK_FILE
        self.fd = None
        self.created = False

    def acquire(self) -> _OutLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            fcntl = None
        try:
            if fcntl is None:  # pragma: no cover
                self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
                self.created = True
            else:
                self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except (BlockingIOError, FileExistsError):
            holder = self._holder()
            if self.fd is not None:
                os.close(self.fd)
                self.fd = None
            raise StudyError(
                f"--out {self.path.parent}: another study is running in this folder"
                + (f" (process {holder})" if holder else "")
                + "; wait for it to end, or choose another --out") from None
        os.ftruncate(self.fd, 0)
        os.write(self.fd, f"{os.getpid()}\n".encode())
        return self

    def _holder(self) -> str:
        try:
            return self.path.read_text(encoding="ascii").strip()
        except (OSError, UnicodeDecodeError):
            return ""

    def release(self) -> None:
        if self.fd is None:
            return
        os.close(self.fd)  # releases the flock
        self.fd = None
        if self.created:  # pragma: no cover - the O_EXCL fallback
            self.path.unlink(missing_ok=True)


def _prepare_out(out: FsPath, study: Study, resume: bool, force: bool):
    """Check the folder, lock it, record the study; ``(finished rows, lock)``.

    Without ``resume`` no rows are returned and runs.jsonl is left as it is (see
    :class:`_Recorder`)."""
    import tomli_w

    from trailersim._atomic import atomic_write_text

    record = out / "study.toml"
    current = study.to_dict()
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"--out {out}: exists and is not a folder; choose another path")
    out.mkdir(parents=True, exist_ok=True)
    _check_names(out)
    lock = _OutLock(out).acquire()
    try:
        _check_folder(out, record, current, force)
        atomic_write_text(record, tomli_w.dumps(current))
        return (read_rows(out) if resume else {}), lock
    except BaseException:
        lock.release()
        raise


def check_study_folder(out, study: Study, force: bool = False) -> None:
    """Refuse, before the work, an output folder the study could not write or must not
    overwrite: one of its files' names taken by a folder, a different study's tables (without
    ``force``), other files (:func:`run_study` checks it again, holding the folder's lock)."""
    out = FsPath(out)
    if out.is_dir():
        _check_names(out)
        _check_folder(out, out / "study.toml", study.to_dict(), force)


def _check_names(out: FsPath) -> None:
    for name in (LOCK_FILE, "study.toml", RUNS_FILE, RUNS_FILE + ".new", *TABLE_FILES):
        if (out / name).is_dir():  # (else the study would fail writing it, after its runs)
            raise OutputExistsError(f"--out {out}: {name} is a folder, where the study writes "
                                    "a file; remove it or choose another --out")


def _check_folder(out: FsPath, record: FsPath, current: dict, force: bool) -> None:

    if not force:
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

    from trailersim._atomic import atomic_write_bytes, atomic_write_text

    df = _arrow_safe(df)
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return [
        atomic_write_bytes(out / "results.parquet", buf.getvalue()),
        atomic_write_text(out / "results.csv", df.to_csv(index=False)),
        atomic_write_text(out / "summary.csv", summary.to_csv()),
    ]



def _arrow_safe(df):
    """``df`` with every column that Arrow cannot store as one type (an axis whose values are a
    number and a list, or a number and a string) as text: JSON for lists and numbers, strings as
    they are, missing values missing. A table is never lost to its types."""
    import pyarrow as pa

    out = df
    for col in df.columns:
        if df[col].dtype != object:
            continue
        try:
            pa.array(df[col], from_pandas=True)
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
            if out is df:
                out = df.copy()
            out[col] = df[col].map(_as_text)
    return out


def _as_text(v):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return None
    return v if isinstance(v, str) else json.dumps(v, allow_nan=True)
