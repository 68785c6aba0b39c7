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

import contextlib
import re
import time
from collections.abc import Iterator, Mapping
from typing import Any

from trailersim.batch.study import RunSpec, _jsonable
from trailersim.errors import PathError, StudyError, TrailersimError
from trailersim.files.scenario import scenario_from_dict

__all__ = ["run_one", "run_serial", "run_processes", "run_dask", "check_scheduler", "ENGINES",
           "CONNECT_TIMEOUT_S", "StartedPool"]

ENGINES = ("processes", "dask", "serial")

#: Seconds to wait for a Dask scheduler to accept a connection (refused: at once).
CONNECT_TIMEOUT_S = 5.0


def _flatten(d: Mapping, prefix: str = "") -> Iterator[tuple[str, Any]]:
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            yield from _flatten(v, key + ".")
        elif isinstance(v, (list, tuple)):
            if any(isinstance(x, Mapping) for x in v):
                continue  # a list of records (site.conflicts): in metrics.json, not the table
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
        "diverged", "nan", "solver_failed", "jackknifed", "collision", "interrupted" — or
        "invalid" for a scenario that cannot be built, "refused" for a path the reference
        planner refuses, "error" for anything else),
        ``message``, every metric flattened (``iae.er``, ``qp.failures``, ``peak_torque_Nm.2``),
        and ``compute_time_s`` (wall time of the whole run).
    """
    from trailersim.sim import simulate

    t0 = time.perf_counter()
    try:
        scenario = scenario_from_dict(spec.scenario, source=f"run {spec.index}")
    except TrailersimError as exc:
        return _row(spec, "invalid", str(exc).replace("\n", "; "), None, t0)
    try:
        result = simulate(scenario, controller=spec.controller)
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


def run_serial(todo: list, workers=None, func=None, pool=None) -> Iterator:
    """Run ``func`` (default :func:`run_one`) on each item in this process, in order
    (``workers`` and ``pool`` are :func:`run_processes`'s, unused here)."""
    func = func or run_one
    for spec in todo:
        yield func(spec)


def _worker_init() -> None:  # pragma: no cover - runs in the worker processes
    """Ctrl-C is the parent's to handle (it stops the pool); and a worker whose parent is gone
    (killed, even by SIGKILL) exits within half a second instead of living on as an orphan."""
    import os
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="trailersim-parent-watch", daemon=True).start()


def _terminate(ex) -> None:
    """Stop the pool's worker processes now (the study is interrupted: the running runs are not
    waited for; they are not recorded, and a resume reruns them)."""
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        if p.is_alive():
            p.terminate()
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        p.join(timeout=5)


class StartedPool:
    """A spawn process pool whose ``workers`` are starting now, for :func:`run_processes` to take
    later: their import and start-up run while the caller prepares the runs (expanding a study
    of 1,000 runs takes about as long as starting the workers). :meth:`close` ends it if it was
    never taken."""

    def __init__(self, workers: int) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        self.executor = ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init)
        self.probes = _start_probes(self.executor, workers)
        self.taken = False

    def take(self):
        """``(executor, probes)``, once; the taker shuts the executor down."""
        self.taken = True
        return self.executor, self.probes

    def close(self) -> None:
        """End the workers of a pool that was never taken."""
        if not self.taken:
            self.taken = True
            self.executor.shutdown(wait=True, cancel_futures=True)


def run_processes(todo: list, workers: int, func=None, failed=None,
                  pool: StartedPool | None = None) -> Iterator:
    """A spawn process pool running ``func`` (default :func:`run_one`) on each item of ``todo``.

    ``func`` must be importable by the workers (a module-level function); ``failed(item, status,
    message)`` makes the result of an item whose run raised or killed its worker (default: a row
    of :func:`run_one`'s format); ``pool``: a :class:`StartedPool` to run on first (its workers
    already starting). Results come in completion order.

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
            if pool is not None and not pool.taken and attempt == 0:
                ex, probes = pool.take()
            else:
                ex = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init)
                probes = None if alone else _start_probes(ex, n)
            try:
                if probes is not None:
                    _probe(probes)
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
            except BaseException:  # Ctrl-C, SIGTERM, or the consumer stopped: end the workers
                _terminate(ex)
                raise
            finally:
                ex.shutdown(wait=True, cancel_futures=True)
        queue, attempt = sorted(broken), attempt + 1


def _start_probes(ex, n: int) -> list:
    """Start the pool's ``n`` workers together: one probe each, submitted at once. (One probe
    would start one worker, and the next only with the first run: the workers' start-up, an
    import and the compiled kernels loaded, one after the other.)"""
    return [ex.submit(_worker_version) for _ in range(n)]


def _probe(probes: list) -> None:
    """Wait for the probes of :func:`_start_probes`; a pool that cannot start is a
    StudyError."""
    from concurrent.futures.process import BrokenProcessPool

    try:
        for fut in probes:
            fut.result()
    except BrokenProcessPool:
        raise StudyError(
            "the worker processes could not start; a script that runs a study must do so under "
            "`if __name__ == \"__main__\":` (the workers are spawned and import the script)"
        ) from None


def _worker_version() -> str:  # runs in the workers
    from trailersim._version import __version__

    return __version__


_ADDRESS = re.compile(r"^(?:(?P<scheme>tcp|tls|ws|wss)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|"
                      r"[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):(?P<port>[0-9]{1,5})$")


def check_scheduler(scheduler) -> None:
    """Refuse a malformed scheduler address, and an address where nothing listens, at once.

    ``None``, ``"local"``, a ``Client`` or a cluster object pass. A string must read
    ``[tcp|tls|ws|wss://]HOST:PORT``; a TCP connection to it is tried for at most
    :data:`CONNECT_TIMEOUT_S` seconds (a refused connection fails at once).

    Raises
    ------
    StudyError
    """
    import socket

    if scheduler is None or not isinstance(scheduler, str) or scheduler == "local":
        return
    m = _ADDRESS.match(scheduler.strip())
    port = int(m.group("port")) if m else 0
    if m is None or not 1 <= port <= 65535:
        raise StudyError(f"--scheduler {scheduler!r}: not a scheduler address (expected "
                         "tcp://HOST:PORT, e.g. tcp://10.0.0.5:8786, or local)")
    host = m.group("host").strip("[]")
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S):
            pass
    except ConnectionRefusedError:
        raise StudyError(f"--scheduler {scheduler}: nothing listens there (connection refused); "
                         "start one with `dask scheduler --port "
                         f"{port}` and workers with `dask worker {scheduler}`") from None
    except TimeoutError:
        raise StudyError(f"--scheduler {scheduler}: no answer within {CONNECT_TIMEOUT_S:g} s "
                         "(expected a running Dask scheduler; is the host and port right, and "
                         "the port open?)") from None
    except OSError as exc:  # unknown host, unreachable network
        raise StudyError(f"--scheduler {scheduler}: cannot connect ({exc.strerror or exc}; "
                         "expected a reachable Dask scheduler)") from None


@contextlib.contextmanager
def _children_ignore_sigint():
    """Ignore SIGINT while the LocalCluster spawns its worker processes: they inherit it, so a
    Ctrl-C (sent by the terminal to every process of the group) reaches this process alone, which
    stops the study and closes the cluster, instead of printing a traceback per worker. (A Ctrl-C
    in the seconds the cluster takes to start is lost.)"""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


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
        with _children_ignore_sigint():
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
    from trailersim._version import __version__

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


def _quiet_logs() -> None:
    """Only errors from distributed's loggers (runs in the workers of a LocalCluster, and here on
    an interruption): the runs that an interruption cancels are not warnings."""
    import logging

    logging.getLogger("distributed").setLevel(logging.ERROR)


def run_dask(todo: list[RunSpec], workers, scheduler=None) -> Iterator[dict]:
    """Run each spec on a Dask cluster (see :func:`_dask_client` for ``scheduler``)."""
    from distributed import as_completed

    client, own = _dask_client(scheduler, workers)
    local = len(own) > 1  # a LocalCluster of ours: closing it ends its runs
    futures, interrupted = [], False
    try:
        _check_workers(client)
        if local:
            client.run(_quiet_logs)
        futures = client.map(run_one, todo, pure=False)
        specs = {f.key: s for f, s in zip(futures, todo)}
        for fut in as_completed(futures):
            spec = specs[fut.key]
            try:
                yield fut.result()
            except Exception as exc:  # e.g. KilledWorker: the run is a row, the study goes on
                yield _failed(spec, "error", f"{type(exc).__name__}: {exc}")
            fut.release()
    except BaseException:
        interrupted = True
        if local:
            _quiet_logs()
        raise
    finally:
        if futures and not (interrupted and local):  # (cancelling makes each worker log it)
            client.cancel([f for f in futures if not f.done()])
        for thing in own:
            thing.close()

