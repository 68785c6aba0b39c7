"""Engines: one run (:func:`run_one`), and the three ways of running many.

- ``"processes"`` (default): a :class:`concurrent.futures.ProcessPoolExecutor` (spawn), one worker
  per core (:func:`run_processes`);
- ``"dask"``: a Dask distributed cluster — ``scheduler="tcp://host:8786"`` (an existing one),
  ``"local"`` or None (a :class:`distributed.LocalCluster` on this machine), or a ``Client``
  (:func:`run_dask`);
- ``"serial"``: in this process, one after the other (debugging; :func:`run_serial`).

Each engine is a generator of rows, in completion order; each run is a pure function of its spec
(the scenario's seed drives every random draw), so every engine gives the same rows.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from typing import Any

from trailersim.batch.study import RunSpec, _jsonable
from trailersim.errors import PathError, StudyError, TrailersimError
from trailersim.files.scenario import scenario_from_dict

__all__ = ["run_one", "run_serial", "run_processes", "run_dask", "ENGINES"]

ENGINES = ("processes", "dask", "serial")


def _flatten(d: Mapping, prefix: str = "") -> Iterator[tuple[str, Any]]:
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            yield from _flatten(v, key + ".")
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                yield f"{key}.{i}", x
        else:
            yield key, v


def _row(spec: RunSpec, status: str, message: str, metrics: Mapping | None, t0: float) -> dict:
    row: dict[str, Any] = {"run": spec.index, "run_id": spec.run_id, **spec.inputs,
                           "status": status, "message": message}
    if metrics:
        for k, v in _flatten(metrics):
            if k != "status":
                row[k] = v
    row["compute_time_s"] = time.perf_counter() - t0
    return _jsonable(row)


def run_one(spec: RunSpec) -> dict:
    """Run one spec; never raises on a bad scenario or a failed simulation.

    Returns
    -------
    dict
        One table row: ``run``, ``run_id``, the inputs, ``status`` (simulate's — "ok",
        "diverged", "nan", "solver_failed", "interrupted" — or "invalid" for a scenario that cannot
        be built, "refused" for a path the reference planner refuses, "error" for anything else),
        ``message``, every metric flattened (``iae.er``, ``qp.failures``, ``peak_torque_Nm.2``),
        and ``compute_time_s`` (wall time of the whole run).
    """
    from trailersim.simulation import simulate

    t0 = time.perf_counter()
    try:
        scenario = scenario_from_dict(spec.scenario, source=f"run {spec.index}")
    except TrailersimError as exc:
        return _row(spec, "invalid", str(exc).replace("\n", "; "), None, t0)
    try:
        result = simulate(scenario)
    except PathError as exc:
        return _row(spec, "refused", str(exc), None, t0)
    except Exception as exc:  # a failed run is a row, whatever failed
        return _row(spec, "error", f"{type(exc).__name__}: {exc}", None, t0)
    try:
        metrics = result.metrics(**spec.metric_options)
    except Exception as exc:
        return _row(spec, result.status if not result.ok else "error",
                    f"{result.message}; the metrics failed: {type(exc).__name__}: {exc}", None, t0)
    return _row(spec, result.status, result.message, metrics, t0)


def _failed(spec: RunSpec, status: str, message: str) -> dict:
    return _row(spec, status, message, None, time.perf_counter())


# ------------------------------------------------------------------------------------------------
# engines


def run_serial(todo: list, workers=None, func=None) -> Iterator:
    """Run ``func`` (default :func:`run_one`) on each item in this process, in order."""
    func = func or run_one
    for spec in todo:
        yield func(spec)


def _ignore_sigint() -> None:  # pragma: no cover - runs in the worker processes
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_processes(todo: list, workers: int, func=None, failed=None) -> Iterator:
    """A spawn process pool running ``func`` (default :func:`run_one`) on each item of ``todo``.

    ``func`` must be importable by the workers (a module-level function); ``failed(item, status,
    message)`` makes the result of an item whose run raised or killed its worker (default: a row
    of :func:`run_one`'s format). Results come in completion order.

    When a worker dies (segfault, out-of-memory kill) the pool is broken and every pending run
    with it: those runs are retried in a new pool, then each alone in its own, and only a run
    that kills its worker alone becomes a row with status "error"."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    func = func or run_one
    failed = failed or _failed
    ctx = multiprocessing.get_context("spawn")
    queue, attempt = list(range(len(todo))), 0  # positions in todo
    while queue:
        alone = attempt >= 2
        batches = [[i] for i in queue] if alone else [queue]
        broken = []
        for batch in batches:
            n = 1 if alone else max(1, min(workers, len(batch)))
            ex = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_ignore_sigint)
            try:
                if not alone:
                    _probe(ex)
                futures = {ex.submit(func, todo[i]): i for i in batch}
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        yield fut.result()
                    except BrokenProcessPool:
                        if alone:
                            yield failed(todo[i], "error", "the worker process died running "
                                         "this run (crash or out of memory)")
                        else:
                            broken.append(i)
                    except Exception as exc:
                        yield failed(todo[i], "error", f"{type(exc).__name__}: {exc}")
            finally:
                ex.shutdown(wait=True, cancel_futures=True)
        queue, attempt = sorted(broken), attempt + 1


def _probe(ex) -> None:
    """Wait for the pool's workers to start; a pool that cannot start is a StudyError."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        ex.submit(_worker_version).result()
    except BrokenProcessPool:
        raise StudyError(
            "the worker processes could not start; a script that runs a study must do so under "
            "`if __name__ == \"__main__\":` (the workers are spawned and import the script)"
        ) from None


def _worker_version() -> str:  # runs in the workers
    import trailersim

    return trailersim.__version__


def _dask_client(scheduler, workers):
    """``(client, things to close)`` for a scheduler address, "local"/None, or a Client."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise StudyError("engine 'dask' needs the distributed package: pip install "
                         "'dask[distributed]'") from None
    if isinstance(scheduler, Client):
        return scheduler, []
    if scheduler is None or scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
        return client, [client, cluster]
    if isinstance(scheduler, str):
        try:
            client = Client(scheduler)  # timeout: dask config distributed.comm.timeouts.connect
        except (OSError, TimeoutError) as exc:
            raise StudyError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                             f"({type(exc).__name__}: {exc}); start one with `dask scheduler` "
                             "and workers with `dask worker ADDRESS`") from None
        return client, [client]
    client = Client(scheduler)  # a cluster object
    return client, [client]


def _check_workers(client) -> None:
    from trailersim import __version__

    try:
        versions = client.run(_worker_version)
    except Exception as exc:
        raise StudyError(
            f"the Dask workers cannot import trailersim ({type(exc).__name__}: {exc}); install "
            f"trailersim {__version__} on every worker") from None
    if not versions:
        raise StudyError("the Dask cluster has no workers; start some with `dask worker "
                         "ADDRESS`")
    other = {w: v for w, v in versions.items() if v != __version__}
    if other:
        w, v = next(iter(other.items()))
        raise StudyError(f"Dask worker {w} has trailersim {v}, this machine {__version__}: "
                         "install the same version on every worker (results would differ)")


def run_dask(todo: list[RunSpec], workers, scheduler=None) -> Iterator[dict]:
    """Run each spec on a Dask cluster (see :func:`_dask_client` for ``scheduler``)."""
    from distributed import as_completed

    client, own = _dask_client(scheduler, workers)
    futures = []
    try:
        _check_workers(client)
        futures = client.map(run_one, todo, pure=False)
        specs = {f.key: s for f, s in zip(futures, todo)}
        for fut in as_completed(futures):
            spec = specs[fut.key]
            try:
                yield fut.result()
            except Exception as exc:  # e.g. KilledWorker: the run is a row, the study goes on
                yield _failed(spec, "error", f"{type(exc).__name__}: {exc}")
            fut.release()
    finally:
        if futures:
            client.cancel([f for f in futures if not f.done()])
        for thing in own:
            thing.close()

