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
#: past t = 0) and then wait there (a fast run would otherwise end before the signal lands), and
#: the animation's frames wrapped to print ``trailersim-test: frame N`` before the N-th is
#: drawn, and its GIF's ffmpeg to print ``trailersim-test: gif`` when it starts (reading the
#: MP4 in real time, so that it lasts): the moments :func:`interrupt_cli` sends SIGINT at.
_MARKED_CLI = """
import os
import sys
import time
import trailersim.plotting.animation as _animation
import trailersim.sim as _sim
_real, _count = _sim.simulate, [0]
_awaited = int(os.environ.get("TRAILERSIM_TEST_SIMULATION", "0"))
def simulate(scenario, *args, progress=None, **kw):
    _count[0] += 1
    n, told = _count[0], []
    def marked(t, total):
        if t > 0 and not told:
            told.append(1)
            print(f"trailersim-test: simulating {n}", file=sys.stderr, flush=True)
            if n == _awaited:
                time.sleep(30)  # inside the run's loop, until the signal
        if progress is not None:
            progress(t, total)
    return _real(scenario, *args, progress=marked, **kw)
_sim.simulate = simulate
_frame, _frames = _animation._Scene.frame, [0]
def frame(self, t):
    _frames[0] += 1
    print(f"trailersim-test: frame {_frames[0]}", file=sys.stderr, flush=True)
    return _frame(self, t)
_animation._Scene.frame = frame
_run = _animation._run_interruptibly
def run_gif(cmd):
    print("trailersim-test: gif", file=sys.stderr, flush=True)
    return _run([cmd[0], "-re", *cmd[1:]])  # (its input read in real time: the phase lasts)
_animation._run_interruptibly = run_gif
from trailersim.cli import main
main(sys.argv[1:], prog_name="trailersim")
"""


def interrupt_cli(args, simulation: int | None = None, cwd=None, timeout: float = 120.0, *,
                  frame: int | None = None, gif: bool = False, when=None, group: bool = False):
    """Run ``trailersim ARGS`` in a subprocess and send it SIGINT at one moment: while its
    ``simulation``-th simulation runs (1 = the first), before its ``frame``-th animation frame
    is drawn, while its GIF is made (``gif``), or once ``when()`` (polled every 20 ms) is
    true. ``group``: to every process of
    its group (the command in a session of its own), as Ctrl-C in a terminal does, its ffmpeg
    and worker processes included; else to the command alone. ``(returncode, stdout, stderr)``,
    bounded by ``timeout`` seconds. The marker lines are removed from stderr."""
    import contextlib
    import os
    import signal
    import subprocess
    import sys
    import threading
    import time
    from pathlib import Path

    if sum(x is not None for x in (simulation, frame, when)) + gif != 1:
        raise ValueError("give one of simulation, frame, gif, when")
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src), "MPLBACKEND": "Agg",
           # the simulation that waits for the signal (the others run through)
           "TRAILERSIM_TEST_SIMULATION": str(simulation or 0)}
    proc = subprocess.Popen([sys.executable, "-c", _MARKED_CLI, *map(str, args)], env=env,
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=group)
    marker = (f"trailersim-test: simulating {simulation}\n" if simulation is not None
              else "trailersim-test: gif\n" if gif else f"trailersim-test: frame {frame}\n")
    lines, seen = [], threading.Event()

    def read_stderr():
        for line in proc.stderr:
            lines.append(line)
            if line == marker:
                seen.set()

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        if when is None:
            ready = seen.wait(timeout)
        else:
            deadline = time.monotonic() + timeout
            while not (ready := when()) and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
        if not ready or proc.poll() is not None:
            raise AssertionError(f"the moment never came (exit {proc.poll()}): {''.join(lines)}")
        if group:
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGINT)
        proc.wait(timeout)  # (its stdout, a table at most, fits in the pipe)
        out = proc.stdout.read()
        reader.join(timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if group:  # what the command left of its group (none, if it ended its children)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
    err = "".join(ln for ln in lines if not ln.startswith("trailersim-test: "))
    return proc.returncode, out, err


# -- the system's headless Chromium (Debian's chromium and chromium-driver, driven by Selenium with
# explicit paths, so that nothing is looked up or downloaded) --------------------------------------

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


def require_chromium() -> None:
    """At a browser test module's import: skip it where headless Chromium or Selenium is not
    installed; in CI (``CI=true``) fail instead, since .ci/run installs them."""
    import os
    from pathlib import Path

    import pytest

    ci = os.environ.get("CI") == "true"
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        if ci:
            raise RuntimeError("CI: /usr/bin/chromium and /usr/bin/chromedriver are required "
                               "(apt-get install chromium chromium-driver; .ci/run does it)")
        pytest.skip("headless Chromium is not installed (apt-get install chromium "
                    "chromium-driver)", allow_module_level=True)
    if ci:
        import selenium.webdriver  # noqa: F401  (in the test extra: required in CI)
    else:
        pytest.importorskip("selenium.webdriver")


def headless_chromium(window: str, *arguments: str, prefs: dict | None = None):
    """A Selenium driver of the system's headless Chromium with the window size ``window``
    (``"W,H"``), the extra command-line ``arguments``, the browser's console log kept, and the
    Chromium ``prefs`` given."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={window}", "--hide-scrollbars", *arguments):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    if prefs:
        options.add_experimental_option("prefs", prefs)
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(30)
    return driver
