"""Reading an output folder back: what the animation and the HTML report are made from.

Three kinds of folder are recognised, by their files:

- a **run** (``trailersim run``): ``metrics.json``, ``scenario.toml``, a
  ``timeseries_<name>.csv``;
- the **paper** experiment (``trailersim paper``): ``metrics.json`` whose ``"run"`` record names
  the ``paper`` command, ``timeseries_active.csv`` and ``timeseries_passive.csv``;
- a **study** (``trailersim sweep``): ``results.csv`` or ``runs.jsonl``, ``summary.csv``.

The time series are the CSV files the commands write (every 10th plant step and the last, header
``name [unit]``, :meth:`trailersim.SimulationResult.to_csv`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from trailersim.errors import FolderError, TrailersimError

__all__ = ["FolderError", "RunFolder", "MANIFEST", "read_folder", "read_timeseries",
           "read_bytes", "read_text", "read_verified", "recorded_digests", "tracks_from_folder",
           "flatten"]

_FIX = "rerun the command that wrote it (or restore the file)"


@dataclasses.dataclass(frozen=True)
class RunFolder:
    """The content of an output folder.

    Attributes
    ----------
    path : Path
    kind : {"run", "paper", "study"}
    metrics : dict
        ``metrics.json`` (run, paper); empty for a study.
    series : dict of str to dict of ndarray
        ``{name: {column: values}}`` from ``timeseries_<name>.csv`` (columns without their unit).
    units : dict of str to str
        The unit of every column.
    scenario_toml : str or None
        The scenario as run (``scenario.toml``; a study's ``study.toml``).
    scenarios : dict of str to Scenario
        The scenario of every series (run: from ``scenario.toml``; paper: the paper's, with the
        recorded seed); the vehicle's sizes (hitch length, outlines) are read from it.
    digests : dict of str to str
        The SHA-256 the folder's manifest records of the files trailersim wrote there, by name
        (empty for a folder without one): :func:`read_verified` reads a file against it.
    """

    path: Path
    kind: str
    metrics: dict
    series: dict
    units: dict
    scenario_toml: str | None
    scenarios: dict
    digests: dict = dataclasses.field(default_factory=dict)


def read_bytes(path) -> bytes:
    """A file of an output folder, at most the input-file cap
    (:data:`trailersim.files.inputs.MAX_INPUT_BYTES`), its size checked before reading.

    Raises
    ------
    FolderError
        The file is larger, or cannot be read.
    """
    from trailersim.files.inputs import MAX_INPUT_BYTES

    path = Path(path)
    fix = "rerun the command that wrote it (or restore the file)"
    try:
        size = path.stat().st_size
        if size <= MAX_INPUT_BYTES:
            with path.open("rb") as fh:
                data = fh.read(MAX_INPUT_BYTES + 1)
            size = len(data)
    except OSError as exc:
        raise FolderError(f"{path}: cannot be read ({exc.strerror or exc}); {fix}") from None
    if size > MAX_INPUT_BYTES:
        raise FolderError(f"{path}: {size:,} bytes, larger than the "
                          f"{MAX_INPUT_BYTES // (1024 * 1024)} MiB a file read back from an "
                          f"output folder may have (damaged, or not trailersim's); {fix}")
    return data


def read_text(path) -> str:
    """:func:`read_bytes`, decoded as UTF-8 (a one-line :class:`FolderError` otherwise)."""
    return _decode(Path(path), read_bytes(path))


def _decode(path: Path, data: bytes) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FolderError(f"{path}: not UTF-8 text: byte 0x{data[exc.start]:02x} at offset "
                          f"{exc.start} (damaged, or not trailersim's); rerun the command that "
                          "wrote it (or restore the file)") from None


#: The manifest of an output folder (hidden: not counted as the folder's content), which
#: :mod:`trailersim.output.write` writes: the run's record, the files trailersim wrote there and
#: their SHA-256.
MANIFEST = ".trailersim-files.json"


def plain_name(name) -> bool:
    """A name a manifest may list: a plain, visible file name inside the folder."""
    return (isinstance(name, str) and name not in ("", ".", "..") and not name.startswith(".")
            and "/" not in name and "\\" not in name and "\x00" not in name)


def raw_manifest(out) -> dict | None:
    """The manifest of the folder ``out`` as written (None when there is none, or it is no
    JSON object; capped: a huge file is no manifest)."""
    try:
        data = json.loads(read_text(Path(out) / MANIFEST))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def digests_of(manifest) -> dict[str, str]:
    """The ``"sha256"`` record of a manifest's content: ``{file name: hex digest}`` (entries
    that are not a plain name and a digest left out)."""
    digests = manifest.get("sha256") if isinstance(manifest, dict) else None
    if not isinstance(digests, dict):
        return {}
    return {k: v for k, v in digests.items() if plain_name(k) and isinstance(v, str)
            and len(v) == 64}


def recorded_digests(out) -> dict[str, str]:
    """The SHA-256 of every file the manifest of ``out`` says trailersim wrote there, by name
    (empty when there is no readable manifest, or it was written before digests were)."""
    return digests_of(raw_manifest(out))


def read_timeseries(path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """A ``timeseries_<name>.csv`` as ``({column: values}, {column: unit})``.

    Raises
    ------
    FolderError
        When the file cannot be read or has no ``t``, ``x1``, ``y1``, ``phi``, ``theta`` (a
        train's ``theta1``), ``xr``, ``yr`` columns.
    """
    path = Path(path)
    return _parse_timeseries(path, read_text(path))


def _parse_timeseries(path: Path, text: str):
    import io
    import warnings

    try:
        with io.StringIO(text) as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy's "input contained no data": 0 rows below
            header = fh.readline().strip().split(",")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except ValueError as exc:
        raise FolderError(f"{path}: cannot be read as a trailersim time series "
                          f"({' '.join(str(exc).split())}); {_FIX}") from None
    names, units = [], {}
    for h in header:
        name, _, unit = h.partition(" [")
        names.append(name)
        units[name] = unit.rstrip("]")
    missing = [c for c in ("t", "x1", "y1", "phi", "xr", "yr") if c not in names]
    if "theta" not in names and "theta1" not in names:  # a train: theta1 … thetaN
        missing.append("theta")
    if missing or data.shape[0] < 1 or data.shape[1] != len(names):
        what = (f"columns {', '.join(missing)} missing" if missing else "no rows"
                if data.shape[0] < 1 else f"{data.shape[1]} values a row under {len(names)} "
                "column names")
        raise FolderError(f"{path}: not a trailersim time series ({what}); {_FIX}")
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise FolderError(f"{path}: not a trailersim time series (column {twice} twice); {_FIX}")
    return {n: data[:, i] for i, n in enumerate(names)}, units


#: Columns that place a body or its reference (besides the model's own ``q`` and inputs).
_PLACED = ("t", "xr", "yr", "x2", "y2")


def _check_series(csv: Path, s: dict, scenario, ended=None) -> None:
    """Refuse a time series its run's scenario cannot have written: a column the scenario's
    vehicle needs missing (the CSV of another run), a non-finite position, angle or speed, or a
    time column that is not finite, does not start at 0, does not increase by at least the
    plant step, runs past the scenario's duration or (``ended``: the time the run's metrics
    say it ended, ``duration_s``) ends elsewhere, cut short. What reads a folder back
    (animation, export, report) sizes its work from the time column: this bounds it by the
    scenario's."""
    fix = "rerun the command that wrote it (or restore the file)"
    model = scenario.model
    needed = [*model.q_names, *model.input_names]
    missing = [c for c in needed if c not in s]
    if missing:
        raise FolderError(f"{csv}: has no column {', '.join(missing)}, which the vehicle of the "
                          f"run's scenario needs (a time series of another run?); {fix}")
    for col in (*_PLACED, *needed, *(c for c in s if c[:2] in ("xK", "yK"))):
        if col not in s:
            continue
        bad = np.flatnonzero(~np.isfinite(s[col]))
        if bad.size:
            raise FolderError(f"{csv}: column {col}, row {bad[0] + 1}: {s[col][bad[0]]!r} is not "
                              f"a finite number; {fix}")
    t, h, end = s["t"], scenario.plant_step, scenario.duration
    if abs(t[0]) > h / 2:
        raise FolderError(f"{csv}: column t, row 1: {t[0]!r} s: a run's time starts at 0; {fix}")
    bad = np.flatnonzero(np.diff(t) < h / 2)
    if bad.size:
        k = bad[0] + 1
        raise FolderError(f"{csv}: column t, row {k + 1}: {t[k]!r} s after {t[k - 1]!r} s: the "
                          f"time must increase by at least the run's plant step {h:g} s; {fix}")
    if t[-1] > end * (1 + 1e-9) + h / 2:
        raise FolderError(f"{csv}: column t, row {t.size}: {t[-1]!r} s is past the run's "
                          f"duration of {end:g} s (its scenario); {fix}")
    # the file holds every CSV_EVERY-th plant step and the final one (to 9 digits); one of a
    # version before the final row ended at most CSV_EVERY - 1 steps before the end
    from trailersim.sim.result import CSV_EVERY

    if ended is not None and not (
            -(CSV_EVERY - 0.5) * h <= t[-1] - ended <= h / 2 + 1e-8 * abs(ended)):
        raise FolderError(f"{csv}: column t, row {t.size}: the last time {t[-1]!r} s is not "
                          f"{ended!r} s, where the run ended (duration_s of its metrics.json): "
                          f"the file is cut short or not the run's; {fix}")


def _ended(metrics: dict, name: str | None):
    """``duration_s`` of a run's metrics (``name``: a vehicle of the paper's), or None."""
    tree = metrics.get(name) if name is not None else metrics
    d = tree.get("duration_s") if isinstance(tree, dict) else None
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
        return None
    return float(d)


def _read_json(path: Path, text: str) -> dict:
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise FolderError(f"{path}: cannot be read ({exc}); {_FIX}") from None
    if not isinstance(data, dict):
        raise FolderError(f"{path}: not a trailersim metrics file (no JSON object); {_FIX}")
    return data


def read_verified(folder: RunFolder, path, text: bool = False) -> bytes | str:
    """A file of ``folder`` (:func:`read_bytes`; ``text``: :func:`read_text`), refused when the
    folder's manifest records another SHA-256 of it (damaged, or edited, since trailersim wrote
    it)."""
    path = Path(path)
    data = read_bytes(path)
    decoded = _decode(path, data) if text else data
    _verify(path, data, folder.digests)
    return decoded


def _verify(path: Path, data: bytes, digests: dict) -> None:
    import hashlib

    want = digests.get(path.name)
    if want is None:
        return
    got = hashlib.sha256(data).hexdigest()
    if got != want:
        raise FolderError(f"{path}: is not the file trailersim wrote: its SHA-256 {got[:16]}… "
                          f"differs from the {want[:16]}… that {MANIFEST} records (one of the "
                          f"two damaged or edited); {_FIX}")


def read_folder(path) -> RunFolder:
    """Read an output folder of ``trailersim run``, ``paper`` or ``sweep``.

    Every file read is checked against what the run wrote: the time series against the run's
    scenario and its metrics (:func:`_check_series`), a run's ``scenario.toml`` against the id
    its metrics record, and each file against the SHA-256 recorded in the folder's manifest
    (:mod:`trailersim.output.write`), so a file damaged or edited since is refused rather than
    shown.

    Raises
    ------
    FolderError
        Naming the folder or the file, what is wrong with it, and the fix.
    """
    path = Path(path)
    if not path.is_dir():
        raise FolderError(f"{str(path)!r}: is not a folder; give the output folder of "
                          "'trailersim run', 'paper' or 'sweep'")
    if (path / "summary.csv").is_file() and ((path / "results.csv").is_file()
                                             or (path / "runs.jsonl").is_file()):
        study = path / "study.toml"
        f = RunFolder(path, "study", {}, {}, {}, None, {}, recorded_digests(path))
        return dataclasses.replace(f, scenario_toml=read_verified(f, study, text=True)
                                   if study.is_file() else None)
    if not (path / "metrics.json").is_file():
        raise FolderError(f"{str(path)!r}: holds no metrics.json (nor a study's summary.csv); "
                          "give the output folder of 'trailersim run', 'paper' or 'sweep'")
    deferred = None  # a refusal that waits for the time series' own, more telling, checks
    read: dict[Path, str] = {}  # every file read, as read (checked against the manifest last)

    def text_of(file: Path) -> str:
        read[file] = read_text(file)
        return read[file]

    metrics = _read_json(path / "metrics.json", text_of(path / "metrics.json"))
    series, units = {}, {}
    for csv in sorted(path.glob("timeseries_*.csv")):
        name = csv.stem.removeprefix("timeseries_")
        series[name], u = _parse_timeseries(csv, text_of(csv))
        units.update(u)
    record = metrics.get("run") if isinstance(metrics.get("run"), dict) else {}
    scenario_file = path / "scenario.toml"
    if record.get("command") == "paper" or (not scenario_file.is_file()
                                            and {"active", "passive"} <= set(series)):
        from trailersim.sim import Scenario

        if set(series) != {"active", "passive"}:
            held = ", ".join(f"timeseries_{n}.csv" for n in sorted(series))
            raise FolderError(f"{str(path)!r}: a paper folder holds timeseries_active.csv and "
                              f"timeseries_passive.csv, not {held}; rerun 'trailersim paper' "
                              "into the folder")
        seed, duration = record.get("seed", 0), record.get("duration", 80.0)
        try:
            scenarios = {name: Scenario.paper(vehicle=name, seed=seed, duration=duration)
                         for name in series}
        except (TrailersimError, TypeError) as exc:
            raise FolderError(f"{path / 'metrics.json'}: run.seed = {seed!r} or run.duration = "
                              f"{duration!r} is not the paper's ({exc}); rerun 'trailersim "
                              "paper' into the folder") from None
        kind, toml, ended = "paper", None, {name: _ended(metrics, name) for name in series}
    elif scenario_file.is_file():
        from trailersim.files import load_scenario, scenario_id

        toml = text_of(scenario_file)  # (capped, before the loader reads it)
        scenario = load_scenario(scenario_file)
        recorded = record.get("scenario_id")
        if record.get("command") == "run" and isinstance(recorded, str) and (
                scenario_id(scenario) != recorded):
            raise FolderError(f"{scenario_file}: is not the scenario of the run: its id "
                              f"{scenario_id(scenario)} differs from run.scenario_id "
                              f"{recorded!r} of metrics.json (damaged or edited); {_FIX}")
        if scenario.vehicle_name not in series:  # (refused after the series' own checks)
            deferred = (f"{str(path)!r}: holds no timeseries_{scenario.vehicle_name}.csv, the "
                        f"time series of its run; {_FIX}")
        kind = "run"
        scenarios = dict.fromkeys(series, scenario)
        ended = dict.fromkeys(series, _ended(metrics, None))
    elif not series:
        raise FolderError(f"{str(path)!r}: holds no timeseries_<name>.csv; {_FIX}")
    else:
        raise FolderError(f"{str(path)!r}: holds no scenario.toml; rerun 'trailersim run' "
                          "into it")
    for name, s in series.items():
        _check_series(path / f"timeseries_{name}.csv", s, scenarios[name], ended[name])
    if deferred is not None:
        raise FolderError(deferred)
    digests = recorded_digests(path)
    for file, text in read.items():
        _verify(file, text.encode("utf-8"), digests)
    return RunFolder(path, kind, metrics, series, units, toml, scenarios, digests)


def tracks_from_folder(folder) -> list:
    """The animation's tracks (:class:`trailersim.plotting.animation.Track`) of a run or paper
    folder, or of a :class:`RunFolder`; the paper's passive vehicle on the left of the active
    one."""
    from trailersim.plotting.animation import track

    f = folder if isinstance(folder, RunFolder) else read_folder(folder)
    if f.kind == "study":
        raise FolderError(f"{str(f.path)!r}: is a study folder; animate one run of it "
                          "('trailersim run') or the paper's experiment")
    tracks = []
    for name, s in f.series.items():
        sc = f.scenarios[name]
        q = np.column_stack([s[c] for c in sc.model.q_names])
        tracks.append(track(name, sc, s["t"], q, np.column_stack([s["xr"], s["yr"]])))
    return sorted(tracks, key=lambda tr: tr.steered_trailer)


def get_dotted(tree: dict, dotted: str):
    """``tree["a"]["b"]`` for ``"a.b"``; None where a key is missing."""
    cur = tree
    for part in dotted.split("."):
        if not isinstance(cur, dict) or part not in cur:
            return None
        cur = cur[part]
    return cur


def flatten(tree: dict, prefix: str = "") -> dict:
    """``{"a": {"b": 1}}`` → ``{"a.b": 1}`` (lists kept as values)."""
    out = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out
