"""Figures of a run, of the paper's experiment (Figs. 5–12), of a study and of the robustness grid.

Every function takes an optional ``ax`` (or creates its own figure), returns the figure, and never
calls ``plt.show()``. matplotlib is imported inside the functions, so importing trailersim never
pulls it in.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "plot_trajectory",
    "plot_site",
    "plot_swept",
    "plot_errors",
    "plot_velocity_errors",
    "velocity_errors",
    "plot_hitch_angle",
    "plot_torques",
    "plot_result",
    "paper_figures",
    "run_figures",
    "plot_study",
    "plot_summary",
    "plot_comparison",
    "PAPER_FIGURES",
]

#: File names of the paper's figures, in order.
PAPER_FIGURES = {
    "fig05_trajectory_passive": "Fig. 5 — trajectory tracking, passive articulation",
    "fig06_trajectory_active": "Fig. 6 — trajectory tracking, active articulation",
    "fig07_tractor_position_errors": "Fig. 7 — posture tracking error (a): tractor point P",
    "fig08_trailer_position_errors": "Fig. 8 — posture tracking error (b): trailer point K",
    "fig09_heading_errors": "Fig. 9 — posture tracking error (c): headings",
    "fig10_velocity_errors": "Fig. 10 — velocity tracking error u_r − u",
    "fig11_hitch_angle": "Fig. 11 — hitch angle φ − θ and its reference, active articulation",
    "fig12_torques": "Fig. 12 — control torques, active articulation",
}

_ACTIVE = {"color": "tab:red", "lw": 1.2}
_PASSIVE = {"color": "tab:blue", "lw": 1.0, "ls": "--"}


def _plt():
    # matplotlib picks a non-interactive backend by itself on a machine without a display
    import matplotlib.pyplot as plt

    return plt


_THIN_FIELDS = ("t", "q", "u", "q_ref", "u_ref", "trailer", "trailer_ref", "qe", "tau", "tau_d")


def _thin(result, max_points: int = 8000):
    """A copy of ``result`` with every k-th sample, at most ``max_points`` per line (drawing
    80,000-point lines costs seconds and shows nothing more at figure resolution)."""
    import dataclasses

    k = max(1, int(np.ceil(result.t.size / max_points)))
    if k == 1:
        return result
    n = result.t.size
    changes = {f: getattr(result, f)[::k] for f in _THIN_FIELDS}
    changes["info"] = {name: (a[::k] if isinstance(a, np.ndarray) and a.ndim and a.shape[0] == n
                              else a) for name, a in result.info.items()}
    natural = result.natural_theta[::k] if _has_natural(result) else None
    refs = result._trailer_refs[::k] if result._trailer_refs is not None else None
    return dataclasses.replace(result, **changes, _natural=natural, _trailer_refs=refs)


def _has_natural(result) -> bool:
    """The run has a natural (dragged) trailer reference: one passive trailer (docs/model.md
    §10.5)."""
    return not result.model.steered_trailer and result.model.n_trailers == 1


def _cart_colors(n: int) -> list:
    """One colour per cart of a train, front to back (black for the single trailer)."""
    if n == 1:
        return ["k"]
    from matplotlib import colormaps

    return [colormaps["viridis"](x) for x in np.linspace(0.0, 0.8, n)]


def _hitch_labels(n: int, ref: bool = False) -> list[str]:
    """φ − θ for one trailer; φ − θ1, θ1 − θ2, … for a train (``ref``: with the r)."""
    r = "r" if ref else ""
    if n == 1:
        return [f"φ{r} − θ{r}"]
    heads = ["φ", *(f"θ{i}" for i in range(1, n + 1))]
    return [f"{a}{r} − {b}{r}" for a, b in zip(heads[:-1], heads[1:])]


def _new(ax, nrows=1, figsize=(7, 4.5), sharex=True):
    plt = _plt()
    if ax is not None:
        axes = np.atleast_1d(ax)
        return axes[0].figure, axes
    fig, axes = plt.subplots(nrows, 1, figsize=figsize, sharex=sharex, squeeze=False,
                             layout="constrained")
    return fig, axes[:, 0]


def _mark_disturbance(ax, result) -> None:
    d = result.scenario.disturbance
    start, end = getattr(d, "start", None), getattr(d, "end", None)
    if start is not None and end is not None and np.isfinite(end):
        ax.axvspan(start, end, color="0.9", zorder=0, lw=0, label="disturbance window")


#: Face colour, edge colour and hatch of each kind of site obstacle.
_SITE_STYLE = {"wall": ("0.35", "0.15", None), "rack": ("#d9b38c", "#8c5a2b", None),
               "keep_out": ("#f4c7c3", "#c0392b", "//")}


def plot_site(ax, site) -> None:
    """Draw the obstacles of ``site`` (:class:`~trailersim.geometry.site.Site`) on ``ax``, under
    everything else, one legend entry per kind."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    seen = set()
    for o in site.obstacles:
        face, edge, hatch = _SITE_STYLE.get(o.kind, ("0.8", "0.4", None))
        rings = [np.asarray(o.polygon + o.polygon[:1])] + [np.asarray(h + h[:1])
                                                            for h in o.holes]
        codes = np.concatenate([[MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 2)
                                + [MplPath.CLOSEPOLY] for r in rings])
        patch = PathPatch(MplPath(np.concatenate(rings), codes), facecolor=face, edgecolor=edge,
                          hatch=hatch, lw=0.8, zorder=0, alpha=0.9,
                          label=None if o.kind in seen else o.kind.replace("_", "-"))
        seen.add(o.kind)
        ax.add_patch(patch)
    bounds = site.bounds()
    if bounds is not None:
        ax.update_datalim([bounds[:2], bounds[2:]])


def plot_swept(ax, swept) -> None:
    """Draw a swept-path analysis (:class:`~trailersim.analysis.swept.SweptPath`) on ``ax``: the
    body envelope, the clearance envelope's outline, and a cross at every site conflict."""

    def rings(geom):
        for poly in getattr(geom, "geoms", [geom]):
            if poly.is_empty or poly.geom_type != "Polygon":
                continue
            yield np.asarray(poly.exterior.coords)
            for hole in poly.interiors:
                yield np.asarray(hole.coords)

    label = "swept envelope"
    for r in rings(swept.envelope):
        ax.fill(r[:, 0], r[:, 1], color="tab:orange", alpha=0.25, lw=0, zorder=1, label=label)
        label = None
    if swept.margin > 0:
        label = f"clearance envelope (+{swept.margin * 1000:.0f} mm)"
        for r in rings(swept.clearance_envelope):
            ax.plot(r[:, 0], r[:, 1], color="tab:orange", lw=0.6, ls="--", zorder=1, label=label)
            label = None
    if swept.clearance is not None and swept.clearance.conflicts:
        xy = np.array([(c.x, c.y) for c in swept.clearance.conflicts])
        ax.plot(xy[:, 0], xy[:, 1], "x", color="crimson", ms=8, mew=2, zorder=5,
                label=f"conflicts ({len(xy)})")


def plot_trajectory(result, ax=None, title: str | None = None, swept="auto"):
    """Paths of P and K against the reference path (Figs. 5, 6), over the scenario's site
    (:func:`plot_site`) and a swept-path analysis (:func:`plot_swept`): ``swept`` a
    :class:`~trailersim.analysis.swept.SweptPath`, None for none, or ``"auto"``: the run's own when
    the scenario has a site (its envelope and conflicts), none otherwise. A train draws every
    cart's K_i and, thin, its reference K_r,i (``result.trailer_ref_points()``)."""
    site = result.scenario.site
    if isinstance(swept, str) and swept == "auto":
        swept = result.swept_path() if site is not None and result.t.size > 1 else None
    result = _thin(result)
    fig, (ax,) = _new(ax, 1, figsize=(6.2, 6.2))
    if site is not None:
        plot_site(ax, site)
    if swept is not None:
        plot_swept(ax, swept)
    ax.plot(result.q_ref[:, 0], result.q_ref[:, 1], color="tab:blue", ls="-.", lw=1.2,
            label="reference path of P")
    ax.plot(result.q[:, 0], result.q[:, 1], color="tab:red", lw=1.2, label="tractor P")
    n = result.model.n_trailers
    if n == 1:
        ax.plot(result.trailer[:, 0], result.trailer[:, 1], color="k", ls=":", lw=1.4,
                label="trailer K")
        ax.plot(result.q[0, 0], result.q[0, 1], "o", color="tab:red", ms=5)
        ax.plot(result.trailer[0, 0], result.trailer[0, 1], "s", color="k", ms=5)
    else:
        K, K_ref = result.trailer_points(), result.trailer_ref_points()
        ax.plot(result.q[0, 0], result.q[0, 1], "o", color="tab:red", ms=5)
        for i, color in enumerate(_cart_colors(n)):
            ax.plot(K_ref[:, i, 0], K_ref[:, i, 1], color=color, ls="-", lw=0.6, alpha=0.6,
                    label="references K_r,i" if i == 0 else None)
            ax.plot(K[:, i, 0], K[:, i, 1], color=color, ls=":", lw=1.4,
                    label=f"cart {i + 1} K{i + 1}")
            ax.plot(K[0, i, 0], K[0, i, 1], "s", color=color, ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best" if site is not None else "upper right", fontsize=8)
    ax.set_title(title or f"Trajectory tracking, {result.vehicle} articulation")
    return fig


def _compare(results, keys, labels, ylabels, title, ax=None, signals=None):
    from trailersim.analysis.metrics import error_signals

    signals = error_signals if signals is None else signals
    results = [_thin(r) for r in results]
    per_run = [signals(r) for r in results]
    fig, axes = _new(ax, len(keys), figsize=(7.5, 2.3 * len(keys) + 0.6))
    for axi, key, label, ylab in zip(axes, keys, labels, ylabels):
        for res, sig in zip(results, per_run):
            if key not in sig:  # a run with fewer carts
                continue
            e = sig[key]
            style = _ACTIVE if res.model.steered_trailer else _PASSIVE
            axi.plot(res.t, e, label=f"{res.vehicle}: {label}", **style)
        _mark_disturbance(axi, results[0])
        axi.axhline(0.0, color="0.5", lw=0.6)
        axi.set_ylabel(ylab)
        axi.grid(True, alpha=0.3)
        axi.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title)
    return fig


def plot_errors(results, which: str = "tractor", ax=None):
    """Posture errors of one or more runs against time (Figs. 7–9).

    ``which``: "tractor" (x1 − xr, y1 − yr), "trailer" (x2 − x2r, y2 − y2r) or "heading"
    (φ − φr, θ − θr). World-frame errors, as in eq. 48; a train's trailer is its last cart
    (:func:`trailersim.analysis.metrics.error_signals`).
    """
    results = list(np.atleast_1d(results))
    spec = {
        "tractor": (("x1", "y1"), ("x1 − xr", "y1 − yr"), ("e_x1 [m]", "e_y1 [m]"),
                    "Posture tracking error (a): tractor point P"),
        "trailer": (("x2", "y2"), ("x2 − x2r", "y2 − y2r"), ("e_x2 [m]", "e_y2 [m]"),
                    "Posture tracking error (b): trailer point K"),
        "heading": (("phi", "theta"), ("φ − φr", "θ − θr"), ("e_φ [rad]", "e_θ [rad]"),
                    "Posture tracking error (c): headings"),
    }[which]
    return _compare(results, *spec, ax=ax)


def velocity_errors(result) -> dict[str, np.ndarray]:
    """The velocity errors ``u_r − u`` of a run: ``v``, ``w1`` and, for every cart i, the
    error of its yaw rate ``w{i+1}`` (θ̇_i, ``model.trailer_yaw_rates``: an input of an
    actively articulated cart, the dragged cart's rate of a passive one)."""
    from trailersim.analysis.metrics import error_signals

    e = error_signals(result)
    out = {"v": e["v"], "w1": e["w1"]}
    if result.model.n_trailers == 1:
        out["w2"] = e["w2"]
        return out
    yaw = result.model.trailer_yaw_rates(result.q, result.u)
    for i in range(yaw.shape[1]):
        out[f"w{i + 2}"] = result.u_ref[:, 2 + i] - yaw[:, i]
    return out


def plot_velocity_errors(results, ax=None):
    """Velocity errors ``u_r − u`` of one or more runs (Fig. 10): v, w1 and every cart's yaw
    rate (:func:`velocity_errors`)."""
    results = list(np.atleast_1d(results))
    n = max(r.model.n_trailers for r in results)
    keys = ("v", *(f"w{i}" for i in range(1, n + 2)))
    return _compare(
        results,
        keys,
        tuple(f"{k}r − {k}" for k in keys),
        ("e_v [m/s]", *(f"e_{k} [rad/s]" for k in keys[1:])),
        "Velocity tracking error (passive w2 = its trailer's yaw rate)" if n == 1 else
        "Velocity tracking error (w2 … = the carts' yaw rates θ̇1 …)",
        ax=ax, signals=velocity_errors,
    )


def plot_hitch_angle(result, ax=None):
    """Hitch angle φ − θ against the reference φr − θr (Fig. 11); a train's every hitch
    (φ − θ1, θ1 − θ2, …, ``result.hitch_angles()``) against its reference."""
    result = _thin(result)
    fig, (ax,) = _new(ax, 1)
    n = result.model.n_trailers
    hitch, qr = result.hitch_angles(), result.q_ref
    ref = qr[:, 2:2 + n] - qr[:, 3:3 + n]
    colors = [("tab:blue", "tab:red")] if n == 1 else [(c, c) for c in _cart_colors(n)]
    for i, (label, ref_label, (c_ref, c)) in enumerate(zip(
            _hitch_labels(n), _hitch_labels(n, ref=True), colors)):
        ax.plot(result.t, ref[:, i], color=c_ref, ls=":", lw=1.6,
                label=f"reference {ref_label}")
        ax.plot(result.t, hitch[:, i], color=c, lw=1.1, label=f"{result.vehicle}: {label}")
    if _has_natural(result):
        ax.plot(result.t, result.q_ref[:, 2] - result.natural_theta, color="tab:green", lw=1.0,
                ls="--", label="natural (dragged) reference")
    _mark_disturbance(ax, result)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("hitch angle [rad]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Hitch angle, {result.vehicle} articulation")
    return fig


def plot_torques(result, ax=None, clip_percentile: float | None = 99.5):
    """Control torques against time (Fig. 12).

    The first instants carry large transients (the initial error); the y-range is set to the
    ``clip_percentile`` of |τ| so that the rest stays readable (None: full range).
    """
    from matplotlib import colormaps

    result = _thin(result, max_points=20000)
    fig, (ax,) = _new(ax, 1)
    names = [n.replace("tau_", "τ") for n in result.model.torque_names][: result.tau.shape[1]]
    colors = ["tab:red", "tab:blue", "tab:green", *colormaps["tab10"].colors[3:]]
    for i, name in enumerate(names):
        ax.plot(result.t, result.tau[:, i], color=colors[i % len(colors)], lw=0.9, label=name)
    _mark_disturbance(ax, result)
    if clip_percentile is not None:
        lim = np.nanpercentile(np.abs(result.tau), clip_percentile) * 1.2
        if np.isfinite(lim) and lim > 0:
            ax.set_ylim(-lim, lim)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("torque [N m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Control torques, {result.vehicle} articulation")
    return fig


def plot_result(result, kind: str = "trajectory", ax=None):
    """One figure of one run: ``kind`` in trajectory, tractor, trailer, heading, velocities,
    hitch, torques."""
    kinds = {
        "trajectory": lambda: plot_trajectory(result, ax=ax),
        "tractor": lambda: plot_errors([result], "tractor", ax=ax),
        "trailer": lambda: plot_errors([result], "trailer", ax=ax),
        "heading": lambda: plot_errors([result], "heading", ax=ax),
        "errors": lambda: plot_errors([result], "tractor", ax=ax),
        "velocities": lambda: plot_velocity_errors([result], ax=ax),
        "hitch": lambda: plot_hitch_angle(result, ax=ax),
        "torques": lambda: plot_torques(result, ax=ax),
    }
    if kind not in kinds:
        raise ValueError(f"kind = {kind!r} is invalid: choose one of {sorted(kinds)}")
    return kinds[kind]()


def paper_figures(active, passive, out_dir, dpi: int = 130) -> list[Path]:
    """Write Figs. 5–12 of the paper as PNG files into ``out_dir``; returns the paths.

    Each file is written atomically.
    """
    out_dir = Path(out_dir)
    makers = {
        "fig05_trajectory_passive": lambda: plot_trajectory(
            passive, title=PAPER_FIGURES["fig05_trajectory_passive"]),
        "fig06_trajectory_active": lambda: plot_trajectory(
            active, title=PAPER_FIGURES["fig06_trajectory_active"]),
        "fig07_tractor_position_errors": lambda: plot_errors([active, passive], "tractor"),
        "fig08_trailer_position_errors": lambda: plot_errors([active, passive], "trailer"),
        "fig09_heading_errors": lambda: plot_errors([active, passive], "heading"),
        "fig10_velocity_errors": lambda: plot_velocity_errors([active, passive]),
        "fig11_hitch_angle": lambda: plot_hitch_angle(active),
        "fig12_torques": lambda: plot_torques(active),
    }
    paths = []
    for name, make in makers.items():
        fig = make()
        fig.axes[0].set_title(PAPER_FIGURES[name])
        paths.append(_save(fig, out_dir / f"{name}.png", dpi))
    return paths


def _save(fig, path, dpi: int) -> Path:
    import io

    from trailersim._atomic import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    _plt().close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def run_figures(result, out_dir, prefix: str = "run", dpi: int = 110) -> list[Path]:
    """Write the standard figures of one run (trajectory, posture and velocity errors, hitch
    angle, torques) as ``<prefix>_<kind>.png`` into ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    kinds = ("trajectory", "tractor", "trailer", "heading", "velocities", "hitch", "torques")
    return [_save(plot_result(result, kind), out_dir / f"{prefix}_{kind}.png", dpi)
            for kind in kinds]


# ------------------------------------------------------------------------------------------------
# studies


def plot_study(df, study=None, metrics: Iterable[str] | None = None, out=None,
               dpi: int = 110, *, inputs: Iterable[str] | None = None):
    """Figures of a study: each headline metric against each numeric swept parameter (one line
    per value of a second axis, when there is one), and histograms over the seeds (an axis on
    ``seed``, or a random study).

    Only runs with status "ok" are drawn. matplotlib is imported here, not with the module.

    Parameters
    ----------
    df : pandas.DataFrame
        The study's table (:func:`trailersim.batch.run_study`).
    study : trailersim.batch.Study, optional
        Gives the defaults of ``metrics`` and ``inputs``, the title and whether the runs are
        random draws (only its ``name``, ``mode``, ``metrics`` and ``axis_names`` are read).
    metrics : iterable of str, optional
        The headline metrics drawn (at most six); default the study's.
    inputs : iterable of str, optional
        The table's input columns (the swept parameters); default the study's axis names.

    Returns
    -------
    list
        The figures; with ``out``, the PNG paths written (atomically) instead.
    """
    import pandas as pd

    from trailersim.errors import SettingsError

    if study is None and metrics is None:
        raise SettingsError("plot_study: give the study or the metrics to draw")
    plt = _plt()
    metrics = [m for m in (metrics if metrics is not None else study.metrics)
               if m in df.columns][:6]
    ok = df[df["status"] == "ok"]
    inputs = [c for c in (inputs if inputs is not None else
                          study.axis_names if study is not None else ()) if c in df.columns]
    title = study.name if study is not None else "study"
    figures: list[tuple[str, Any]] = []
    if not metrics or ok.empty:
        return []
    numeric = [c for c in inputs if pd.api.types.is_numeric_dtype(df[c])
               and df[c].nunique() > 1]
    seed_axes = [c for c in numeric if c.split(".")[-1] == "seed"]
    random_study = study is not None and study.mode == "random"
    ncols = min(3, len(metrics))
    nrows = math.ceil(len(metrics) / ncols)

    def grid():
        fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows),
                                 squeeze=False, layout="constrained")
        for ax in axes.ravel()[len(metrics):]:
            ax.set_visible(False)
        return fig, axes.ravel()

    if seed_axes or random_study or not numeric:
        fig, axes = grid()
        for ax, m in zip(axes, metrics):
            x = pd.to_numeric(ok[m], errors="coerce").dropna()
            ax.hist(x, bins=min(30, max(5, int(math.sqrt(len(x))) + 1)), color="tab:blue",
                    alpha=0.8)
            ax.axvline(x.mean(), color="k", lw=1, label=f"mean {x.mean():.4g}")
            ax.set_xlabel(m)
            ax.set_ylabel("runs")
            ax.legend(fontsize=8)
        fig.suptitle(f"{title}: distribution over {len(ok)} runs"
                     + (f" ({', '.join(seed_axes)})" if seed_axes else ""))
        figures.append(("hist", fig))
    for axis in (c for c in numeric if c not in seed_axes):
        others = [c for c in inputs if c != axis and c not in seed_axes and df[c].nunique() > 1]
        group = others[0] if others and df[others[0]].nunique() <= 8 else None
        fig, axes = grid()
        for ax, m in zip(axes, metrics):
            if group is None:
                if random_study or len(others) > 0 or seed_axes:
                    ax.plot(ok[axis], ok[m], ".", color="tab:blue", alpha=0.6)
                mean = ok.groupby(axis)[m].mean()
                if not random_study:
                    ax.plot(mean.index, mean.values, "o-", color="tab:red", lw=1.2)
            else:
                for value, g in ok.groupby(group, sort=True):
                    g = g.groupby(axis)[m].mean()
                    ax.plot(g.index, g.values, "o-", lw=1.2, label=f"{group} = {value}")
                ax.legend(fontsize=8)
            lo, hi = ok[axis].min(), ok[axis].max()
            if lo > 0 and hi / lo >= 50:  # values over decades (weights, gains)
                ax.set_xscale("log")
            ax.set_xlabel(axis)
            ax.set_ylabel(m)
            ax.grid(alpha=0.3)
        fig.suptitle(f"{title}: metrics against {axis}")
        figures.append((f"vs_{axis}", fig))
    if out is None:
        return [f for _, f in figures]
    out = Path(out)
    return [_save(fig, out / f"plot_{_safe(name)}.png", dpi) for name, fig in figures]


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in name)


def plot_summary(rows: list[dict], *, converged_K_m: float, final_window_s: float):
    """One figure: final-window RMS trailer error per case and path (log scale), converged or not.

    ``rows`` are the robustness grid's (:func:`trailersim.experiments.robustness.run_robustness`);
    ``converged_K_m`` is the convergence bound drawn, ``final_window_s`` the window the RMS is taken
    over (the grid's criteria, given by the caller).
    """
    plt = _plt()

    paths = sorted({r["path"] for r in rows}, key=[r["path"] for r in rows].index)
    cases = [r["case"] for r in rows if r["path"] == paths[0]]
    fig, ax = plt.subplots(figsize=(10, 0.28 * len(cases) + 1.5), layout="constrained")
    y = np.arange(len(cases))
    hgt = 0.8 / len(paths)
    for i, p in enumerate(paths):
        sub = {r["case"]: r for r in rows if r["path"] == p}
        vals = [sub[c].get("final_rms_K_m", np.nan) if sub[c].get("status") == "ok" else np.nan
                for c in cases]
        colors = ["tab:green" if sub[c].get("converged") else "tab:red" for c in cases]
        shade = 0.55 + 0.4 * i / max(len(paths) - 1, 1)
        ax.barh(y + i * hgt, vals, height=hgt, color=colors, alpha=shade, edgecolor="k", lw=0.3,
                label=p)
        for yy, c in zip(y, cases):
            if sub[c].get("status") != "ok":
                ax.text(converged_K_m * 0.02, yy + i * hgt, f"{p}: {sub[c]['status']}",
                        va="center", fontsize=7, color="tab:red")
    ax.axvline(converged_K_m, color="k", ls="--", lw=0.8, label="convergence bound (K)")
    ax.set_xscale("log")
    ax.set_yticks(y + hgt * (len(paths) - 1) / 2, cases, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(f"trailer point K: RMS distance from its reference over the last "
                  f"{final_window_s:g} s [m]  (green: converged, red: not)")
    ax.set_title("Robustness grid, active articulation (lighter to darker: "
                 + ", ".join(paths) + ")")
    ax.grid(True, axis="x", alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=8)
    return fig


def plot_comparison(rows: list[dict], results: list | None = None):
    """``trailersim compare``: the distances of P and K from their references against time, one
    line per controller (log scale), and the indices ef, er, em side by side."""
    plt = _plt()
    fig = plt.figure(figsize=(11, 6.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.6, 1.0))
    axP, axK = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0])
    axB = fig.add_subplot(grid[:, 1])
    names = [r["controller"] for r in rows]
    for name, res in zip(names, results or []):
        res = _thin(res)
        eP = np.hypot(*(res.q[:, :2] - res.q_ref[:, :2]).T)
        eK = np.hypot(*(res.trailer - res.trailer_ref).T)
        axP.semilogy(res.t, np.maximum(eP, 1e-6), lw=1.0, label=name)
        axK.semilogy(res.t, np.maximum(eK, 1e-6), lw=1.0, label=name)
    for ax, lab in ((axP, "|P − Pr| [m]"), (axK, "|K − Kr| [m]")):
        ax.set_ylabel(lab)
        ax.grid(True, which="both", alpha=0.3)
        if results:
            ax.legend(fontsize=8, loc="upper right")
            _mark_disturbance(ax, results[0])
    axK.set_xlabel("t [s]")
    axP.set_title("Distance from the reference")
    keys = ("ef", "er", "em")
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(keys))
    for i, r in enumerate(rows):
        vals = [float(r.get(k, math.nan)) for k in keys]
        axB.bar(x + (i - (len(rows) - 1) / 2) * width, vals, width, label=r["controller"])
    axB.set_xticks(x, ["ef (IAE)", "er (IAE)", "em (IAE)"])
    axB.set_title("Error indices (eqs. 48-49), lower is better")
    axB.grid(True, axis="y", alpha=0.3)
    axB.legend(fontsize=8)
    fig.tight_layout()
    return fig
