"""Studies: many runs of one scenario with some fields swept — a grid, a random sample, seeds.

- :mod:`trailersim.batch.study`: the data model (:class:`Axis`, :class:`Study`,
  :class:`RunSpec`, :func:`expand`);
- :mod:`trailersim.batch.engines`: one run (:func:`run_one`) and the serial, processes and Dask
  engines;
- :mod:`trailersim.batch.store`: the output folder (the ``runs.jsonl`` resume store, the tables);
- :mod:`trailersim.batch.summary`: statistics and the terminal summary;
- :mod:`trailersim.batch.study_file`: study files (TOML) → :class:`Study` (:func:`load_study`);
- :mod:`trailersim.batch.runner`: :func:`run_study` and :func:`benchmark_study`.

The plots are :func:`trailersim.plotting.plot_study`.
"""

from __future__ import annotations

from trailersim.batch.engines import CONNECT_TIMEOUT_S, ENGINES, check_scheduler, run_one
from trailersim.batch.runner import MAX_WORKERS, benchmark_study, run_study
from trailersim.batch.store import LOCK_FILE, RUNS_FILE, TIMING_COLUMNS, read_rows
from trailersim.batch.study import (
    DEFAULT_METRICS,
    MAX_INTEGER,
    MAX_RUNS,
    METRIC_NAMES,
    Axis,
    RunSpec,
    Study,
    expand,
)
from trailersim.batch.study_file import load_study, study_from_dict
from trailersim.batch.summary import format_summary, summarize
from trailersim.errors import StudyError

__all__ = [
    "Axis",
    "Study",
    "RunSpec",
    "expand",
    "load_study",
    "study_from_dict",
    "run_one",
    "run_study",
    "benchmark_study",
    "read_rows",
    "summarize",
    "format_summary",
    "StudyError",
    "DEFAULT_METRICS",
    "TIMING_COLUMNS",
    "RUNS_FILE",
    "LOCK_FILE",
    "ENGINES",
    "MAX_RUNS",
    "MAX_INTEGER",
    "MAX_WORKERS",
    "METRIC_NAMES",
    "CONNECT_TIMEOUT_S",
    "check_scheduler",
]
