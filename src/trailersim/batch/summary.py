"""The summary of a study's table: statistics per metric, and the terminal report."""

from __future__ import annotations

import math
from collections.abc import Iterable

from trailersim.batch.store import _HEAD, _STATUS, TIMING_COLUMNS
from trailersim.batch.study import DEFAULT_METRICS, Study

__all__ = ["summarize", "format_summary"]


#: Columns that are not metrics (besides the inputs).
_NOT_METRICS = {*_HEAD, *_STATUS, "compute_time_s", "duration_s", "transient_s"}


def _metric_columns(df, study: Study | None = None) -> list[str]:
    import pandas as pd

    inputs = set(study.axis_names) if study is not None else set()
    return [c for c in df.columns if c not in _NOT_METRICS and c not in inputs
            and c not in TIMING_COLUMNS and pd.api.types.is_numeric_dtype(df[c])
            and not (inputs == set() and c in _input_columns(df))]


def _input_columns(df) -> list[str]:
    cols = list(df.columns)
    try:
        return cols[cols.index("run_id") + 1: cols.index("status")]
    except ValueError:
        return []


def summarize(df, metrics: Iterable[str] | None = None):
    """Statistics of each metric over the runs that completed (status "ok").

    Returns
    -------
    pandas.DataFrame
        Indexed by metric: ``n``, ``mean``, ``std``, ``min``, ``p50``, ``p95``, ``max`` and
        ``worst_run`` (the run with the largest value: every metric here is an error, a size or
        a count, larger is worse).
    """
    import pandas as pd

    ok = df[df["status"] == "ok"] if "status" in df else df
    names = list(metrics) if metrics is not None else _metric_columns(df)
    rows = []
    for name in names:
        x = pd.to_numeric(ok[name], errors="coerce").dropna() if name in ok else pd.Series([],
                                                                                          float)
        n = len(x)
        rows.append({
            "metric": name,
            "n": n,
            "mean": x.mean() if n else math.nan,
            "std": x.std(ddof=1) if n > 1 else math.nan,
            "min": x.min() if n else math.nan,
            "p50": x.median() if n else math.nan,
            "p95": x.quantile(0.95) if n else math.nan,
            "max": x.max() if n else math.nan,
            "worst_run": int(ok.loc[x.idxmax(), "run"]) if n else -1,
        })
    columns = ["metric", "n", "mean", "std", "min", "p50", "p95", "max", "worst_run"]
    return pd.DataFrame(rows, columns=columns).set_index("metric")


def format_summary(df, study: Study | None = None, metrics: Iterable[str] | None = None) -> str:
    """The terminal summary: run counts by status, the failures, and per headline metric the
    mean, spread and worst case (with the worst run's inputs)."""
    metrics = list(metrics if metrics is not None else
                   (study.metrics if study is not None else DEFAULT_METRICS))
    metrics = [m for m in metrics if m in df.columns]
    counts = df["status"].value_counts()
    lines = [f"{len(df)} runs: " + ", ".join(f"{n} {s}" for s, n in counts.items())]
    failed = df[df["status"] != "ok"]
    for status, group in failed.groupby("status", sort=False):
        first = group.iloc[0]
        lines.append(f"  {status}: runs {_ranges(group['run'].tolist())}; e.g. run "
                     f"{first['run']}: {first['message']}")
    if not metrics or not (df["status"] == "ok").any():
        return "\n".join(lines)
    summary = summarize(df, metrics)
    inputs = _input_columns(df)
    width = max(len(m) for m in metrics)
    lines.append("")
    lines.append(f"{'metric':<{width}}  {'mean':>10}  {'std':>10}  {'min':>10}  {'max':>10}"
                 "  worst run")
    by_run = df.set_index("run")
    for m, s in summary.iterrows():
        worst = int(s["worst_run"])
        where = ", ".join(f"{c}={by_run.at[worst, c]}" for c in inputs) if worst >= 0 else ""
        lines.append(f"{m:<{width}}  {_fmt(s['mean'])}  {_fmt(s['std'])}  {_fmt(s['min'])}  "
                     f"{_fmt(s['max'])}  {worst} ({where})")
    return "\n".join(lines)


def _fmt(x) -> str:
    return f"{x:>10.4g}" if isinstance(x, (int, float)) and math.isfinite(x) else f"{'-':>10}"


def _ranges(runs: list[int]) -> str:
    runs = sorted(runs)
    parts, start = [], None
    for i, r in enumerate(runs):
        if start is None:
            start = r
        if i + 1 == len(runs) or runs[i + 1] != r + 1:
            parts.append(f"{start}" if start == r else f"{start}-{r}")
            start = None
    text = ", ".join(parts)
    return text if len(text) < 60 else text[:57] + "..."
