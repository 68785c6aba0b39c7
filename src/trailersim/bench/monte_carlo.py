"""The bench's Monte Carlo figure: 1,000 full paper runs through ``trailersim sweep --workers 2``
beside its floor, perfect parallel simulation (``trailersim bench``: ``mc1000_s``; alone with
``--mc-only``, another count with ``--mc-runs``)."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

__all__ = ["monte_carlo", "monte_carlo_figures", "format_mc_table", "MC_MAX_RUNS", "MC_TARGET"]

#: The target of sweep ÷ floor: the study's metrics, start-up and storage within 40 % of perfect
#: parallel simulation.
MC_TARGET = 1.4

#: Most runs of the bench's Monte Carlo figure (``trailersim bench --mc-runs``).
MC_MAX_RUNS = 10_000


def study_text(n_runs: int) -> str:
    """The study file of the Monte Carlo: the paper's scenario, one run per seed 0 … n − 1 (the
    seeds as a list: a range's high must be above its low, and one run is ``[0]``)."""
    return ('name = "mc"\n[base]\n[sweep]\nmode = "grid"\n[[sweep.axis]]\n'
            f'field = "seed"\nvalues = {list(range(n_runs))}\n')


def monte_carlo(n_runs: int = 1000, workers: int = 2, repeats: int = 5) -> dict:
    """A Monte Carlo of ``n_runs`` full 80-s paper runs, one per seed, as ``trailersim sweep
    STUDY --workers W --out DIR`` runs it (a fresh process: start-up, the runs, their metrics,
    runs.jsonl, the tables and the plots), beside its floor: ``n_runs`` × one run's in-process
    ``ts.simulate`` time ÷ ``workers``.

    The floor's run is ``simulate(Scenario.paper(seed=k))`` in this process, the median of
    ``repeats`` seeds after one warm-up (the reference then comes from the cache, as in a study's
    worker after its first run). Returns ``wall_s``, ``floor_s``, ``ratio`` (wall ÷ floor),
    ``simulate_ms``, ``runs``, ``rows``, ``ok`` (rows with status ok), ``workers``, the load
    average when the sweep began; ``cpu_s`` (the CPU time of the sweep's every process),
    ``simulate_cpu_ms`` and ``cpu_ratio`` (``cpu_s`` ÷ ``runs`` × ``simulate_cpu_ms``: a second
    view of the study's own overhead; the other jobs of a shared machine inflate both views, in
    different ways), and
    ``run_in_worker_ms_median`` (a row's ``compute_time_s``: simulation and metrics in a
    worker).
    """
    from trailersim.errors import SettingsError
    from trailersim.sim import Scenario, simulate

    for name, value, low, high in (("n_runs", n_runs, 1, MC_MAX_RUNS), ("workers", workers, 1, 256),
                                   ("repeats", repeats, 1, 100)):
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise SettingsError(f"{name} = {value!r} is invalid: expected an integer from {low} "
                                f"to {high}")
    import json
    import resource

    simulate(Scenario.paper(seed=0))  # compilation cache, reference cache
    per_run, per_run_cpu = [], []
    for k in range(1, repeats + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        res = simulate(Scenario.paper(seed=k))
        per_run.append(time.perf_counter() - t0)
        per_run_cpu.append(time.process_time() - c0)
        if not res.ok:
            raise RuntimeError(f"benchmark run failed: {res.status}: {res.message}")
    simulate_s = float(np.median(per_run))
    floor = n_runs * simulate_s / workers
    with tempfile.TemporaryDirectory() as tmp:
        study = os.path.join(tmp, "mc.toml")
        with open(study, "w", encoding="utf-8") as fh:
            fh.write(study_text(n_runs))
        out_dir = os.path.join(tmp, "out")
        env = dict(os.environ, MPLBACKEND="Agg")
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "trailersim.cli", "sweep", study,
                               "--workers", str(workers), "--out", out_dir], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or [""])[-1]
            raise RuntimeError(f"the benchmark's sweep failed (exit {done.returncode}): {last}")
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        with open(os.path.join(out_dir, "runs.jsonl"), encoding="utf-8") as fh:
            rows = [json.loads(line) for line in fh if line.strip()]
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    simulate_cpu = float(np.median(per_run_cpu))
    statuses = [row["status"] for row in rows]
    return {"wall_s": wall, "floor_s": floor, "ratio": wall / floor,
            "simulate_ms": simulate_s * 1e3, "runs": n_runs, "rows": len(rows),
            "ok": statuses.count("ok"), "workers": workers, "load_average_1min_at_start": load,
            # the CPU time of the sweep's every process against n × one run's CPU time
            "cpu_s": cpu, "simulate_cpu_ms": simulate_cpu * 1e3,
            "cpu_ratio": cpu / (n_runs * simulate_cpu),
            "run_in_worker_ms_median": float(np.median([row["compute_time_s"] for row in rows])
                                             * 1e3) if rows else None}


def monte_carlo_figures(n_runs: int, progress=print) -> dict:
    """:func:`monte_carlo` on 2 workers as the bench's keys: ``mc{n}_s`` (the sweep's wall
    time), ``mc{n}_floor_s``, ``mc{n}_ratio``, and the details under ``monte_carlo``."""
    progress(f"Monte Carlo: trailersim sweep of {n_runs} 80-s paper runs (seeds), 2 workers, "
             "beside its floor …")
    mc = monte_carlo(n_runs, workers=2)
    return {f"mc{n_runs}_s": mc["wall_s"], f"mc{n_runs}_floor_s": mc["floor_s"],
            f"mc{n_runs}_ratio": mc["ratio"], "monte_carlo": mc}


def format_mc_table(r: dict) -> str:
    """The Monte Carlo figure alone (``trailersim bench --mc-only``) as lines of text."""
    mc, load = r["monte_carlo"], r["machine"].get("load_average_1min")
    n = mc["runs"]
    return "\n".join([
        f"trailersim bench --mc-only — {r['machine']['processor']}, {r['machine']['cpus']} "
        "cores" + (f", load average {load:.1f} at the start" if load is not None else ""), "",
        f"  Monte Carlo, {n} 80-s paper runs, trailersim sweep --workers 2: "
        f"{mc['wall_s']:.1f} s ({mc['ok']} of {mc['rows']} rows ok)",
        f"  floor: {n} × simulate ({mc['simulate_ms']:.1f} ms) ÷ 2: {mc['floor_s']:.1f} s",
        f"  sweep ÷ floor: {mc['ratio']:.2f} (target ≤ {MC_TARGET:g})",
        f"  CPU: sweep {mc['cpu_s']:.1f} s ÷ ({n} × {mc['simulate_cpu_ms']:.1f} ms): "
        f"{mc['cpu_ratio']:.2f}; one run in a worker {mc['run_in_worker_ms_median']:.1f} ms"])

