"""``trailersim run`` (one scenario file) and ``trailersim sweep`` (a study file).

Registered on the ``trailersim`` group by :mod:`trailersim.cli`. Bad input is reported in one line
per problem, ``trailersim: error: <file>: <key>: ...``, without a traceback, with exit status 2.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import time
import warnings
from pathlib import Path

import click

from trailersim.cli.types import SafePath
from trailersim.errors import PathError, TrailersimError, TrailersimWarning
from trailersim.output.read import get_dotted

__all__ = ["run", "sweep"]


def _fail(message: str, status: int = 2) -> None:
    for line in str(message).splitlines() or [""]:
        click.echo(f"trailersim: error: {line}", err=True)
    sys.exit(status)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that a study stops as after Ctrl-C: the workers
    end, the finished rows stay recorded."""


@contextlib.contextmanager
def interruptible_and_quiet():
    """Warnings as one line each (``trailersim: warning: ...``), and SIGTERM as
    :class:`Terminated` (by default it would kill this process alone, leaving its workers)."""

    def show(message, category, filename, lineno, file=None, line=None):
        click.echo(f"trailersim: warning: {message}", err=True)

    def on_sigterm(signum, frame):
        raise Terminated

    with warnings.catch_warnings():
        warnings.simplefilter("default", TrailersimWarning)
        warnings.showwarning = show
        try:
            previous = signal.signal(signal.SIGTERM, on_sigterm)
        except ValueError:  # not the main thread (a test runner's): leave SIGTERM as it is
            previous = None
        try:
            yield
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)


class _LazyBar:
    """A progress bar on stderr for a run that lasts longer than 2 s of wall time (a quick run
    prints nothing)."""

    def __init__(self, duration: float) -> None:
        self.duration, self.start, self.bar, self.done = duration, time.perf_counter(), None, 0

    def __enter__(self):
        return self

    def __call__(self, t: float, total: float) -> None:
        if self.bar is None:
            if time.perf_counter() - self.start < 2.0:
                return
            self.bar = click.progressbar(length=1000, label="simulating", file=sys.stderr)
            self.bar.__enter__()
        pos = int(1000 * min(t / total, 1.0)) if total > 0 else 1000
        self.bar.update(pos - self.done)
        self.done = pos

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)


#: Metrics printed by ``trailersim run``: (key in metrics(), label).
_RUN_METRICS = (
    ("iae.ef", "tractor index ef = ∫(100|ex1| + 100|ey1| + 10|eφ|) (eq. 48)"),
    ("iae.er", "trailer index er = ∫(100|ex2| + 100|ey2| + 10|eθ|) (eq. 48)"),
    ("iae.em", "velocity index em = ∫100(|ev| + |ew1| + |ew2|) (eq. 49)"),
    ("final_window_rms.x1", "final-window RMS ex1 [m]"),
    ("final_window_rms.y1", "final-window RMS ey1 [m]"),
    ("final_window_rms.x2", "final-window RMS ex2 [m]"),
    ("final_window_rms.y2", "final-window RMS ey2 [m]"),
    ("max_trailer_offset_m", "largest trailer offset from the path after the transient [m]"),
    ("swept_path_width_m", "swept-path width after the transient [m]"),
    ("qp.failures", "QP failures"),
    ("swept.body_max_width_m", "largest width of the bodies' swept envelope [m]"),
    ("site.min_clearance_m", "smallest clearance from the site [m]"),
    ("site.conflict_count", "site conflicts (closer than the margin, docs/swept_path.md)"),
)


@click.command()
@click.argument("scenario_path", metavar="SCENARIO.toml",
                type=SafePath(path_type=Path, dir_okay=False))
@click.option("--out", "out", type=SafePath(path_type=Path), default=None,
              help="Folder for metrics.json, the CSV time series, the figures and the scenario "
                   "as run (default: results/<file name>).")
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Simulated time [s], overriding the file's.")
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("--animate", "animation", is_flag=True,
              help="Also write animation.mp4 and animation.gif.")
@click.option("--force", is_flag=True, help="Overwrite a different run in --out.")
def run(scenario_path: Path, out: Path | None, duration: float | None, no_figures: bool,
        animation: bool, force: bool) -> None:
    """Run the scenario of a TOML file (format: docs/scenarios.md) and write its outputs."""
    from trailersim.cli.common import with_duration
    from trailersim.files import dump_scenario, load_scenario, scenario_id
    from trailersim.output.write import check_out_dir, run_record, write_run
    from trailersim.sim import simulate

    out = out if out is not None else Path("results") / scenario_path.stem
    try:
        scenario = with_duration(load_scenario(scenario_path), duration)
        run_id = run_record("run", scenario=str(scenario_path),
                            scenario_id=scenario_id(scenario))
        check_out_dir(out, run_id, force)
    except TrailersimError as exc:
        _fail(str(exc))
    t0 = time.perf_counter()
    try:
        with interruptible_and_quiet(), _LazyBar(scenario.duration) as bar:
            result = simulate(scenario, progress=bar)  # warnings (past the route's end): 1 line
    except PathError as exc:  # the reference planner refuses the path
        _fail(f"{scenario_path}: path: {exc}")
    except TrailersimError as exc:
        _fail(f"{scenario_path}: {exc}")
    compute = time.perf_counter() - t0
    metrics = result.metrics()
    metrics["run"] = run_id
    metrics["compute_time_s"] = {"simulation": result.compute_time, "total": compute}
    name = scenario.vehicle_name
    click.echo(f"{scenario_path}: {name} vehicle, planner {scenario.planner!r}, "
               f"{scenario.duration:g} s; path: {scenario.path.describe()}")
    for key, label in _RUN_METRICS:
        value = get_dotted(metrics, key)
        if value is not None:
            click.echo(f"  {label:<66} {value:10.4g}")
    try:
        dump_scenario(scenario, out / "scenario.toml")  # before metrics.json (it marks the end)
        paths = write_run(out, {name: result}, metrics,
                          figures=None if no_figures else "generic", animation=animation)
    except OSError as exc:  # the disk filled, the folder was removed meanwhile ...
        _fail(f"--out {out}: writing the results failed ({exc}); choose another folder")
    for note in metrics.get("notes", []):  # e.g. a run shorter than the transient
        click.echo(f"  note: {note}")
    reached = float(result.t[-1]) if result.t.size else 0.0
    ended = "" if result.status == "ok" else f" (ended {result.status} at {reached:g} s)"
    click.echo(f"\nsimulated {reached:g} of {scenario.duration:g} s{ended} in {compute:.1f} s; "
               f"wrote {len(paths) + 1} files to {out}/")
    if result.status == "interrupted":  # the Ctrl-C convention: one line, exit 130
        click.echo(f"trailersim: interrupted; the completed part of the run is kept in {out}/",
                   err=True)
        sys.exit(130)
    if not result.ok:
        click.echo(f"trailersim: warning: the run ended early: {result.status}: "
                   f"{result.message} (partial results kept)", err=True)
        sys.exit(1)


@click.command()
@click.argument("study_file", metavar="STUDY.toml", type=SafePath(path_type=Path,
                                                                      dir_okay=False))
@click.option("--out", "out", type=SafePath(path_type=Path), default=None,
              help="Folder for runs.jsonl, results.parquet/.csv, summary.csv and the plots "
                   "(default: results/<file name>).")
@click.option("--scheduler", default=None, metavar="ADDRESS|local",
              help="Run on a Dask cluster: the scheduler's address (tcp://host:8786), or "
                   "'local' for a LocalCluster on this machine. Default: local processes.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes (default: all cores); ignored for an existing cluster.")
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Simulated time of every run [s], overriding the base scenario's.")
@click.option("--no-resume", is_flag=True,
              help="Recompute every run, ignoring the finished ones recorded in --out.")
@click.option("--no-plots", is_flag=True, help="Skip the plots.")
@click.option("--force", is_flag=True,
              help="Replace the tables of a different study in --out.")
def sweep(study_file: Path, out: Path | None, scheduler: str | None, workers: int | None,
          duration: float | None, no_resume: bool, no_plots: bool, force: bool) -> None:
    """Run a study: a grid or random sample over scenario fields (format: docs/scenarios.md).

    One row per run goes to results.parquet and results.csv; an interrupted study resumes
    where it stopped when the same command is run again.
    """
    from trailersim.batch import format_summary, load_study, run_study

    out = out if out is not None else Path("results") / study_file.stem
    with interruptible_and_quiet():
        try:
            study = load_study(study_file)
            if duration is not None:
                study = study.with_base({"duration": duration})
            from trailersim.batch.engines import check_scheduler
            from trailersim.batch.store import check_study_folder
            from trailersim.output.write import forget_digests, prepare_out_dir, record_digests

            check_scheduler(scheduler)  # before the output folder is made
            check_study_folder(out, study, force)  # (before the line that says it runs)
            prepare_out_dir(out)
        except TrailersimError as exc:
            _fail(str(exc))
        engine = "dask" if scheduler else "processes"
        where = (f"Dask scheduler {scheduler}" if scheduler and scheduler != "local" else
                 "a Dask LocalCluster" if scheduler else "local processes")
        click.echo(f"{study_file}: {study.mode} over {', '.join(study.axis_names)}; running on "
                   f"{where}", err=True)
        try:
            with contextlib.suppress(OSError):  # (the files change: their digests go first)
                forget_digests(out)
            df = run_study(study, engine=engine, scheduler=scheduler, out=out,
                           resume=not no_resume, progress=True, workers=workers, force=force,
                           plots=not no_plots)
            with contextlib.suppress(OSError):  # what the report reads back, checked there
                record_digests(out, ["study.toml", "runs.jsonl", *df.attrs.get("written", [])])
        except TrailersimError as exc:  # OutputExistsError included
            _fail(str(exc))
        except KeyboardInterrupt as exc:
            what = "terminated" if isinstance(exc, Terminated) else "interrupted"
            if no_resume:
                click.echo(f"\ntrailersim: {what}; {out}/runs.jsonl is unchanged (--no-resume "
                           "replaces it only when every run has finished)", err=True)
            else:
                click.echo(f"\ntrailersim: {what}; the finished runs are in {out}/runs.jsonl: "
                           "run the same command again to resume", err=True)
            sys.exit(143 if isinstance(exc, Terminated) else 130)
    timing = df.attrs.get("timing", {})
    click.echo(format_summary(df, study))
    rate = timing.get("runs_per_s")
    click.echo(
        f"\n{timing.get('computed', 0)} runs computed"
        + (f" ({rate:.2f} runs/s)" if rate else "")
        + f", {timing.get('reused', 0)} reused from an earlier run; wrote results.parquet, "
          f"results.csv, summary.csv to {out}/")
