"""One self-contained HTML page of a run, of the paper's experiment or of a study.

:func:`write_report` writes ``DIR/report.html`` for an output folder of ``trailersim run``,
``paper`` or ``sweep`` (:func:`trailersim.output.read.read_folder`). Everything is inside the
file — the figures as PNG data URIs, the animation as an MP4 data URI, plotly's JavaScript inline
— so it opens from disk, offline, and no request leaves the page.

Every number taken from ``metrics.json`` (or ``summary.csv``) is in an element with a stable
``id`` and the attributes ``data-key`` (its dotted key) and ``data-value`` (the exact value),
which the browser tests compare with the file.
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import io
import json
import math
import platform
from pathlib import Path

import numpy as np

from trailersim.errors import FolderError
from trailersim.output.read import (
    RunFolder,
    flatten,
    get_dotted,
    read_folder,
    read_verified,
)

__all__ = ["write_report", "build_report", "REPORT_FILE", "non_finite_metrics"]

#: The report's file name inside the folder.
REPORT_FILE = "report.html"

#: Headline measures of a run: (dotted key in metrics.json, label).
RUN_MEASURES = (
    ("iae.ef", "tractor index ef = ∫(100|ex1| + 100|ey1| + 10|eφ|) dt (eq. 48)"),
    ("iae.er", "trailer index er = ∫(100|ex2| + 100|ey2| + 10|eθ|) dt (eq. 48)"),
    ("iae.em", "velocity index em = ∫100(|ev| + |ew1| + |ew2|) dt (eq. 49)"),
    ("signed_area.ef", "ef read as |∫e dt|"),
    ("signed_area.er", "er read as |∫e dt|"),
    ("signed_area.em", "em read as |∫e dt|"),
    ("final_window_rms.x2", "final-window RMS ex2 [m]"),
    ("final_window_rms.y2", "final-window RMS ey2 [m]"),
    ("max_trailer_offset_m", "largest trailer offset from the path after the transient [m]"),
    ("swept_path_width_m", "swept-path width after the transient [m]"),
    ("hitch_error_max_rad", "largest hitch-angle error [rad]"),
    ("qp.failures", "QP failures"),
)

_TABLE4 = ("x1", "y1", "phi", "ef", "x2", "y2", "theta", "er")
_TABLE5 = ("v", "w1", "w2", "em")

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1180px;margin:0 auto;
padding:0 1.2em 3em;color:#1d1d1f;line-height:1.45}
h1{font-size:1.6em;margin:.8em 0 .2em}h2{font-size:1.25em;border-bottom:1px solid #ddd;
padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #d6d6d6;padding:.25em .6em;text-align:right}
th{background:#f3f4f6}td.l,th.l{text-align:left}
.meta{color:#555;font-size:.92em}.bad{color:#b00020;font-weight:600}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{color:#444;font-size:.9em}
pre{background:#f6f8fa;padding:.8em;overflow:auto;font-size:.85em;max-height:32em}
video,img.anim{max-width:100%;border:1px solid #ddd}
nav a{margin-right:1em}
"""


def _esc(x) -> str:
    return html.escape(str(x), quote=True)


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.6g}"
    if isinstance(v, list):
        return ", ".join(_fmt(x) for x in v)
    return str(v)


def _id(key: str) -> str:
    return "m-" + "".join(ch if ch.isalnum() or ch in "_-" else "-" for ch in key)


def _cell(key: str, value, prefix: str = "m-") -> str:
    """A cell holding one number of the record, with its id, key and exact value."""
    data = json.dumps(value)  # the exact value (floats round-trip), escaped once below
    ident = prefix + _id(key)[2:]
    return (f'<td id="{_esc(ident)}" data-key="{_esc(key)}" data-value="{_esc(data)}">'
            f"{_esc(_fmt(value))}</td>")


def _png(f: RunFolder, path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(read_verified(f, path)).decode("ascii")


def _table(header: list[str], rows: list[list[str]], left: int = 1) -> str:
    head = "".join(f'<th class="{"l" if i < left else ""}">{_esc(h)}</th>'
                   for i, h in enumerate(header))
    body = "".join("<tr>" + "".join(r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _td(text, left: bool = False) -> str:
    return f'<td class="{"l" if left else ""}">{_esc(text)}</td>'


# ------------------------------------------------------------------------------------------------
# sections of a run or the paper


def _paper_indices(m: dict) -> str:
    rep = m.get("paper", {})
    parts = []
    for title, keys in (("Table 4 — posture tracking error indices (eq. 48)", _TABLE4),
                        ("Table 5 — velocity tracking error indices (eq. 49, u_r − u)",
                         _TABLE5)):
        rows = []
        for vehicle in ("active", "passive"):
            for k in keys:
                rows.append([_td(vehicle, True), _td(k, True),
                             _cell(f"paper.{vehicle}.{k}", get_dotted(rep, f"{vehicle}.{k}")),
                             _cell(f"{vehicle}.signed_area.{k}",
                                   get_dotted(m, f"{vehicle}.signed_area.{k}")),
                             _cell(f"{vehicle}.iae.{k}", get_dotted(m, f"{vehicle}.iae.{k}"))])
        parts.append(f"<h3>{_esc(title)}</h3>" + _table(
            ["vehicle", "index", "paper", "computed |∫e dt|", "computed ∫|e| dt"], rows, 2))
    imp = m.get("improvement_percent", {})
    rows = [[_td(k, True), _cell(f"paper.improvement_percent.{k}",
                                 get_dotted(rep, f"improvement_percent.{k}")),
             _cell(f"improvement_percent.signed_area.{k}", get_dotted(imp, f"signed_area.{k}")),
             _cell(f"improvement_percent.iae.{k}", get_dotted(imp, f"iae.{k}"))]
            for k in ("ef", "er", "em")]
    parts.append("<h3>Improvement of active over passive [%]</h3>" + _table(
        ["index", "paper", "computed |∫e dt|", "computed ∫|e| dt"], rows))
    rows = [[_td(label, True)] + [_cell(f"{v}.{key}", get_dotted(m, f"{v}.{key}"))
                                  for v in ("active", "passive")]
            for key, label in RUN_MEASURES if get_dotted(m, f"active.{key}") is not None]
    parts.append("<h3>Further measures</h3>" + _table(["measure", "active", "passive"], rows))
    return "".join(parts)


def _run_indices(m: dict) -> str:
    rows = [[_td(label, True), _cell(key, get_dotted(m, key))]
            for key, label in RUN_MEASURES if get_dotted(m, key) is not None]
    return _table(["measure", "value"], rows)


def _spatial(m: dict, vehicles: list[str] | None) -> str:
    """The ``swept.*`` and ``site.*`` results, when the run has them (per vehicle for paper)."""
    scopes = [(v, m.get(v, {})) for v in vehicles] if vehicles else [("", m)]
    rows, cols = {}, []
    for scope, tree in scopes:
        if not isinstance(tree, dict):
            continue
        flat = {k: v for k, v in flatten(tree).items() if k.split(".")[0] in ("swept", "site")}
        if flat:
            cols.append(scope)
        for k, v in flat.items():
            rows.setdefault(k, {})[scope] = (f"{scope}.{k}" if scope else k, v)
    if not rows:
        return ""
    body = [[_td(k, True)] + [(_cell(*rows[k][c]) if c in rows[k] else _td("—")) for c in cols]
            for k in rows]
    return ('<h2 id="spatial">Swept path and clearances</h2>'
            + _table(["measure"] + [c or "value" for c in cols], body))


def non_finite_metrics(m: dict) -> list[tuple[str, float]]:
    """``[(dotted key, value)]`` of the numbers of ``metrics.json`` that are NaN or ±inf."""
    return [(k, v) for k, v in flatten(m).items()
            if isinstance(v, float) and not math.isfinite(v)]


def _notes(m: dict, vehicles: list[str] | None) -> str:
    out = []
    bad = non_finite_metrics(m)
    if bad:
        listed = ", ".join(f"{k} = {v}" for k, v in bad[:10]) + (", ..." if len(bad) > 10
                                                                 else "")
        out.append(f'<p class="bad" id="non-finite">{len(bad)} value(s) of metrics.json are not '
                   f"finite (NaN or ±inf), shown as they are: {_esc(listed)}</p>")
    for scope in vehicles or [None]:
        tree = m.get(scope, {}) if scope else m
        status = tree.get("status") if isinstance(tree, dict) else None
        if status and status != "ok":
            out.append(f'<p class="bad">{_esc(scope or "the run")} ended early: '
                       f'{_esc(status)}</p>')
        notes = tree.get("notes") if isinstance(tree, dict) else None
        for note in notes if isinstance(notes, list) else [] if notes is None else [notes]:
            out.append(f'<p class="meta">{_esc((scope + ": ") if scope else "")}{_esc(note)}</p>')
    return "".join(out)


def _series_figure(f: RunFolder) -> str:
    """Interactive time series (plotly): position errors of P and K, hitch angle, velocities,
    torques; every vehicle of the folder overlaid."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    train = any("theta1" in s for s in f.series.values())
    panels = (("|P − P_r| [m]", lambda s: np.hypot(s["x1"] - s["xr"], s["y1"] - s["yr"])),
              ("|K − K_r| [m]" + (" (last cart)" if train else ""),
               lambda s: np.hypot(s["x2"] - s["x2r"], s["y2"] - s["y2r"])
               if "x2r" in s else None),
              ("hitch angle φ − θ [rad]" if not train else "hitch angles [rad]", None),
              ("speed v [m/s]", lambda s: s.get("v")),
              ("torque τr [N m]", lambda s: s.get("tau_r")))
    fig = make_subplots(rows=len(panels), cols=1, shared_xaxes=True, vertical_spacing=0.03,
                        subplot_titles=[p[0] for p in panels])
    colors = {"active": "#d62728", "passive": "#1f77b4"}
    for name, s in f.series.items():
        k = max(1, s["t"].size // 2000)
        hitches = _hitches(s)
        for row, (_label, make) in enumerate(panels, 1):
            if make is None:  # the hitch panel: every hitch (one trace per hitch)
                curves = [(name if len(hitches) == 1 else f"{name}: {label}", hitch)
                          for label, hitch, _ in hitches]
            else:
                y = make(s)
                curves = [] if y is None else [(name, y)]
            for trace_name, y in curves:
                fig.add_trace(go.Scatter(x=s["t"][::k], y=np.asarray(y)[::k], mode="lines",
                                         name=trace_name, legendgroup=name,
                                         showlegend=row == 1 or (make is None
                                                                 and len(hitches) > 1),
                                         line={"color": colors.get(name), "width": 1.2}),
                              row=row, col=1)
        for label, _, ref in hitches:
            if ref is not None:
                fig.add_trace(go.Scatter(x=s["t"][::k], y=ref[::k], mode="lines",
                                         name=f"{name}: reference "
                                              f"{label.replace(' − ', 'r − ')}r",
                                         line={"dash": "dot", "width": 1,
                                               "color": colors.get(name)}), row=3, col=1)
    fig.update_xaxes(title_text="t [s]", row=len(panels), col=1)
    fig.update_layout(height=260 * len(panels), margin={"l": 60, "r": 20, "t": 40, "b": 40},
                      hovermode="x unified", template="plotly_white")
    return fig.to_html(full_html=False, include_plotlyjs=True, div_id="timeseries",
                       config={"displaylogo": False})


def _headings(s: dict) -> list[str]:
    """The heading columns of a time series: phi, then theta (one trailer) or theta1 … thetaN."""
    if "theta" in s:
        return ["phi", "theta"]
    n = 1
    while f"theta{n + 1}" in s:
        n += 1
    return ["phi", *(f"theta{i}" for i in range(1, n + 1))]


def _hitches(s: dict) -> list[tuple[str, np.ndarray, np.ndarray | None]]:
    """Every hitch angle of a time series: (label, angle, reference or None) [rad]."""
    heads = _headings(s)
    sym = {"phi": "φ", "theta": "θ"}
    out = []
    for a, b in zip(heads[:-1], heads[1:]):
        label = f"{sym.get(a, 'θ' + a[5:])} − {sym.get(b, 'θ' + b[5:])}"
        ref = s[a + "r"] - s[b + "r"] if a + "r" in s and b + "r" in s else None
        out.append((label, s[a] - s[b], ref))
    return out


def _trajectory_figure(f: RunFolder) -> str:
    import plotly.graph_objects as go

    fig = go.Figure()
    first = next(iter(f.series.values()))
    k = max(1, first["t"].size // 3000)
    fig.add_trace(go.Scatter(x=first["xr"][::k], y=first["yr"][::k], mode="lines",
                             name="reference path of P", line={"dash": "dashdot",
                                                               "color": "#1f77b4"}))
    for name, s in f.series.items():
        k = max(1, s["t"].size // 3000)
        fig.add_trace(go.Scatter(x=s["x1"][::k], y=s["y1"][::k], mode="lines",
                                 name=f"{name}: tractor P", line={"width": 1.2}))
        if "xK1" in s:  # a train: every cart's K_i
            i = 1
            while f"xK{i}" in s:
                fig.add_trace(go.Scatter(x=s[f"xK{i}"][::k], y=s[f"yK{i}"][::k],
                                         mode="lines", name=f"{name}: cart {i} K{i}",
                                         line={"width": 1.2, "dash": "dot"}))
                i += 1
        elif "x2" in s:
            fig.add_trace(go.Scatter(x=s["x2"][::k], y=s["y2"][::k], mode="lines",
                                     name=f"{name}: trailer K", line={"width": 1.2,
                                                                      "dash": "dot"}))
    fig.update_layout(height=560, template="plotly_white", xaxis_title="x [m]",
                      yaxis_title="y [m]", yaxis={"scaleanchor": "x", "scaleratio": 1},
                      margin={"l": 60, "r": 20, "t": 20, "b": 40})
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id="trajectory",
                       config={"displaylogo": False})


def _animation(f: RunFolder) -> str:
    mp4, gif = f.path / "animation.mp4", f.path / "animation.gif"
    if mp4.is_file():
        data = base64.b64encode(read_verified(f, mp4)).decode("ascii")
        media = (f'<video id="animation" controls muted loop playsinline preload="auto" '
                 f'src="data:video/mp4;base64,{data}"></video>')
    elif gif.is_file():
        data = base64.b64encode(read_verified(f, gif)).decode("ascii")
        media = (f'<img id="animation" class="anim" alt="animation of the run" '
                 f'src="data:image/gif;base64,{data}">')
    else:
        return ('<p class="meta">No animation in this folder (write one with '
                f'<code>trailersim animate {_esc(f.path)}</code>).</p>')
    side = " — passive (left) and active (right) side by side" if f.kind == "paper" else ""
    return (f"<figure>{media}<figcaption>The run in real time{side}: the bodies and wheels, the "
            "envelope they have swept (light), the trails of P (red) and K (black), the "
            "reference path (dash-dot), the time and the hitch angle φ − θ.</figcaption>"
            "</figure>")


def _figures(f: RunFolder, names: dict) -> str:
    out = []
    for png in sorted(f.path.glob("*.png")):
        caption = names.get(png.stem, png.stem.replace("_", " "))
        out.append(f'<figure><img alt="{_esc(caption)}" src="{_png(f, png)}">'
                   f"<figcaption>{_esc(caption)}</figcaption></figure>")
    return "".join(out) or '<p class="meta">No figures in this folder.</p>'


def _versions(record: dict, timings) -> str:
    from importlib.metadata import PackageNotFoundError, version

    from trailersim._version import __version__

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    rows = [[_td(k, True), _td(_fmt(v), True)] for k, v in (record or {}).items()]
    rows += [[_td(f"compute time {k} [s]", True), _cell(f"compute_time_s.{k}", v)]
             for k, v in (timings or {}).items()] if isinstance(timings, dict) else []
    rows += [[_td(k, True), _td(v, True)] for k, v in (
        ("report written by trailersim", __version__), ("Python", platform.python_version()),
        ("NumPy", np.__version__), ("matplotlib", installed("matplotlib")),
        ("plotly", installed("plotly")), ("machine", f"{platform.system()} "
                                                    f"{platform.machine()}"))]
    return _table(["", ""], rows)


def _scenario_toml(f: RunFolder) -> str:
    if f.scenario_toml is not None:
        return f.scenario_toml
    from trailersim.files import dumps_scenario

    return "".join(f"# {name}\n{dumps_scenario(sc)}\n" for name, sc in f.scenarios.items())


def _page(title: str, subtitle: str, nav: list[tuple[str, str]], sections: list[str]) -> str:
    links = "".join(f'<a href="#{a}">{_esc(t)}</a>' for a, t in nav)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            '<link rel="icon" href="data:,">'
            f"<title>{_esc(title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{_esc(title)}</h1><p class=\"meta\">{subtitle}</p><nav>{links}</nav>"
            + "".join(f"<section>{s}</section>" for s in sections if s) + "</body></html>\n")


def _run_page(f: RunFolder) -> str:
    from trailersim.plotting import PAPER_FIGURES

    m = f.metrics
    # the files embedded first: a damaged one is refused before the page is built
    animation, figures = _animation(f), _figures(f, PAPER_FIGURES)
    record = m.get("run") if isinstance(m.get("run"), dict) else {}
    vehicles = sorted(f.series) if f.kind == "paper" else None
    if f.kind == "paper":
        title = "trailersim — the paper's experiment (Liu et al. 2020, Section 6)"
        indices = _paper_indices(m)
    else:
        title = f"trailersim — run of {record.get('scenario', f.path.name)}"
        indices = _run_indices(m)
    generated = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    subtitle = (f"Folder <code>{_esc(f.path)}</code>; report written {generated}. The indices "
                "are those of metrics.json in this folder; docs/model.md defines them.")
    spatial = _spatial(m, vehicles)
    sections = [
        '<h2 id="indices">Indices</h2>' + _notes(m, vehicles) + indices,
        spatial,
        '<h2 id="animation-section">Animation</h2>' + animation,
        '<h2 id="series">Time series (interactive: zoom, pan, hover)</h2>' + _series_figure(f)
        + '<h3>Paths</h3>' + _trajectory_figure(f),
        '<h2 id="figures">Figures</h2>' + figures,
        '<h2 id="scenario">Scenario (TOML)</h2><pre id="scenario-toml">'
        + _esc(_scenario_toml(f)) + "</pre>",
        '<h2 id="versions">Versions and timings</h2>' + _versions(record,
                                                                   m.get("compute_time_s")),
    ]
    nav = [("indices", "Indices")] + ([("spatial", "Swept path")] if spatial else []) + [
        ("animation-section", "Animation"), ("series", "Time series"), ("figures", "Figures"),
        ("scenario", "Scenario"), ("versions", "Versions")]
    return _page(title, subtitle, nav, sections)


# ------------------------------------------------------------------------------------------------
# a study


def _read_csv(f: RunFolder, path: Path) -> tuple[list[str], list[dict]]:
    """(header, rows) of a CSV file of the folder."""
    with io.StringIO(read_verified(f, path, text=True), newline="") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames or []), list(reader)


def _number(text):
    try:
        x = float(text)
    except (TypeError, ValueError):
        return text
    return int(x) if x.is_integer() and "." not in str(text) and "e" not in str(text) else x


def _float_or_none(x) -> float | None:
    """A table's value as a number (None when missing or not a number: shown as such)."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(x) else x


def _study_page(f: RunFolder) -> str:
    import tomllib

    import pandas as pd
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from trailersim.batch.study import DEFAULT_METRICS
    from trailersim.batch.summary import _input_columns

    fix = "rerun the study into the folder (or restore the file)"
    try:
        study = tomllib.loads(f.scenario_toml) if f.scenario_toml else {}
    except tomllib.TOMLDecodeError as exc:
        raise FolderError(f"{f.path / 'study.toml'}: not TOML ({exc}); {fix}") from None
    name = study.get("name", f.path.name)
    report = study.get("report")
    listed = report.get("metrics") if isinstance(report, dict) else None
    if listed is not None and not (isinstance(listed, list)
                                   and all(isinstance(m, str) for m in listed)):
        raise FolderError(f"{f.path / 'study.toml'}: report.metrics = {listed!r} is not a list "
                          f"of metric names; {fix}")
    table = f.path / ("results.csv" if (f.path / "results.csv").is_file() else "runs.jsonl")
    try:
        text = io.StringIO(read_verified(f, table, text=True))
        df = pd.read_csv(text) if table.suffix == ".csv" else pd.read_json(text, lines=True)
    except ValueError as exc:  # pandas' parser errors (and "No columns to parse")
        raise FolderError(f"{table}: cannot be read ({' '.join(str(exc).split())}); "
                          f"{fix}") from None
    missing = [c for c in ("run", "status") if c not in df.columns]
    if missing:
        raise FolderError(f"{table}: not a study's table: no column {', '.join(missing)}; {fix}")
    runs = pd.to_numeric(df["run"], errors="coerce")
    bad = df.index[~(runs.notna() & (runs >= 0) & (runs % 1 == 0))]
    if len(bad):
        raise FolderError(f"{table}: column run, row {bad[0] + 1}: {df['run'][bad[0]]!r} is not "
                          f"a run number; {fix}")
    df = df.assign(run=runs.astype("int64"))
    metrics = [m for m in (listed or DEFAULT_METRICS) if m in df.columns]
    inputs = _input_columns(df)
    ok = df[df["status"] == "ok"]
    header, summary = _read_csv(f, f.path / "summary.csv")
    figures = _figures(f, {})  # (read before the page is built, as the tables)
    if "metric" not in header or any(None in r for r in summary):
        what = ("no column metric" if "metric" not in header
                else "a row with more values than the header")
        raise FolderError(f"{f.path / 'summary.csv'}: not a study's summary ({what}); {fix}")
    stats = [c for c in header if c != "metric"]
    rows = []
    for r in summary:
        cells = [_td(r["metric"], True)]
        for c in stats:
            key = f"summary.{r['metric']}.{c}"
            if c == "worst_run" and r[c] not in ("", None):
                cells.append(f'<td id="{_esc(_id(key))}" data-key="{_esc(key)}" '
                             f'data-value="{_esc(r[c])}"><a href="#run-{_esc(r[c])}">'
                             f"{_esc(r[c])}</a></td>")
            else:
                cells.append(_cell(key, _number(r[c])))
        rows.append((r["metric"] in metrics, cells))
    main = [c for first, c in rows if first]  # the study's metrics; the others folded
    rest = [c for first, c in rows if not first]
    summary_html = _table(["metric"] + stats, main) + (
        f"<details><summary>every other measure ({len(rest)})</summary>"
        + _table(["metric"] + stats, rest) + "</details>" if rest else "")

    dist = ""
    if metrics and not ok.empty:
        ncols = min(3, len(metrics))
        nrows = math.ceil(len(metrics) / ncols)
        fig = make_subplots(rows=nrows, cols=ncols, subplot_titles=metrics)
        for i, m in enumerate(metrics):
            fig.add_trace(go.Histogram(x=pd.to_numeric(ok[m], errors="coerce"), name=m,
                                       showlegend=False, marker_color="#1f77b4"),
                          row=i // ncols + 1, col=i % ncols + 1)
        fig.update_layout(height=300 * nrows, template="plotly_white",
                          margin={"l": 50, "r": 20, "t": 40, "b": 40})
        dist = fig.to_html(full_html=False, include_plotlyjs=True, div_id="distributions",
                           config={"displaylogo": False})
    worst_by = metrics[0] if metrics else None
    order = (df.assign(_w=pd.to_numeric(df[worst_by], errors="coerce"))
             .sort_values("_w", ascending=False, na_position="first") if worst_by else df)
    listed = pd.concat([df[df["status"] != "ok"], order[order["status"] == "ok"].head(10)])
    worst_rows = []
    for _, r in listed.iterrows():
        run = int(r["run"])
        cells = [f'<td id="run-{run}" class="l">{run}</td>', _td(r["status"], True)]
        cells += [_td(_fmt(_number(r[c])), True) for c in inputs]
        cells += [_cell(f"runs.{run}.{m}", _float_or_none(r[m]), "r-") for m in metrics]
        worst_rows.append(cells)
    worst = _table(["run", "status"] + inputs + metrics, worst_rows, 2 + len(inputs))
    n_bad = int((df["status"] != "ok").sum())
    subtitle = (f"Folder <code>{_esc(f.path)}</code>: {len(df)} runs, {len(ok)} ok"
                + (f', <span class="bad">{n_bad} not ok</span>' if n_bad else "") + ".")
    sections = [
        '<h2 id="summary">Summary over the runs</h2>' + summary_html,
        '<h2 id="distributions-section">Distributions</h2>' + (
            dist or '<p class="meta">No finished run to draw.</p>'),
        f'<h2 id="worst">Worst runs (by {_esc(worst_by)}, largest first; runs that did not '
        f"finish first)</h2>" + worst,
        '<h2 id="figures">Figures</h2>' + figures,
        '<h2 id="study">Study (TOML)</h2><pre id="scenario-toml">'
        + _esc(f.scenario_toml or "(no study.toml in the folder)") + "</pre>",
        '<h2 id="versions">Versions</h2>' + _versions({}, None),
    ]
    nav = [("summary", "Summary"), ("distributions-section", "Distributions"),
           ("worst", "Worst runs"), ("figures", "Figures"), ("study", "Study"),
           ("versions", "Versions")]
    return _page(f"trailersim — study {name}", subtitle, nav, sections)


def build_report(folder) -> str:
    """The HTML of the report of an output folder (path or
    :class:`~trailersim.output.read.RunFolder`)."""
    f = folder if isinstance(folder, RunFolder) else read_folder(folder)
    return _study_page(f) if f.kind == "study" else _run_page(f)


def write_report(folder, out=None) -> Path:
    """Write the report of ``folder`` to ``out`` (default ``folder/report.html``), atomically.

    Returns
    -------
    Path
    """
    from trailersim._atomic import atomic_write_text

    out = Path(out) if out is not None else Path(folder) / REPORT_FILE
    return atomic_write_text(out, build_report(folder))
