"""Helpers shared by several test modules (imported as ``_helpers``: pytest puts tests/ on the
path)."""

from __future__ import annotations


def leaf_paths(obj, prefix=()):
    """Every key path of a nested dict/list (the places a file's author can write a value)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield prefix + (k,)
            yield from leaf_paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield prefix + (i,)
            yield from leaf_paths(v, prefix + (i,))


def study_dict(axes: list[dict], base: dict, mode: str = "grid", report: dict | None = None,
               **sweep) -> dict:
    """The content of a study file: ``base`` swept over ``axes``."""
    data = {"name": "t", "base": dict(base), "sweep": {"mode": mode, "axis": axes, **sweep}}
    if report is not None:
        data["report"] = report
    return data


def check_compiled_qp_build(model, seed: int, draws: int) -> None:
    """The compiled QP build of ``LTVMPC(fast=True)`` equals the NumPy ``build_qp`` (and
    both give the same move) at ``draws`` random errors, moves and reference speeds."""
    import numpy as np

    from trailersim.control.mpc import LTVMPC, MPCSettings

    rng = np.random.default_rng(seed)
    fast = LTVMPC(MPCSettings(), model=model, fast=True)
    ref = LTVMPC(MPCSettings(), model=model)
    for _ in range(draws):
        qe = rng.normal(size=fast.n) * 0.3
        up = rng.uniform(-0.5, 0.5, fast.m)
        vr, w1r = rng.uniform(0.02, 0.5), rng.uniform(-1, 1)
        a, b = fast.step(qe, up, vr, w1r), ref.step(qe, up, vr, w1r)
        Hz, fz, lb, ub, A, bl, bu = ref.build_qp(qe, up, vr, w1r)
        np.testing.assert_allclose(fast._H, Hz, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast._f, fz, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast._A, A)
        np.testing.assert_allclose(fast._bl_all, np.concatenate([lb, bl]))
        np.testing.assert_allclose(fast._bu_all, np.concatenate([ub, bu]))
        np.testing.assert_allclose(a.dubar, b.dubar, atol=1e-10)


#: Run ``trailersim`` with ``simulate`` wrapped to print ``trailersim-test: simulating N`` on
#: stderr once the N-th simulation of the process is inside its loop (its first progress report
#: past t = 0, after about 0.5 s of wall time): the moment :func:`interrupt_cli` sends SIGINT.
_MARKED_CLI = """
import sys
import trailersim.sim as _sim
_real, _count = _sim.simulate, [0]
def simulate(scenario, *args, progress=None, **kw):
    _count[0] += 1
    n, told = _count[0], []
    def marked(t, total):
        if t > 0 and not told:
            told.append(1)
            print(f"trailersim-test: simulating {n}", file=sys.stderr, flush=True)
        if progress is not None:
            progress(t, total)
    return _real(scenario, *args, progress=marked, **kw)
_sim.simulate = simulate
from trailersim.cli import main
main(sys.argv[1:], prog_name="trailersim")
"""


def interrupt_cli(args, simulation: int, cwd=None, timeout: float = 120.0):
    """Run ``trailersim ARGS`` in a subprocess and send it SIGINT while its ``simulation``-th
    simulation runs (1 = the first); ``(returncode, stdout, stderr)``, bounded by ``timeout``
    seconds. The marker lines are removed from stderr."""
    import os
    import signal
    import subprocess
    import sys
    import threading
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src), "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-c", _MARKED_CLI, *map(str, args)], env=env,
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    marker = f"trailersim-test: simulating {simulation}\n"
    lines, seen = [], threading.Event()

    def read_stderr():
        for line in proc.stderr:
            lines.append(line)
            if line == marker:
                seen.set()

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        if not seen.wait(timeout):
            raise AssertionError(f"simulation {simulation} never started: {''.join(lines)}")
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout)  # (its stdout, a table at most, fits in the pipe)
        out = proc.stdout.read()
        reader.join(timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = "".join(ln for ln in lines if not ln.startswith("trailersim-test: "))
    return proc.returncode, out, err
