"""The benchmark suite behind ``trailersim bench``: every speed claim of the docs comes from here.

Measured on the machine it runs on, in one run:

- one MPC step (build + solve, the public ``LTVMPC.step``), replayed over the 800 steps of the
  paper's active run: median and p99; and the same steps as the compiled run made them
  (measurement, build, DAQP's C entry, fallback; the run's records), held to their floor:
  DAQP alone on the same 800 QPs through its C entry (``qp_solve_us``,
  :mod:`trailersim.bench.floors`);
- one nonlinear MPC step (``NonlinearMPC``'s NLP at N = 15: packing, FATROP/IPOPT, reading the
  solution) on the same 800 states, warm-started from its own previous step: median, p99 and the
  ratio to the MPC step of the same run (``pip install '.[nmpc]'``);
- the paper's experiment (active and passive, 80 s each, plant at 1 ms) as compute time —
  ``simulate`` twice, the reference cache emptied first so nothing is carried over — for the fast
  engine and, once, for the readable reference engine (the ratio); held to its floor, the
  compiled plant alone over the same 2 × 80 s with the runs' torques replayed
  (``plant_floor_ms``);
- controllers on one engine (:mod:`trailersim.bench.controllers`): the 80-s lotus under the
  ``dob`` kind, a user's 10 Hz velocity law over the SMC and the ``nmpc`` kind, each as a ratio to
  the paper's cascade in the same run, the NMPC's share of its loop spent in the NLP, and the
  readable loop ÷ the compiled engine for ``dob``;
- the CLI's wall time, ``trailersim paper`` in a fresh process with figures: cold (an empty
  compilation cache: import, numba compilation, figures) and warm (cache filled); and without
  figures (``cold_start_s``, ``warm_start_s``: the first run's cost is the compilation);
- batch throughput: closed-loop paper runs per second over a Monte Carlo batch on all cores;
- a Monte Carlo of 1,000 full paper runs through ``trailersim sweep --workers 2`` (``mc1000_s``)
  beside its floor, 1,000 × one run's in-process ``simulate`` ÷ 2, and their ratio
  (:mod:`trailersim.bench.monte_carlo`);
- the Gymnasium environment (``pip install 'trailersim[gym]'``): 10,000 steps of
  ``trailersim/Tracking-v0`` made by ``gymnasium.make`` (its wrappers included) on the fast
  engine — one step holds the action 0.1 s, 100 plant steps of 1 ms with the sliding-mode layer —
  with seeded uniform random actions, resets (and their episode statistics) included;
- trains: the 80-s lotus of the active train for N = 1 … 5 (``TrainVehicle``, N = 1
  too, on the train kernels) and of the paper's ``ActiveVehicle`` beside them — the time per N
  and its ratio to N = 1 — and one MPC step of the N = 5 train, replayed over its 800 steps;
- the peers (``pip install '.[bench]'``): the same MPC in cvxpy and in do-mpc on the same 800 QPs,
  checked to give the same moves; the ratio peer ÷ ours is reported twice: ``ratio_isolated``,
  each controller timed alone over the 800 steps (ours included), and ``ratio_interleaved``,
  timed step by step interleaved with ours (the same load for all, but ours then runs in caches
  the peer has just used, about 4× slower than alone).

Timings on a shared machine are noisy: medians over repetitions are reported, never a best case
alone.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from trailersim.bench.monte_carlo import MC_TARGET

__all__ = ["run_benchmarks", "format_table", "TARGETS"]

#: The targets of the fast core (docs/performance.md), for the table's verdict column.
TARGETS = {
    "mpc_step_us_median": 20.0,
    "mpc_step_us_p99": 80.0,
    "corridor_step_us_median": 60.0,
    "nmpc_step_us_median": 1000.0,
    "nmpc_step_us_p99": 2000.0,
    "mpc_step_train5_us_median": 60.0,
    "paper_compute_ms": 120.0,
    "mpc_step_to_qp_solve": 1.5,  # the in-loop MPC step ÷ DAQP alone on the same QPs
    "paper_to_plant_floor": 1.3,  # the paper experiment ÷ the plant alone, torques replayed
    "cold_to_warm_start": 2.0,  # trailersim paper --no-figures, empty compilation cache ÷ warm
    # one engine: every controller at compiled speed (80-s lotus, ratios to the paper's cascade)
    "dob_ratio": 2.0,
    "user_law_ratio": 2.5,
    "nmpc_solver_share_pct": 85.0,
    "corridor_in_loop_us_median": 60.0,
    "train5_ratio_to_train1": 5.0,  # at most linear in N
    "cli_warm_s": 5.0,
    "ratio_isolated_cvxpy": 100.0,
    "ratio_isolated_do_mpc": 250.0,
    "ratio_interleaved_cvxpy": 40.0,
    "gym_10k_steps_s": 2.0,
    "mc_ratio": MC_TARGET,  # a Monte Carlo through trailersim sweep ÷ its floor
}


def _machine() -> dict:
    info = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
    }
    if hasattr(os, "getloadavg"):  # the machine's load when the run began (a shared machine)
        info["load_average_1_5_15_min"] = [round(x, 2) for x in os.getloadavg()]
    try:
        import numba
        import numpy

        info["numpy"] = numpy.__version__
        info["load_average_1min"] = os.getloadavg()[0]
        info["numba"] = numba.__version__
    except ImportError:  # pragma: no cover
        pass
    return info


def _paper_compute(engine: str, repeats: int) -> list[float]:
    from trailersim.sim import Scenario, simulate
    from trailersim.sim import setup as _sim_setup

    times = []
    for _ in range(repeats):
        _sim_setup._REF_CACHE.clear()
        t0 = time.perf_counter()
        for vehicle in ("active", "passive"):
            res = simulate(Scenario.paper(vehicle=vehicle), engine=engine)
            if not res.ok:
                raise RuntimeError(f"benchmark run failed: {res.status}: {res.message}")
        times.append(time.perf_counter() - t0)
    return times


def _mpc_steps(inputs, repeats: int = 3, kind="active") -> np.ndarray:
    from trailersim.control.mpc import LTVMPC, MPCSettings

    per_step = np.empty((repeats, len(inputs)))
    for r in range(repeats):
        mpc = LTVMPC(MPCSettings(), model=kind, fast=True)
        for i, (qe, up, vr, w1r) in enumerate(inputs):
            t0 = time.perf_counter()
            mpc.step(qe, up, vr, w1r)
            per_step[r, i] = time.perf_counter() - t0
    return np.median(per_step, axis=0)


def _corridor_steps(repeats: int = 3) -> dict:
    """The corridor-aware MPC step (the paper's QP build, the corridor rows, DAQP on the rows
    that bind; docs/corridors.md §6) on the 189 steps of the closed-loop run in the 0.36 m aisle
    of examples/aisle_90.toml, replayed in order through a fresh controller as the paper's MPC
    step is (``_mpc_steps``; the moves are checked equal to the run's), ``median``/``p99`` of the
    per-step medians over ``repeats`` replays; and the same steps as timed inside the closed loop
    (``in_loop_median``: the per-step medians over ``repeats`` runs, the caches shared with the
    plant's simulation). ``rows_median``: the corridor rows of a step's QP; ``solved_rows_median``:
    those its last solve needed."""
    from trailersim.bench.peers import mpc_inputs_from_result
    from trailersim.control.corridor import CorridorQP
    from trailersim.experiments.aisles import aisle_90
    from trailersim.geometry import VehicleLayout
    from trailersim.sim import simulate

    sc = aisle_90(0.36, "active", "corridor")
    runs = [simulate(sc) for _ in range(repeats)]
    res = runs[-1]
    inputs = mpc_inputs_from_result(res, check=False)
    s = sc.controller.mpc
    ref_q = np.asarray(res.scenario.make_reference().at(
        np.arange(len(inputs) + s.Np + 1) * s.T).q, dtype=float)
    per_step = np.empty((repeats, len(inputs)))
    rows = np.zeros(len(inputs), dtype=np.int64)
    solved = np.zeros(len(inputs), dtype=np.int64)
    for r in range(repeats):
        qp = CorridorQP(s, model=sc.make_vehicle(), fast=True)
        qp.configure(VehicleLayout.for_scenario(sc), sc.site, sc.controller.settings)
        for k, (qe, up, vr, w1r) in enumerate(inputs):
            qp.future = ref_q[k + 1: k + s.Np + 1]
            t0 = time.perf_counter()
            st = qp.step(qe, up, vr, w1r)
            per_step[r, k] = time.perf_counter() - t0
            rows[k], solved[k] = qp.last_rows, qp.last_solved_rows
            if r == 0 and not np.allclose(st.dubar, res.info["dubar"][k], atol=1e-9):
                raise RuntimeError(f"corridor bench: replayed step {k} differs from the run's")
    times = np.median(per_step, axis=0)
    in_loop = np.median([run.info["qp_solve_time"] for run in runs], axis=0)
    return {"median": float(np.median(times) * 1e6), "p99": float(np.percentile(times, 99) * 1e6),
            "in_loop_median": float(np.median(in_loop) * 1e6),
            "rows_median": float(np.median(rows)), "solved_rows_median": float(np.median(solved)),
            "n_steps": len(inputs), "status": res.status}


def _nmpc_steps(result, repeats: int = 3) -> dict:
    """Time the nonlinear MPC's NLP (:meth:`NMPCProblem.solve`, docs/nmpc.md) on the states of a
    closed-loop run, one solve per MPC sample in order, each warm-started from the previous one
    (the reference preview, evaluated before, is not timed). ``median``, ``p99``: of the per-step
    medians over ``repeats``, as for the MPC step; ``*_of_best``: of the per-step minima — at
    ~1 ms a step, a loaded machine preempts a few percent of them for a scheduler slice (~4 ms),
    which the p99 of the medians then measures instead of the solver."""
    from trailersim.control.nmpc import NMPCSettings, reference_preview
    from trailersim.control.nmpc_ocp import NMPCProblem
    from trailersim.errors import SettingsError

    sc = result.scenario
    s = NMPCSettings()
    try:
        problem = NMPCProblem(s, sc.make_vehicle(sc.controller_params()))
    except SettingsError as exc:  # CasADi not installed
        return {"available": False, "reason": str(exc)}
    steps_per_sample = round(s.T / sc.plant_step)
    ref = sc.make_reference()
    n = int(s.N)
    js = range(0, len(result.t) - 1, steps_per_sample)
    previews = [(np.array(result.qe[j, :4]), reference_preview(ref, float(result.t[j]), s))
                for j in js]
    per_step = np.empty((repeats, len(previews)))
    iters = np.empty((repeats, len(previews)), dtype=np.int64)
    fails = 0
    for r in range(repeats):
        problem.reset()
        ubar = np.zeros(problem.m)
        for i, (e0, refs) in enumerate(previews):
            t0 = time.perf_counter()
            res = problem.solve(e0, ubar, refs)
            per_step[r, i] = time.perf_counter() - t0
            iters[r, i] = res.iterations
            if res.ok:
                ubar = res.ubar[0]
            else:
                fails += 1
    steps = np.median(per_step, axis=0)
    best = per_step.min(axis=0)  # each step's own cost, without the scheduler's interruptions
    return {"available": True, "median": float(np.median(steps) * 1e6),
            "p99": float(np.percentile(steps, 99) * 1e6), "max": float(steps.max() * 1e6),
            "median_of_best": float(np.median(best) * 1e6),
            "p99_of_best": float(np.percentile(best, 99) * 1e6),
            "n_steps": len(previews), "solver": problem.solver_name, "N": n, "tol": s.tol,
            "iterations_median": float(np.median(iters)), "iterations_max": int(iters.max()),
            "failures": fails, "repeats": repeats}


def _train_runs(counts, repeats: int) -> dict:
    """The paper's 80-s lotus of the active train ``TrainVehicle(trailers=N)`` for each N, and of
    the paper's ``ActiveVehicle``: the median ``simulate`` wall time [ms] (the reference planned
    afresh, as for the paper's experiment) and the median loop time ``compute_time`` [ms]."""
    from trailersim.model import TrainVehicle
    from trailersim.sim import Scenario, simulate
    from trailersim.sim import setup as _sim_setup

    def timed(vehicle) -> dict:
        sc = Scenario.paper(vehicle=vehicle)
        wall, loop = [], []
        for _ in range(repeats):
            _sim_setup._REF_CACHE.clear()
            t0 = time.perf_counter()
            res = simulate(sc)
            wall.append(time.perf_counter() - t0)
            loop.append(res.compute_time)
            if not res.ok:
                raise RuntimeError(f"benchmark run failed: {res.status}: {res.message}")
        return {"wall_ms": float(np.median(wall) * 1e3), "loop_ms": float(np.median(loop) * 1e3),
                "engine": res.engine}

    simulate(Scenario.paper(vehicle=TrainVehicle(trailers=2), duration=1.0))  # compile
    out = {"N": {int(n): timed(TrainVehicle(trailers=n)) for n in counts}}
    out["active_vehicle"] = timed("active")
    one = out["N"][min(counts)]
    for r in out["N"].values():
        r["wall_ratio_to_n1"] = r["wall_ms"] / one["wall_ms"]
        r["loop_ratio_to_n1"] = r["loop_ms"] / one["loop_ms"]
    return out


def _cli_time(out_dir: str, cache_dir: str, figures: bool = True) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, MPLBACKEND="Agg")
    exe = shutil.which("trailersim", path=os.path.dirname(sys.executable)) or "trailersim"
    t0 = time.perf_counter()
    subprocess.run([exe, "paper", "--out", out_dir, "--force"]
                   + ([] if figures else ["--no-figures"]), env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _study_throughput(n_runs: int, workers: int) -> dict:
    """Runs per second of a Monte Carlo study over disturbance seeds of the paper's scenario,
    through the study engine (trailersim sweep), on local processes and on a Dask LocalCluster;
    engine start-up included."""
    from trailersim.batch import benchmark_study, study_from_dict

    study = study_from_dict({
        "name": "bench-seeds",
        "base": {},  # the paper's scenario
        "sweep": {"mode": "grid", "axis": [{"field": "seed", "values": list(range(n_runs))}]},
    })
    out = {}
    for engine in ("processes", "dask"):
        try:
            t = benchmark_study(study, engine=engine, workers=workers, out=None)
        except Exception as exc:  # noqa: BLE001 - an engine that cannot start is reported
            out[engine] = {"available": False, "reason": f"{type(exc).__name__}: {exc}"}
            continue
        out[engine] = {"runs_per_s": t["runs_per_s"], "runs": t["runs"], "ok": t["ok"],
                       "wall_s": t["wall_s"], "workers": workers}
    return out


def gym_steps(n_steps: int = 10_000, repeats: int = 3) -> dict:
    """Time of ``n_steps`` steps of ``trailersim/Tracking-v0`` (fast engine, plant at 1 ms,
    action every 0.1 s), seeded random actions, resets included: wall and CPU time of the
    process (the time it ran on its core: on a shared machine the wall time also counts the
    time it waited for one), median and all repeats [s]."""
    try:
        import gymnasium

        import trailersim.gym  # noqa: F401  (registers the environments)
    except ImportError as exc:
        return {"available": False, "reason": f"{exc} (pip install 'trailersim[gym]')"}
    env = gymnasium.make("trailersim/Tracking-v0")
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    env.reset(seed=0)
    for a in actions[:200]:  # warm up: compilation cache, first episode
        if any(env.step(a)[2:4]):
            env.reset()
    times, cpu, resets = [], [], 0
    for r in range(repeats):
        env.reset(seed=r)
        t0, c0 = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
                resets += 1
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"s_median": float(np.median(times)), "s_all": [float(x) for x in times],
            "cpu_s_median": float(np.median(cpu)), "cpu_s_all": [float(x) for x in cpu],
            "n_steps": n_steps, "plant_steps_per_env_step": env.unwrapped.steps_per_action,
            "engine": env.unwrapped.engine, "resets_per_repeat": resets / repeats}


def run_benchmarks(quick: bool = False, peers: bool = True, cli: bool = True,
                   progress=print, mc_runs: int | None = None) -> dict:
    """Run the suite; returns the dict written by ``trailersim bench --json``.

    Parameters
    ----------
    quick : bool
        Fewer repetitions, do-mpc on 100 of the 800 steps, a smaller batch (for a smoke test).
    peers : bool
        Measure cvxpy and do-mpc (if installed).
    cli : bool
        Time the command line in fresh processes.
    progress : callable
        Called with a line of text before each part.
    mc_runs : int, optional
        Runs of the Monte Carlo figure (:func:`trailersim.bench.monte_carlo.monte_carlo`, at most
        :data:`~trailersim.bench.monte_carlo.MC_MAX_RUNS`; default
        1,000, 100 with ``quick``).
    """
    from trailersim.bench.peers import compare_peers, mpc_inputs_from_result
    from trailersim.sim import Scenario, simulate
    from trailersim.sim import setup as _sim_setup

    out: dict = {"machine": _machine(), "quick": quick}
    progress("warming up (compilation cache) …")
    simulate(Scenario.paper(duration=1.0))

    progress("MPC step: replaying the 800 steps of the paper's active run …")
    _sim_setup._REF_CACHE.clear()
    result = simulate(Scenario.paper())
    inputs = mpc_inputs_from_result(result, check=True, tol=1e-9)
    steps = _mpc_steps(inputs, repeats=2 if quick else 5)
    out["mpc_step_us"] = {"median": float(np.median(steps) * 1e6),
                          "p99": float(np.percentile(steps, 99) * 1e6),
                          "n_steps": len(inputs)}

    from trailersim.bench.floors import in_loop_mpc_step, plant_floor, qp_solve_floor

    progress("floors: DAQP alone on the same QPs (C entry), the plant alone on the runs' torques")
    out["qp_solve_us"] = qp_solve_floor(inputs, repeats=2 if quick else 5)
    out["mpc_step_in_loop_us"] = in_loop_mpc_step(result)
    if out["qp_solve_us"].get("available") and out["mpc_step_in_loop_us"].get("available"):
        out["mpc_step_to_qp_solve"] = (out["mpc_step_in_loop_us"]["median"]
                                       / out["qp_solve_us"]["median"])
    floor = plant_floor(repeats=3 if quick else 7)
    out["plant_floor"] = floor
    if floor.get("available"):
        out["plant_floor_ms"] = floor["ms"]

    progress("corridor MPC step: the 0.36 m aisle of examples/aisle_90.toml …")
    out["corridor_step_us"] = _corridor_steps(repeats=1 if quick else 3)

    progress("NMPC step (N = 15): the same 800 states through the nonlinear MPC's NLP …")
    nm = _nmpc_steps(result, repeats=2 if quick else 5)
    if nm.get("available"):
        nm["ratio_to_mpc"] = nm["median"] / out["mpc_step_us"]["median"]
    out["nmpc_step_us"] = nm
    progress("trains: the 80-s lotus for N = 1 … 5, and the MPC step of N = 5 …")
    counts = (1, 2, 3, 4, 5)
    out["train_runs"] = _train_runs(counts, repeats=3 if quick else 5)
    from trailersim.model import TrainVehicle

    train5 = TrainVehicle(trailers=5)
    result5 = simulate(Scenario.paper(vehicle=train5))
    steps5 = _mpc_steps(mpc_inputs_from_result(result5, check=True, tol=1e-9),
                        repeats=2 if quick else 5, kind=train5)
    out["mpc_step_train5_us"] = {"median": float(np.median(steps5) * 1e6),
                                 "p99": float(np.percentile(steps5, 99) * 1e6),
                                 "n_steps": len(steps5), "qp_variables": 5 * 7 + 1}

    progress("paper experiment, compute time (fast engine, then reference engine) …")
    fast = _paper_compute("fast", repeats=3 if quick else 7)
    ref = _paper_compute("reference", repeats=1)
    out["paper_compute_ms"] = float(np.median(fast) * 1e3)
    out["paper_compute_ms_all"] = [float(x * 1e3) for x in fast]
    out["paper_compute_reference_engine_ms"] = float(ref[0] * 1e3)
    out["engine_ratio"] = float(ref[0] / np.median(fast))
    if "plant_floor_ms" in out:
        out["paper_to_plant_floor"] = out["paper_compute_ms"] / out["plant_floor_ms"]

    progress("controllers on one engine: the 80-s lotus under paper, dob, a user's 10 Hz law, "
             "nmpc …")
    from trailersim.bench.controllers import controller_runs

    out["controllers"] = controller_runs(repeats=2 if quick else 3, reference=not quick)

    if cli:
        progress("command line: cold (empty compilation cache) and warm …")
        with tempfile.TemporaryDirectory() as tmp:
            cache = os.path.join(tmp, "numba-cache")
            cold = _cli_time(os.path.join(tmp, "cold"), cache)
            warm = [_cli_time(os.path.join(tmp, f"warm{i}"), cache)
                    for i in range(1 if quick else 3)]
        out["cli_cold_s"] = cold
        out["cli_warm_s"] = float(np.median(warm))
        out["cli_cold_extra_s"] = cold - float(np.median(warm))
        progress("first run: trailersim paper --no-figures, cold and warm …")
        with tempfile.TemporaryDirectory() as tmp:
            cache = os.path.join(tmp, "numba-cache")
            cold = _cli_time(os.path.join(tmp, "cold"), cache, figures=False)
            warm = [_cli_time(os.path.join(tmp, f"warm{i}"), cache, figures=False)
                    for i in range(1 if quick else 3)]
        out["cold_start_s"] = cold
        out["warm_start_s"] = float(np.median(warm))
        out["cold_to_warm_start"] = cold / out["warm_start_s"]

    workers = os.cpu_count() or 1
    n_runs = 8 * workers if quick else 50 * workers
    progress(f"batch: a study of {n_runs} paper runs (seeds) on {workers} processes, then on a "
             "Dask LocalCluster …")
    st = _study_throughput(n_runs, workers)
    out["study_runs_per_s"] = st
    out["batch_runs_per_s"] = st["processes"].get("runs_per_s")
    out["batch"] = {"runs": n_runs, "workers": workers}

    from trailersim.bench.monte_carlo import monte_carlo_figures

    out.update(monte_carlo_figures(mc_runs or (100 if quick else 1000), progress))

    progress("gym: 10,000 steps of trailersim/Tracking-v0 (fast engine) …")
    out["gym"] = gym_steps(repeats=1 if quick else 3)
    if "s_median" in out["gym"]:
        out["gym_10k_steps_s"] = out["gym"]["cpu_s_median"]
        out["gym_10k_steps_wall_s"] = out["gym"]["s_median"]

    if peers:
        progress("peers: cvxpy and do-mpc on the same QPs …")
        res = compare_peers(inputs, kind="active", max_steps=100 if quick else None)
        out["peers"] = {}
        for name in ("cvxpy", "do_mpc"):
            p = res.get(name, {"available": False, "reason": "not measured"})
            if p.get("available"):
                out["peers"][name] = {
                    "mpc_step_us_median": p["isolated"]["mpc_step_us_median"],
                    "mpc_step_us_p99": p["isolated"]["mpc_step_us_p99"],
                    "mpc_step_us_median_interleaved": p["mpc_step_us_median"],
                    "ratio_isolated": p["ratio_isolated"],
                    "ratio_interleaved": p["ratio_interleaved"],
                    "max_move_diff": p["max_move_diff"],
                    "n_steps": p["n_steps"],
                }
            else:
                out["peers"][name] = {"available": False, "reason": p.get("reason", "")}
        ours = res.get("ours", {})
        out["peers"]["ours_isolated_us_median"] = ours.get("isolated", {}).get(
            "mpc_step_us_median")
        out["peers"]["ours_interleaved_us_median"] = ours.get("mpc_step_us_median")
    return out


def format_table(r: dict) -> str:
    """The benchmark as a table with the targets and a verdict."""
    load = r["machine"].get("load_average_1min")
    lines = [f"trailersim bench — {r['machine']['processor']}, {r['machine']['cpus']} cores, "
             f"Python {r['machine']['python']}"
             + (f", load average {load:.1f} at the start" if load is not None else ""), ""]
    lines.append(f"  {'measure':44s} {'value':>12s} {'target':>10s}  ok")

    def row(label, value, unit, target=None, smaller=True):
        if value is None:
            return
        verdict = ""
        if target is not None:
            good = value <= target if smaller else value >= target
            verdict = "yes" if good else "NO"
        tgt = "" if target is None else (f"≤ {target:g}" if smaller else f"≥ {target:g}")
        lines.append(f"  {label:44s} {value:10.1f} {unit:1s} {tgt:>10s}  {verdict}")

    row("MPC step (build + solve), median [µs]", r["mpc_step_us"]["median"], "",
        TARGETS["mpc_step_us_median"])
    row("MPC step (build + solve), p99 [µs]", r["mpc_step_us"]["p99"], "",
        TARGETS["mpc_step_us_p99"])
    qs, il = r.get("qp_solve_us", {}), r.get("mpc_step_in_loop_us", {})
    if qs.get("available"):
        row("floor: DAQP alone on the same QPs, median [µs]", qs["median"], "")
        row("floor: DAQP alone on the same QPs, p99 [µs]", qs["p99"], "")
    if il.get("available"):
        row("MPC step inside the compiled run, median [µs]", il["median"], "")
        row("MPC step inside the compiled run, p99 [µs]", il["p99"], "")
        row("  ÷ DAQP alone, medians [×]", r.get("mpc_step_to_qp_solve"), "",
            TARGETS["mpc_step_to_qp_solve"])
    cs = r.get("corridor_step_us")
    if cs:
        row("corridor MPC step (aisle_90), median [µs]", cs["median"], "",
            TARGETS["corridor_step_us_median"])
        row("  same steps, timed in the closed loop [µs]", cs["in_loop_median"], "",
            TARGETS["corridor_in_loop_us_median"])
        row("  corridor rows per such step, median", cs["rows_median"], "")
        row("  of which its last solve needed, median", cs.get("solved_rows_median"), "")
    nm = r.get("nmpc_step_us", {})
    if nm.get("available"):
        row(f"NMPC step N={nm['N']} ({nm['solver']}), median [µs]", nm["median"], "",
            TARGETS["nmpc_step_us_median"])
        row(f"NMPC step N={nm['N']} ({nm['solver']}), p99 [µs]", nm["p99"], "",
            TARGETS["nmpc_step_us_p99"])
        row("  p99 of each step's best pass [µs]", nm.get("p99_of_best"), "")
        row("  NMPC ÷ MPC step, medians [×]", nm["ratio_to_mpc"], "")
    elif nm:
        lines.append(f"  {'NMPC step':44s} not measured: {nm.get('reason', '')}")
    if "mpc_step_train5_us" in r:
        row("MPC step, train N = 5, median [µs]", r["mpc_step_train5_us"]["median"], "",
            TARGETS["mpc_step_train5_us_median"])
    row("paper experiment, both vehicles [ms]", r["paper_compute_ms"], "",
        TARGETS["paper_compute_ms"])
    row("floor: the plant alone, torques replayed [ms]", r.get("plant_floor_ms"), "")
    row("  paper experiment ÷ the plant floor [×]", r.get("paper_to_plant_floor"), "",
        TARGETS["paper_to_plant_floor"])
    row("  same, reference engine [ms]", r["paper_compute_reference_engine_ms"], "")
    row("  fast ÷ reference engine speed-up [×]", r["engine_ratio"], "")
    co = r.get("controllers")
    if co:
        row("80-s lotus, the paper's cascade, loop [ms]", co["loop_ms"]["paper"], "")
        row("  dob kind ÷ paper's cascade [×]", co["dob_ratio"], "", TARGETS["dob_ratio"])
        row("  user's 10 Hz law over SMC ÷ paper's [×]", co["user_law_ratio"], "",
            TARGETS["user_law_ratio"])
        if "nmpc_solver_share" in co:
            row("  nmpc run: share of its loop in the NLP [%]", 100 * co["nmpc_solver_share"],
                "", TARGETS["nmpc_solver_share_pct"], smaller=False)
        if "dob_reference_ratio" in co:
            row("  dob, readable loop ÷ compiled (10 s) [×]", co["dob_reference_ratio"], "")
    tr = r.get("train_runs")
    if tr:
        row("80-s lotus, the paper's ActiveVehicle [ms]", tr["active_vehicle"]["wall_ms"], "")
        for n, t in sorted(tr["N"].items(), key=lambda kv: int(kv[0])):
            row(f"80-s lotus, active train N = {n} [ms]", t["wall_ms"], "")
            row(f"  ÷ N = 1 (loop alone: {t['loop_ratio_to_n1']:.2f}) [×]", t["wall_ratio_to_n1"],
                "", TARGETS["train5_ratio_to_train1"] * int(n) / 5)
    if "cli_warm_s" in r:
        row("trailersim paper, warm, with figures [s]", r["cli_warm_s"], "", TARGETS["cli_warm_s"])
        row("trailersim paper, cold (compilation) [s]", r["cli_cold_s"], "")
    if "cold_start_s" in r:
        row("trailersim paper --no-figures, cold [s]", r["cold_start_s"], "")
        row("trailersim paper --no-figures, warm [s]", r["warm_start_s"], "")
        row("  cold ÷ warm [×]", r["cold_to_warm_start"], "", TARGETS["cold_to_warm_start"])
    row(f"study of paper runs, runs/s ({r['batch']['workers']} processes)",
        r["batch_runs_per_s"], "")
    dk = r.get("study_runs_per_s", {}).get("dask", {})
    if "runs_per_s" in dk:
        row(f"  same through Dask LocalCluster ({dk['workers']} workers)", dk["runs_per_s"], "")
    mc = r.get("monte_carlo")
    if mc:
        n = mc["runs"]
        row(f"Monte Carlo, {n} paper runs, sweep --workers 2 [s]", mc["wall_s"], "",
            30.0 * n / 1000)
        row(f"  floor: {n} × simulate ({mc['simulate_ms']:.0f} ms) ÷ 2 [s]", mc["floor_s"], "")
        row("  sweep ÷ floor [×]", mc["ratio"], "", TARGETS["mc_ratio"])
    row("gym: 10,000 Tracking-v0 steps, CPU time [s]", r.get("gym_10k_steps_s"), "",
        TARGETS["gym_10k_steps_s"])
    row("  same, wall time [s]", r.get("gym_10k_steps_wall_s"), "")
    peers = r.get("peers", {})
    row("ours on the peers' steps, alone [µs]", peers.get("ours_isolated_us_median"), "")
    row("  same, interleaved with the peers [µs]", peers.get("ours_interleaved_us_median"), "")
    for name in ("cvxpy", "do_mpc"):
        p = peers.get(name)
        if not p:
            continue
        if p.get("available") is False:
            lines.append(f"  {name:44s} not measured: {p.get('reason', '')}")
            continue
        row(f"{name}: MPC step median, alone [µs]", p["mpc_step_us_median"], "")
        row(f"{name}: ratio to ours, both alone [×]", p["ratio_isolated"], "",
            TARGETS.get(f"ratio_isolated_{name}"), smaller=False)
        row(f"{name}: ratio to ours, interleaved [×]", p["ratio_interleaved"], "",
            TARGETS.get(f"ratio_interleaved_{name}"), smaller=False)
        lines.append(f"  {name + ': largest move difference':44s} {p['max_move_diff']:12.1e}")
    return "\n".join(lines)
