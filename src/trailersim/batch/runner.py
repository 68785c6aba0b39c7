"""Running a study: expand it, skip the finished runs, run the rest on an engine, write the tables.

Every engine gives the same table: the rows are sorted by run index. Only the wall-time columns
(:data:`~trailersim.batch.store.TIMING_COLUMNS`) differ.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from pathlib import Path as FsPath

from trailersim.batch import engines as _engines
from trailersim.batch.store import RUNS_FILE, _prepare_out, _Recorder, _table, _write_tables
from trailersim.batch.study import RunSpec, Study, expand, with_controller
from trailersim.batch.summary import summarize
from trailersim.errors import SettingsError, TrailersimWarning

__all__ = ["run_study", "benchmark_study", "MAX_WORKERS"]

#: Most worker processes of one study (``--workers``); more than the cores only costs memory.
MAX_WORKERS = 256


def run_study(study: Study, engine: str | None = None, scheduler=None, out=None,
              resume: bool = True, progress: bool = True, workers: int | None = None,
              force: bool = False, plots: bool = True, controller=None):
    """Run every run of ``study`` and return the table.

    Parameters
    ----------
    study : Study
        From :func:`load_study` (or built in Python).
    engine : {"processes", "dask", "serial"}, optional
        Default "dask" when ``scheduler`` is given, else "processes".
    scheduler : str, distributed.Client or None
        Dask only: ``"tcp://host:8786"`` (an existing scheduler), ``"local"`` or None (a
        LocalCluster of ``workers`` processes on this machine), or a Client.
    out : path, optional
        Folder for ``runs.jsonl`` (each finished row, at once), ``results.parquet``,
        ``results.csv``, ``summary.csv``, ``study.toml`` and the plots.
    resume : bool
        Reuse the finished rows found in ``out/runs.jsonl`` (same run id = same inputs). Without
        it every run is computed again, and the new rows replace the old ones only when every
        run has finished.
    progress : bool
        A progress bar on stderr.
    workers : int, optional
        Worker processes, 1 to :data:`MAX_WORKERS` (default: all cores), at most one per run to
        compute (a :class:`~trailersim.errors.TrailersimWarning` above the cores); ignored for an
        existing Dask cluster.
    force : bool
        Replace the tables of a different study in ``out``.
    plots : bool
        Write the plots into ``out``.
    controller : object, optional
        The controller of every run (any controller of the protocol, see
        :func:`trailersim.simulate`); default: the paper's. For the process and Dask engines it
        must be picklable (a class defined at module level). The table gets a ``controller``
        column and the run ids differ from the default controller's.

    Returns
    -------
    pandas.DataFrame
        One row per run, sorted by ``run``: ``run``, ``run_id``, the inputs, ``status``,
        ``message``, every metric, ``compute_time_s``. ``df.attrs["timing"]`` holds the engine,
        the workers, the runs computed and reused, the wall time and runs per second.

    Raises
    ------
    SettingsError
        An unknown engine, ``workers`` out of range, a study of more than ``MAX_RUNS`` runs.
    StudyError
        When the engine cannot start (a malformed scheduler address, nothing listening there,
        trailersim missing on the workers), or another study holds the lock of ``out``; raised
        before any run. A run that fails is a row, never an exception.
    KeyboardInterrupt
        Interrupted: the rows finished so far are in ``out/runs.jsonl``; rerun to resume.
    """
    if engine is None:
        engine = "dask" if scheduler is not None else "processes"
    if engine not in _engines.ENGINES:
        raise SettingsError(f"engine = {engine!r} is invalid: choose one of {_engines.ENGINES}")
    if scheduler is not None and engine != "dask":
        raise SettingsError(f"scheduler = {scheduler!r} needs engine = 'dask' (got {engine!r})")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= MAX_WORKERS):
        raise SettingsError(f"workers = {workers!r} is invalid: must be an integer from 1 to "
                            f"{MAX_WORKERS} (MAX_WORKERS); one process per core is the fastest")
    cores = os.cpu_count() or 1
    if workers is not None and workers > cores and not _existing_cluster(engine, scheduler):
        warnings.warn(f"workers = {workers} is more than the {cores} cores of this machine: the "
                      "runs will not go faster, and each worker takes memory",
                      TrailersimWarning, stacklevel=2)
    workers = workers or cores
    if engine == "dask":
        _engines.check_scheduler(scheduler)  # a malformed or dead address fails here, at once
    out = FsPath(out) if out is not None else None
    pool = None
    if engine == "processes" and (out is None or not resume or not (out / RUNS_FILE).is_file()):
        # every run will be computed: the workers start while the study is expanded
        pool = _engines.StartedPool(max(1, min(workers, study.run_count)))
    try:
        return _expand_and_run(study, engine, scheduler, out, resume, progress, workers, force,
                               plots, controller, pool)
    finally:
        if pool is not None:
            pool.close()


def _expand_and_run(study, engine, scheduler, out, resume, progress, workers, force, plots,
                    controller, pool):
    specs = expand(study)
    if controller is not None:
        if engine != "serial":
            from multiprocessing.reduction import ForkingPickler  # what the pool sends with

            try:
                ForkingPickler.dumps(controller)
            except Exception as exc:
                raise SettingsError(
                    f"controller {type(controller).__name__} cannot be sent to the {engine} "
                    f"engine's workers ({type(exc).__name__}: {exc}): define its class at module "
                    "level, or use engine='serial'") from None
        specs = with_controller(specs, controller)
    unique: dict[str, RunSpec] = {}
    for s in specs:
        unique.setdefault(s.run_id, s)
    rows, lock = _prepare_out(out, study, resume, force) if out is not None else ({}, None)
    try:
        return _run(study, engine, scheduler, out, resume, progress, workers, plots, specs,
                    unique, rows, pool)
    finally:
        if lock is not None:
            lock.release()


def _existing_cluster(engine: str, scheduler) -> bool:
    return engine == "dask" and scheduler is not None and scheduler != "local"


def _run(study, engine, scheduler, out, resume, progress, workers, plots, specs, unique, rows,
         pool=None):
    """The runs not in ``rows``, on the engine; then the table and the files."""
    # in the order of their reference plans, so that each worker plans a path once however the
    # axes are ordered (the table is sorted by run index whatever the order of computation)
    todo = sorted((s for rid, s in unique.items() if rid not in rows), key=_plan_order)
    reused = len(unique) - len(todo)
    workers = max(1, min(workers, len(todo)))  # no idle processes
    t0 = time.perf_counter()
    computed = 0
    if todo:
        runner = {"serial": _engines.run_serial,
                  "processes": lambda t, w: _engines.run_processes(t, w, pool=pool),
                  "dask": lambda t, w: _engines.run_dask(t, w, scheduler)}[engine]
        bar = _progress(len(unique), reused, progress, study.name)
        gen = runner(todo, workers)
        try:
            with _Recorder(out, fresh=not resume) as rec:
                for row in gen:
                    if row.get("status") == "interrupted":
                        # Ctrl-C reached a simulation (in this process, or a worker): stop the
                        # study; the run is not finished, a resume reruns it
                        raise KeyboardInterrupt
                    row = json.loads(json.dumps(row, allow_nan=True))  # as read back on resume
                    rows[row["run_id"]] = row
                    rec.write(row, unique[row["run_id"]].inputs)
                    computed += 1
                    if bar is not None:
                        bar.update(1)
                rec.commit()  # every run finished: without resume, the new rows replace the old
        finally:
            gen.close()
            if bar is not None:
                bar.close()
    wall = time.perf_counter() - t0
    df = _table(specs, rows)
    df.attrs["timing"] = {
        "engine": engine,
        "workers": workers if not (engine == "dask" and isinstance(scheduler, str)
                                   and scheduler != "local") else None,
        "runs": len(specs),
        "computed": computed,
        "reused": reused,
        "wall_s": wall,
        "runs_per_s": computed / wall if computed and wall > 0 else None,
    }
    if out is not None:
        summary = summarize(df)
        written = _write_tables(out, df, summary)
        if plots and (df["status"] == "ok").any():
            from trailersim.plotting import plot_study

            written += plot_study(df, study, out=out)
        df.attrs["written"] = [p.name for p in written]  # (besides study.toml, runs.jsonl)
    return df


#: The scenario keys a run's reference plan depends on (trailersim.sim.setup.reference_grid keys
#: its cache on them): the order of computation groups the runs that share a plan.
_PLAN_KEYS = ("vehicle", "params", "path", "planner", "duration", "plant_step")


def _plan_order(spec: RunSpec) -> str:
    """A sort key that puts the runs sharing a reference plan next to each other (an ordering
    only: a run's numbers never depend on it)."""
    sc = spec.scenario if isinstance(spec.scenario, dict) else {}
    mpc = sc.get("mpc") if isinstance(sc.get("mpc"), dict) else {}
    plan = {k: sc.get(k) for k in _PLAN_KEYS}
    plan["mpc"] = {k: mpc.get(k) for k in ("Np", "T", "hitch_angle_limit")}
    return json.dumps(plan, sort_keys=True, default=str)


def _progress(total: int, done: int, enabled: bool, name: str):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, initial=done, desc=name, unit="run", dynamic_ncols=True,
                smoothing=0.1)


def benchmark_study(study: Study, engine: str | None = None, **kwargs) -> dict:
    """Run ``study`` without output or progress bar and return its timing: ``{"engine",
    "workers", "runs", "computed", "reused", "wall_s", "runs_per_s"}`` (wall time from the first
    submission to the last row, the engine's start-up included)."""
    t0 = time.perf_counter()
    df = run_study(study, engine=engine, progress=False, **kwargs)
    timing = dict(df.attrs["timing"])
    timing["total_s"] = time.perf_counter() - t0
    timing["ok"] = int((df["status"] == "ok").sum())
    return timing
