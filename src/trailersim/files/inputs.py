"""Reading input files from disk: TOML documents and waypoint CSVs, as bytes checked and parsed.

The only module of :mod:`trailersim.files` that opens files. Values are parsed as data (TOML,
numbers), never evaluated. Problems are :class:`~trailersim.errors.ScenarioFileError` lines naming
the file. Limits, so that a wrong path (``/dev/zero``, a data dump) cannot exhaust the machine:
at most :data:`MAX_INPUT_BYTES` are read from a file, and a TOML document nests at most
:data:`MAX_NESTING` tables and arrays deep. Text must be UTF-8.
"""

from __future__ import annotations

import csv
import re
import tomllib
from pathlib import Path as FsPath

import numpy as np

from trailersim.errors import ScenarioFileError

__all__ = ["read_toml", "read_waypoints_csv", "MAX_INPUT_BYTES", "MAX_NESTING"]

#: Largest input file read [bytes] (64 MiB): scenario, study and waypoint files are far smaller.
MAX_INPUT_BYTES = 64 * 1024 * 1024
#: Deepest nesting of tables and arrays in a TOML document (a study of paths of points needs 9).
MAX_NESTING = 32


def _read_text(path: FsPath, where: str, what: str, encoding: str = "utf-8") -> str:
    """At most :data:`MAX_INPUT_BYTES` of ``path``, decoded; one-line errors starting ``where``.

    ``OSError`` is left to the caller (its message depends on the file's role)."""
    with open(path, "rb") as fh:
        data = fh.read(MAX_INPUT_BYTES + 1)
    if len(data) > MAX_INPUT_BYTES:
        raise ScenarioFileError(
            f"{where}: larger than {MAX_INPUT_BYTES // (1024 * 1024)} MiB (got more than "
            f"{MAX_INPUT_BYTES} bytes; expected {what}: is it the right file?)")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise ScenarioFileError(
            f"{where}: not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start} "
            f"(expected {what} in UTF-8; convert it, e.g. iconv -f latin1 -t utf-8)") from None


def _depth(obj) -> int:
    """Nesting depth of tables and arrays (iterative: no recursion limit)."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        cur, d = stack.pop()
        if isinstance(cur, dict):
            items = cur.values()
        elif isinstance(cur, list):
            items = cur
        else:
            continue
        deepest = max(deepest, d + 1)
        if deepest > MAX_NESTING:
            break
        stack.extend((x, d + 1) for x in items)
    return deepest


def read_toml(path) -> dict:
    """Parse a TOML file; a syntax error names the file and the line.

    Raises
    ------
    ScenarioFileError
    """
    path = FsPath(path)
    try:
        text = _read_text(path, str(path), "a TOML file")
    except FileNotFoundError:
        raise ScenarioFileError(f"{path}: no such file") from None
    except OSError as exc:
        raise ScenarioFileError(f"{path}: cannot be read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        where = f"line {m.group(1)}" if m else "end of file"
        raise ScenarioFileError(f"{path}: {where}: invalid TOML: {msg}") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise ScenarioFileError(f"{path}: invalid TOML: {exc} (expected numbers of at most "
                                "4300 digits)") from None
    except RecursionError:
        data = None
    if data is None or _depth(data) > MAX_NESTING:
        raise ScenarioFileError(
            f"{path}: tables and arrays nested too deeply (got more than {MAX_NESTING} levels; "
            f"expected at most {MAX_NESTING})")
    return data


def read_waypoints_csv(path, source: str = "", key: str = "path.csv") -> np.ndarray:
    """Read waypoints from a CSV file: columns x, y [m], with or without a header line.

    With a header, the columns named ``x`` and ``y`` (any case) are used and others ignored;
    without one, the first two columns. Blank lines and lines starting with ``#`` are skipped.
    Parsed as numbers (``float``), never evaluated.

    Returns
    -------
    ndarray, shape (N, 2)

    Raises
    ------
    ScenarioFileError
        Naming the scenario file, the key, the CSV file and the line.
    """
    where = f"{source}: {key}" if source else key
    path = FsPath(path)
    try:
        text = _read_text(path, f"{where}: {path}", "a CSV file with columns x, y",
                          encoding="utf-8-sig")
    except OSError as exc:
        raise ScenarioFileError(
            f"{where}: cannot read the waypoints file (got {str(path)!r}; expected a CSV file "
            f"with columns x, y: {exc.strerror or exc})") from None
    try:
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))
                if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise ScenarioFileError(f"{where}: {path}: not a CSV file ({exc}; expected lines "
                                "'x, y')") from None
    if not rows:
        raise ScenarioFileError(f"{where}: {path}: no waypoints (expected lines 'x, y')")
    cols = (0, 1)
    first = [c.strip().lower() for c in rows[0][1]]
    if not all(_parses(c) for c in first[:2]):
        if "x" not in first or "y" not in first:
            raise ScenarioFileError(
                f"{where}: {path}: line {rows[0][0]}: header {rows[0][1]} has no columns x and y "
                "(expected a header naming x and y, or numbers only)")
        cols = (first.index("x"), first.index("y"))
        rows = rows[1:]
    pts = []
    for lineno, r in rows:
        try:
            pts.append((float(r[cols[0]]), float(r[cols[1]])))
        except (ValueError, IndexError):
            raise ScenarioFileError(
                f"{where}: {path}: line {lineno}: not a point (got {','.join(r)!r}; expected two "
                "numbers x, y [m])") from None
    return np.array(pts, dtype=float).reshape(-1, 2)


def _parses(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
