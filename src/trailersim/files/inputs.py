"""Reading input files from disk: TOML documents and waypoint CSVs, as bytes checked and parsed.

The only module of :mod:`trailersim.files` that opens files. Values are parsed as data (TOML,
numbers), never evaluated. Problems are :class:`~trailersim.errors.ScenarioFileError` lines naming
the file.
"""

from __future__ import annotations

import csv
import re
import tomllib
from pathlib import Path as FsPath

import numpy as np

from trailersim.errors import ScenarioFileError

__all__ = ["read_toml", "read_waypoints_csv"]


def read_toml(path) -> dict:
    """Parse a TOML file; a syntax error names the file and the line.

    Raises
    ------
    ScenarioFileError
    """
    path = FsPath(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioFileError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioFileError(f"{path}: cannot be read: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        where = f"line {m.group(1)}" if m else "end of file"
        raise ScenarioFileError(f"{path}: {where}: invalid TOML: {msg}") from None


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
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ScenarioFileError(
            f"{where}: cannot read the waypoints file (got {str(path)!r}; expected a CSV file "
            f"with columns x, y: {exc.strerror or exc})") from None
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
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
