"""Reading input files from disk: TOML documents, waypoint CSVs and site layouts (CSV, GeoJSON),
as bytes checked and parsed; and the same checks for documents given as bytes (an upload to
``trailersim studio``: :func:`loads_toml`, :func:`loads_json`).

The only module of :mod:`trailersim.files` that opens files. Values are parsed as data (TOML,
numbers), never evaluated. Problems are :class:`~trailersim.errors.ScenarioFileError` lines naming
the file. Limits, so that a wrong path (``/dev/zero``, a data dump) cannot exhaust the machine:
at most :data:`MAX_INPUT_BYTES` are read from a file, and a TOML document nests at most
:data:`MAX_NESTING` tables and arrays deep. Text must be UTF-8.
"""

from __future__ import annotations

import csv
import errno
import json
import re
import tomllib
from pathlib import Path as FsPath

import numpy as np

from trailersim.errors import ScenarioFileError

__all__ = ["read_toml", "loads_toml", "loads_json", "read_waypoints_csv", "read_site_file",
           "MAX_INPUT_BYTES", "MAX_NESTING", "MAX_SITE_FILE_BYTES"]

#: Largest input file read [bytes] (64 MiB): scenario, study and waypoint files are far smaller.
MAX_INPUT_BYTES = 64 * 1024 * 1024
#: Deepest nesting of tables and arrays in a TOML document (a study of paths of points needs 9).
MAX_NESTING = 32
#: Largest site file read [bytes] (128 MiB): room for every site within the site's limits
#: (10,000 obstacles, 1,000,000 vertices) as :func:`trailersim.files.dump_scenario` writes it
#: (compact GeoJSON, closed rings, every coordinate to 17 digits: at most 52 bytes a point, one
#: more point a ring, 1.3 kB an obstacle's name and kind; 83 MB in all).
MAX_SITE_FILE_BYTES = 128 * 1024 * 1024


def _limit_and_decode(data: bytes, limit: int, where: str, what: str,
                      encoding: str = "utf-8") -> str:
    """``data`` decoded, refused when longer than ``limit`` bytes or not ``encoding``: the checks
    every input gets, from a file or from an upload."""
    if len(data) > limit:
        raise ScenarioFileError(
            f"{where}: larger than {limit / (1024 * 1024):g} MiB (got more than "
            f"{limit} bytes; expected {what}: is it the right file?)")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise ScenarioFileError(
            f"{where}: not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start} "
            f"(expected {what} in UTF-8; convert it, e.g. iconv -f latin1 -t utf-8)") from None


def _read_text(path: FsPath, where: str, what: str, encoding: str = "utf-8",
               limit: int | None = None) -> str:
    """At most ``limit`` bytes (default :data:`MAX_INPUT_BYTES`) of ``path``, decoded; one-line
    errors starting ``where``.

    ``OSError`` is left to the caller (its message depends on the file's role)."""
    limit = MAX_INPUT_BYTES if limit is None else limit
    if "\x00" in str(path):  # a name no file can have (a file's value; open raises ValueError)
        raise OSError(errno.EINVAL, "embedded null byte", str(path))
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    return _limit_and_decode(data, limit, where, what, encoding)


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
    return _parse_toml(text, str(path))


def loads_toml(data: bytes, source: str) -> dict:
    """Parse a TOML document given as bytes (an upload), with the checks and limits of
    :func:`read_toml`: at most :data:`MAX_INPUT_BYTES`, UTF-8, nested at most
    :data:`MAX_NESTING` deep; ``source`` names it in the one-line errors.

    Raises
    ------
    ScenarioFileError
    """
    return _parse_toml(_limit_and_decode(bytes(data), MAX_INPUT_BYTES, source, "a TOML file"),
                       source)


def loads_json(data: bytes, source: str):
    """Parse a JSON document given as bytes with the limits of a scenario file (at most
    :data:`MAX_INPUT_BYTES`, UTF-8, nested at most :data:`MAX_NESTING` deep): the form in which
    a page sends a scenario's fields. Parsed as data, never evaluated.

    Raises
    ------
    ScenarioFileError
    """
    text = _limit_and_decode(bytes(data), MAX_INPUT_BYTES, source, "a JSON document")
    try:
        doc, deep = json.loads(text), False
    except RecursionError:
        doc, deep = None, True
    except ValueError as exc:
        raise ScenarioFileError(f"{source}: not JSON ({exc}; expected a JSON document)") from None
    if deep or _depth(doc) > MAX_NESTING:
        raise ScenarioFileError(
            f"{source}: tables and arrays nested too deeply (got more than {MAX_NESTING} levels; "
            f"expected at most {MAX_NESTING})")
    return doc


def _parse_toml(text: str, where: str) -> dict:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        at = f"line {m.group(1)}" if m else "end of file"
        raise ScenarioFileError(f"{where}: {at}: invalid TOML: {msg}") from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise ScenarioFileError(f"{where}: invalid TOML: {exc} (expected numbers of at most "
                                "4300 digits)") from None
    except RecursionError:
        data = None
    if data is None or _depth(data) > MAX_NESTING:
        raise ScenarioFileError(
            f"{where}: tables and arrays nested too deeply (got more than {MAX_NESTING} levels; "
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
    rows = _csv_rows(text, f"{where}: {path}", "'x, y'")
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


def read_site_file(path, source: str = "", key: str = "site") -> list[dict]:
    """Read a site layout: obstacles ``{name, kind, polygon[, holes]}`` from a CSV or a GeoJSON
    file (by its suffix: ``.csv``; ``.geojson`` or ``.json``). Parsed as data, never evaluated;
    the sizes are bounded (:data:`MAX_SITE_FILE_BYTES`, and the limits of
    :class:`~trailersim.geometry.site.Site` on obstacles and vertices, counted before any number
    is converted).

    CSV: a header naming the columns ``name``, ``kind``, ``x``, ``y`` (any order and case,
    others ignored), then one line per corner; the consecutive lines of a name are one polygon.
    GeoJSON (RFC 7946, with x, y in metres of the scenario's frame instead of longitude and
    latitude): a FeatureCollection, a Feature or a bare geometry; Polygon and MultiPolygon
    geometries (the parts of a MultiPolygon become obstacles ``name.0``, ``name.1``, ...);
    properties ``name`` (default ``feature N``) and ``kind`` (default ``"keep_out"``).

    Raises
    ------
    ScenarioFileError
        Naming the scenario file, the key, the site file and the line or feature.
    """
    where = f"{source}: {key}" if source else key
    path = FsPath(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".geojson", ".json"):
        raise ScenarioFileError(f"{where}: {path}: unknown site file type (got {suffix!r}; "
                                "expected .csv or .geojson)")
    what = "a site CSV (name, kind, x, y)" if suffix == ".csv" else "a GeoJSON file"
    try:
        text = _read_text(path, f"{where}: {path}", what, encoding="utf-8-sig",
                          limit=MAX_SITE_FILE_BYTES)
    except OSError as exc:
        raise ScenarioFileError(f"{where}: cannot read the site file (got {str(path)!r}; "
                                f"expected {what}: {exc.strerror or exc})") from None
    return (_site_csv if suffix == ".csv" else _site_geojson)(text, f"{where}: {path}")


def _too_many(where: str, what: str, limit: int, fix: str) -> ScenarioFileError:
    return ScenarioFileError(f"{where}: more than {limit:,} {what} (expected at most {limit:,}: "
                             f"{fix})")


def _check_counts(where: str, obstacles: int, vertices: int) -> None:
    """The site's limits (:data:`~trailersim.geometry.site.MAX_OBSTACLES`,
    :data:`~trailersim.geometry.site.MAX_SITE_VERTICES`), checked on the counts alone, before
    any polygon is built."""
    from trailersim.geometry.site import MAX_OBSTACLES, MAX_SITE_VERTICES

    if obstacles > MAX_OBSTACLES:
        raise _too_many(where, "obstacles", MAX_OBSTACLES,
                        "merge small ones, or keep only those near the route")
    if vertices > MAX_SITE_VERTICES:
        raise _too_many(where, "vertices", MAX_SITE_VERTICES,
                        "simplify the polygons, e.g. with shapely's simplify, or keep only the "
                        "obstacles near the route")


def _csv_rows(text: str, where: str, expected: str) -> list[tuple[int, list[str]]]:
    """The non-blank, non-comment rows of a CSV text with their line numbers; one-line
    ScenarioFileError naming ``where`` for text that is not CSV."""
    try:
        return [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))
                if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    except csv.Error as exc:
        raise ScenarioFileError(f"{where}: not a CSV file ({exc}; expected lines {expected})"
                                ) from None


def _site_csv(text: str, where: str) -> list[dict]:
    rows = _csv_rows(text, where, "'name, kind, x, y'")
    if not rows:
        raise ScenarioFileError(f"{where}: no obstacles (expected a header name, kind, x, y "
                                "and one line per corner)")
    header = [c.strip().lower() for c in rows[0][1]]
    if not {"name", "kind", "x", "y"} <= set(header):
        raise ScenarioFileError(f"{where}: line {rows[0][0]}: header {rows[0][1]} lacks a "
                                "column of name, kind, x, y (expected a header naming all four)")
    col = {c: header.index(c) for c in ("name", "kind", "x", "y")}
    _check_counts(where, 0, len(rows) - 1)  # one line per corner
    out: list[dict] = []
    for lineno, r in rows[1:]:
        try:
            name, kind = r[col["name"]].strip(), r[col["kind"]].strip()
            x, y = float(r[col["x"]]), float(r[col["y"]])
        except (ValueError, IndexError):
            raise ScenarioFileError(
                f"{where}: line {lineno}: not a corner (got {','.join(r)!r}; expected name, "
                "kind and two numbers x, y [m])") from None
        if out and out[-1]["name"] == name:
            if out[-1]["kind"] != kind:
                raise ScenarioFileError(
                    f"{where}: line {lineno}: kind {kind!r} differs from {out[-1]['kind']!r} "
                    f"given before for {name!r} (expected one kind per obstacle)")
            out[-1]["polygon"].append([x, y])
        else:
            if any(o["name"] == name for o in out):
                raise ScenarioFileError(
                    f"{where}: line {lineno}: the corners of {name!r} are not consecutive "
                    "(expected all lines of an obstacle together)")
            out.append({"name": name, "kind": kind, "polygon": [[x, y]]})
    _check_counts(where, len(out), 0)
    return out


def _site_geojson(text: str, where: str) -> list[dict]:
    try:
        doc = json.loads(text)
    except RecursionError:
        raise ScenarioFileError(f"{where}: nested too deeply (expected a GeoJSON file)") from None
    except ValueError as exc:
        raise ScenarioFileError(f"{where}: not JSON ({exc}; expected a GeoJSON file)") from None
    if not isinstance(doc, dict):
        raise ScenarioFileError(f"{where}: not a GeoJSON object (expected a FeatureCollection, "
                                "a Feature or a geometry)")
    kind = doc.get("type")
    if kind == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise ScenarioFileError(f"{where}: features is not a list (expected a list of "
                                    "Features)")
    elif kind == "Feature":
        features = [doc]
    elif kind in ("Polygon", "MultiPolygon"):
        features = [{"type": "Feature", "geometry": doc, "properties": {}}]
    else:
        raise ScenarioFileError(f"{where}: type {kind!r} (expected FeatureCollection, Feature, "
                                "Polygon or MultiPolygon)")
    _count_geojson(features, where)
    out = []
    for i, f in enumerate(features):
        fw = f"{where}: feature {i}"
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise ScenarioFileError(f"{fw}: not a Feature (expected {{\"type\": \"Feature\", "
                                    "...}})")
        props = f.get("properties") or {}
        geom = f.get("geometry")
        if not isinstance(props, dict) or not isinstance(geom, dict):
            raise ScenarioFileError(f"{fw}: geometry or properties is not an object (expected "
                                    "a Polygon or MultiPolygon geometry)")
        name = props.get("name", f"feature {i}")
        kind = props.get("kind", "keep_out")
        if not isinstance(name, str) or not isinstance(kind, str):
            raise ScenarioFileError(f"{fw}: properties name and kind must be strings (got "
                                    f"{name!r}, {kind!r})")
        coords = geom.get("coordinates")
        if geom.get("type") == "Polygon":
            polys = [coords]
        elif geom.get("type") == "MultiPolygon" and isinstance(coords, list):
            polys = coords
        else:
            raise ScenarioFileError(f"{fw}: geometry type {geom.get('type')!r} (expected "
                                    "Polygon or MultiPolygon)")
        for j, rings in enumerate(polys):
            if not isinstance(rings, list) or not rings:
                raise ScenarioFileError(f"{fw}: a polygon has no rings (expected "
                                        "[[[x, y], ...], ...])")
            part = name if len(polys) == 1 else f"{name}.{j}"
            rings = [_xy(r, f"{fw}: polygon {j}") for r in rings]
            out.append({"name": part, "kind": kind, "polygon": rings[0], "holes": rings[1:]})
    return out


def _count_geojson(features: list, where: str) -> None:
    """The site's limits checked on the parsed document's counts of polygons and positions,
    before any position is converted (malformed parts are left to the conversion's messages)."""
    from trailersim.geometry.site import MAX_OBSTACLES, count_vertices

    parts = []
    for f in features:
        if len(parts) > MAX_OBSTACLES:
            break
        geom = f.get("geometry") if isinstance(f, dict) else None
        coords = geom.get("coordinates") if isinstance(geom, dict) else None
        if isinstance(coords, list):
            polys = [coords] if geom.get("type") == "Polygon" else coords
            parts += [{"polygon": r[0], "holes": r[1:]} for r in polys
                      if isinstance(r, list) and r]
    _check_counts(where, len(parts), count_vertices(parts))


def _xy(ring, where: str) -> list:
    """A GeoJSON ring's positions as [x, y] (an altitude, the third number, is dropped)."""
    if not isinstance(ring, list) or not all(isinstance(p, list) and len(p) >= 2 for p in ring):
        raise ScenarioFileError(f"{where}: a ring is not a list of positions (expected "
                                "[[x, y], ...])")
    return [p[:2] for p in ring]
