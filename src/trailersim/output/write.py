"""Output folders of the commands: checked before the work, recorded in a manifest, written last.

Used by every command that writes results (``paper``, ``run``, ``robustness``; ``sweep`` and
``bench --json`` use :func:`prepare_out_dir` / :func:`prepare_out_file`). The contract:

- **Before any work** :func:`check_out_dir` refuses a folder holding a different run (or foreign
  files) unless ``force``, creates the folder and *claims* it: it writes the manifest
  ``.trailersim-files.json`` (the run's record, the files trailersim wrote there, and a stamp of
  every file present). Writing the manifest proves the folder writable, so an impossible
  ``--out`` (under ``/proc``, ``/sys`` or a regular file) is refused in one line, before the run.
- Every file is written atomically (:mod:`trailersim._atomic`); ``metrics.json`` (or
  ``robustness.json``) last, so a complete record marks a complete run. The manifest holds the
  SHA-256 of every file trailersim wrote there (``"sha256"``), by which what reads the folder
  back (:func:`trailersim.output.read.read_folder`) tells a damaged or edited file from the one
  written.
- An interrupted command leaves a folder that the **same** command accepts again: the manifest
  names its run. A forced run of a *different* run removes, when it completes, the files of the
  previous run that it did not rewrite — only files listed in the manifest, never other files.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from trailersim._version import __version__
from trailersim.errors import OutputExistsError
from trailersim.output.read import MANIFEST, read_text, recorded_digests
from trailersim.output.read import digests_of as _digests_of
from trailersim.output.read import plain_name as _plain_name
from trailersim.output.read import raw_manifest as _raw_manifest

__all__ = ["OutputExistsError", "MANIFEST", "check_out_dir", "prepare_out_dir",
           "prepare_out_file", "finish_out_dir", "release_out_dir", "writing", "write_run",
           "run_record", "record_files", "recorded_digests", "record_digests",
           "forget_digests", "file_digest"]

#: Files that hold a completed run's ``"run"`` record (folders written before the manifest).
_RECORDS = ("metrics.json", "robustness.json")


def run_record(command: str, **settings) -> dict:
    """What identifies a run (and is needed to rerun it): command, package version, settings."""
    return {"command": command, "version": __version__, **settings}


def _reason(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or str(exc)


def prepare_out_dir(out, option: str = "--out") -> Path:
    """Create the folder ``out`` (and its parents) and prove it writable with a temporary file.

    Call it before any expensive work: a path under ``/proc`` or ``/sys``, below a regular
    file, with an embedded NUL, or without write permission is refused here.

    Raises
    ------
    OutputExistsError
        Naming the option, the path, why, and the fix.
    """
    path = Path(out)
    try:
        if path.exists() and not path.is_dir():
            raise OutputExistsError(f"{option} {str(path)!r}: exists and is not a folder; "
                                    "choose another path")
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".trailersim-probe.", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OutputExistsError:
        raise
    except (OSError, ValueError) as exc:  # ENOENT under /proc, ENOTDIR, EACCES, EROFS, NUL ...
        raise OutputExistsError(f"{option} {str(path)!r}: cannot be used as an output folder "
                                f"({_reason(exc)}); choose a writable folder") from None
    return path


def prepare_out_file(path, option: str) -> Path:
    """Check that the file ``path`` can be written: its folder is created and proved writable
    (:func:`prepare_out_dir`), and ``path`` is not a folder."""
    path = Path(path)
    try:
        is_dir = path.is_dir()
    except (OSError, ValueError) as exc:
        raise OutputExistsError(f"{option} {str(path)!r}: cannot be used as an output file "
                                f"({_reason(exc)}); choose another path") from None
    if is_dir:
        raise OutputExistsError(f"{option} {str(path)!r}: is a folder; give a file name")
    prepare_out_dir(path.parent, option=f"{option} {str(path)!r}: its folder")
    return path


def _read_manifest(out: Path) -> dict | None:
    data = _raw_manifest(out)
    if not isinstance(data, dict) or "run" not in data:
        return None
    files = data.get("files")
    data["files"] = sorted({f for f in files if _plain_name(f)}) if isinstance(files,
                                                                               list) else []
    present = data.get("present")
    data["present"] = {k: v for k, v in present.items() if _plain_name(k) and isinstance(
        v, list)} if isinstance(present, dict) else {}
    data["sha256"] = _digests_of(data)
    return data


def file_digest(path) -> str:
    """The SHA-256 of a file's content (hex), read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _stamp(path: Path) -> list[int] | None:
    """What changes when a file is rewritten atomically (a new inode) or in place."""
    try:
        st = path.lstat()
    except OSError:
        return None
    return [st.st_ino, st.st_mtime_ns, st.st_size]


def _write_manifest(out: Path, data: dict) -> None:
    from trailersim._atomic import atomic_write_json

    atomic_write_json(out / MANIFEST, data)


def _legacy_record(out: Path):
    """``(found, run)`` from the record file of a completed run written before the manifest."""
    for name in _RECORDS:
        path = out / name
        if path.is_file():
            try:
                data = json.loads(read_text(path))
                return True, data.get("run") if isinstance(data, dict) else None
            except (OSError, ValueError):
                return True, None
    return False, None


def check_out_dir(out, run_id: dict, force: bool = False) -> None:
    """Check ``out`` before the work and claim it for the run ``run_id``.

    Accepted: a missing or empty folder, a folder holding the same run (complete or
    interrupted), anything with ``force``. Refused otherwise. Then the folder is created, and
    the manifest records the run and a stamp of every file present (which proves the folder
    writable); :func:`finish_out_dir` uses it at the end.

    Raises
    ------
    OutputExistsError
        Naming the folder, what it holds and the fix.
    """
    path = Path(out)
    try:
        exists = path.exists()
        entries = ([p for p in path.iterdir() if not p.name.startswith(".")]
                   if exists and path.is_dir() else [])
    except (OSError, ValueError) as exc:  # an embedded NUL, a name too long, no access
        raise OutputExistsError(f"--out {str(path)!r}: cannot be used as an output folder "
                                f"({_reason(exc)}); choose another path") from None
    if exists and not path.is_dir():
        raise OutputExistsError(f"--out {path}: exists and is not a folder; choose another path")
    manifest = _read_manifest(path) if exists else None
    written = {*_RECORDS, "scenario.toml", *(manifest["files"] if manifest else [])}
    for p in entries:
        if p.name in written and p.is_dir():  # (else writing it would fail after the run)
            raise OutputExistsError(f"--out {path}: {p.name} is a folder, where the run writes "
                                    "a file; remove it or choose another folder")
    if entries and not force:
        if manifest is not None:
            found, old, complete = True, manifest["run"], manifest.get("complete", False)
        else:
            (found, old), complete = _legacy_record(path), True
        if not found:
            raise OutputExistsError(f"--out {path}: is not empty and holds no trailersim run; "
                                    "pass --force or choose another folder")
        if old != run_id:
            what = "the results of a different run" if complete else "an unfinished other run"
            raise OutputExistsError(f"--out {path}: holds {what} ({old}); pass --force to "
                                    "overwrite them, or choose another folder")
    created = []
    parent = path
    while not parent.exists() and parent != parent.parent:
        created.append(str(parent))
        parent = parent.parent
    prepare_out_dir(path)
    previous = manifest or {"run": None, "files": []}
    # the run whose files are listed: an interrupted run's files may still include its own
    # predecessor's
    previous_run = (previous["run"] if previous.get("complete", True)
                    else previous.get("previous_run", previous["run"]))
    try:
        _write_manifest(path, {
            "run": run_id,
            "complete": False,
            "files": previous["files"],
            "sha256": previous.get("sha256", {}),
            "previous_run": previous_run,
            "present": {p.name: _stamp(p) for p in entries},
            "created_folders": created,
            "previous_manifest": ({k: v for k, v in manifest.items()
                                   if k not in ("previous_manifest", "created_folders")}
                                  if manifest else None),
        })
    except (OSError, ValueError) as exc:
        raise OutputExistsError(f"--out {path}: cannot be written ({_reason(exc)}); choose a "
                                "writable folder") from None


def release_out_dir(out) -> None:
    """Undo :func:`check_out_dir` for a run that ended (interrupted or failed) before writing
    anything: the previous manifest is restored, and the folders it created are removed when
    they are still empty — so nothing at all was written."""
    out = Path(out)
    raw = _raw_manifest(out)
    manifest = _read_manifest(out)
    if raw is None or manifest is None or manifest.get("complete"):
        return
    written, _ = _written_since_claim(out, manifest)
    if written:
        return
    previous = raw.get("previous_manifest")
    with contextlib.suppress(OSError, ValueError):
        if isinstance(previous, dict):
            _write_manifest(out, previous)
        else:
            (out / MANIFEST).unlink()
        for folder in raw.get("created_folders") or []:
            if isinstance(folder, str):
                with contextlib.suppress(OSError):
                    Path(folder).rmdir()  # only if empty


def _written_since_claim(out: Path, manifest: dict) -> tuple[set[str], set[str]]:
    """(files written since :func:`check_out_dir`, listed files of the previous run untouched)."""
    present = manifest["present"]
    names = {p.name for p in out.iterdir() if _plain_name(p.name) and p.is_file()}
    written = {n for n in names if n not in present or _stamp(out / n) != present[n]}
    untouched = {n for n in manifest["files"] if n in names and n not in written}
    return written, untouched


def finish_out_dir(out, complete: bool = True) -> list[str]:
    """Record in the manifest the files this run wrote; on completion of a run that replaced a
    *different* one, remove the files of that one this run did not rewrite (only files the
    manifest lists). Returns the names removed."""
    out = Path(out)
    manifest = _read_manifest(out)
    if manifest is None:
        return []
    written, untouched = _written_since_claim(out, manifest)
    removed: list[str] = []
    if complete and manifest.get("previous_run") != manifest["run"]:
        for name in sorted(untouched):
            with contextlib.suppress(FileNotFoundError):
                (out / name).unlink()
                removed.append(name)
        untouched = set()
    manifest["files"] = sorted(written | untouched)
    digests = {n: d for n, d in manifest["sha256"].items() if n in untouched}
    for name in sorted(written):
        with contextlib.suppress(OSError):
            digests[name] = file_digest(out / name)
    manifest["sha256"] = digests
    manifest["complete"] = complete
    for key in ("previous_manifest", "created_folders"):  # only needed to undo a claim
        manifest.pop(key, None)
    _write_manifest(out, manifest)
    return removed


def writing(out, write: Callable[[], list[Path]]) -> list[Path]:
    """Run ``write()`` (which writes into ``out``), then :func:`finish_out_dir`; when it is
    interrupted or fails, the files written so far are recorded (so the same command can be
    rerun) and the exception propagates."""
    try:
        paths = write()
    except BaseException:
        with contextlib.suppress(OSError, ValueError):
            finish_out_dir(out, complete=False)
        raise
    finish_out_dir(out)
    return paths


def record_files(out, paths) -> None:
    """Add files written into a claimed folder after its run (an animation, a report) to its
    manifest, with their SHA-256, so that a forced different run removes them with the rest and
    a reader knows them for trailersim's (no manifest: nothing to do; no file inside the folder:
    nothing either, the folder is not touched)."""
    out = Path(out)
    names = {Path(p).name for p in paths if Path(p).parent.resolve() == out.resolve()}
    if not names:  # written elsewhere (--out): the folder may well be read-only
        return
    data = _raw_manifest(out)
    if data is None or "run" not in data:
        return
    files = data.get("files") if isinstance(data.get("files"), list) else []
    names = {n for n in names if _plain_name(n)}
    data["files"] = sorted(set(files) | names)
    digests = _digests_of(data)
    for name in sorted(names):
        with contextlib.suppress(OSError):
            digests[name] = file_digest(out / name)
    data["sha256"] = digests
    _write_manifest(out, data)


def record_digests(out, names) -> None:
    """Record the SHA-256 of the files ``names`` of the folder ``out`` in its manifest, in place
    of any recorded before (a folder that :func:`check_out_dir` did not claim, a study's: a
    manifest of the digests alone)."""
    out = Path(out)
    data = _raw_manifest(out) or {}
    data["sha256"] = {n: file_digest(out / n) for n in sorted(names)
                      if _plain_name(n) and (out / n).is_file()}
    _write_manifest(out, data)


def forget_digests(out) -> None:
    """Drop the digests :func:`record_digests` recorded in ``out`` (before its files change:
    an interrupted rewrite must not leave digests of the old files standing)."""
    out = Path(out)
    data = _raw_manifest(out)
    if data is None or "sha256" not in data:
        return
    if set(data) == {"sha256"}:
        (out / MANIFEST).unlink(missing_ok=True)
    else:
        data.pop("sha256")
        _write_manifest(out, data)


def write_run(out, results: dict, metrics: dict, figures: str | None = "generic",
              animation: bool = False) -> list[Path]:
    """Write the outputs of one or more simulations into ``out`` (claimed by
    :func:`check_out_dir`).

    Parameters
    ----------
    out : path
        Folder (created if missing).
    results : dict of str to SimulationResult
        E.g. ``{"active": ..., "passive": ...}``; each gets ``timeseries_<name>.csv``.
    metrics : dict
        Written as ``metrics.json`` (last, so a complete metrics.json marks a complete run).
    figures : {"paper", "generic", None}
        "paper": Figs. 5–12 of the paper (needs "active" and "passive"); "generic": the
        standard figures of each run (``<name>_trajectory.png``, ...); None: no figures.

    Returns
    -------
    list of Path
        The files written.
    """
    from trailersim._atomic import atomic_write_json

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as exc:
        raise OutputExistsError(f"--out {out}: cannot create the folder ({_reason(exc)}); "
                                "choose another path") from None

    def write() -> list[Path]:
        paths = [res.to_csv(out / f"timeseries_{name}.csv") for name, res in results.items()]
        if figures == "paper":
            from trailersim.plotting import paper_figures

            paths += paper_figures(results["active"], results["passive"], out)
        elif figures == "generic":
            from trailersim.plotting import run_figures

            for name, res in results.items():
                paths += run_figures(res, out, prefix=name)
        if animation:
            from trailersim.plotting.animation import ANIMATION_FILES, animate

            paths += animate(results, out / ANIMATION_FILES[0])
        paths.append(atomic_write_json(out / "metrics.json", metrics))
        return paths

    return writing(out, write)
