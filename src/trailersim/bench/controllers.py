"""Controllers on one engine: every kind's 80-s lotus beside the paper's cascade, in one run.

What the one compiled engine promises, measured as ratios in the same process (these machines
differ 2–4× in absolute speed, the ratios much less):

- ``dob_ratio``: the ``dob`` kind (observer torque layer, limit-aware MPC, predictor) ÷ the
  paper's cascade, loop compute time;
- ``user_law_ratio``: a user's 10 Hz velocity law (Kanayama et al. 1990) over the paper's SMC ÷
  the paper's cascade, the law's own time (measured around its ``step``) taken out;
- ``nmpc_solver_share``: the share of an ``nmpc`` run's loop time spent in its NLP solves;
- ``dob_reference_ratio``: a 10-s ``dob`` run in the readable loop ÷ on the compiled engine
  (what the compiled torque layer buys; ``reference=False`` leaves it out).

Each run is repeated ``repeats`` times, the kinds interleaved (the same load for all), and the
medians are reported.
"""

from __future__ import annotations

import time

import numpy as np

from trailersim.control.kanayama import Kanayama

__all__ = ["controller_runs", "TimedLaw"]


class TimedLaw(Kanayama):
    """A user's velocity law (:class:`~trailersim.control.kanayama.Kanayama`) at 10 Hz, timing
    its own ``step`` (``own_time`` [s], summed since ``reset``)."""

    def __init__(self):
        super().__init__(rate=0.1)

    def reset(self, scenario):
        super().reset(scenario)
        self.own_time = 0.0

    def step(self, obs):
        t0 = time.perf_counter()
        out = super().step(obs)
        self.own_time += time.perf_counter() - t0
        return out


def controller_runs(repeats: int = 3, nmpc: bool = True, reference: bool = True) -> dict:
    """The 80-s lotus (the paper's active run) under each controller (module docstring)."""
    from trailersim.control.registry import ControllerSpec
    from trailersim.sim import Scenario, simulate

    base = Scenario.paper()
    runs = {"paper": lambda: simulate(base),
            "dob": lambda: simulate(base.replace(controller=ControllerSpec("dob")))}
    law = TimedLaw()
    runs["user_law"] = lambda: simulate(base, law)
    if nmpc:
        try:
            import casadi  # noqa: F401
        except ImportError:
            nmpc = False
        else:
            runs["nmpc"] = lambda: simulate(base.replace(controller=ControllerSpec("nmpc")))
    for fn in runs.values():  # compile, build the NLP once: untimed
        fn()
    loop = {k: [] for k in runs}
    own, solver = [], []
    for _ in range(repeats):
        for k, fn in runs.items():
            res = fn()
            if not res.ok:
                raise RuntimeError(f"controller bench: {k} ended {res.status}: {res.message}")
            loop[k].append(res.compute_time)
            if k == "user_law":
                own.append(law.own_time)
            if k == "nmpc":
                solver.append(float(np.nansum(res.info["qp_solve_time"])) / res.compute_time)
    med = {k: float(np.median(v)) for k, v in loop.items()}
    out = {"loop_ms": {k: v * 1e3 for k, v in med.items()}, "engine": res.engine,
           "repeats": repeats,
           "dob_ratio": med["dob"] / med["paper"],
           "user_law_own_ms": float(np.median(own)) * 1e3,
           "user_law_ratio": (med["user_law"] - float(np.median(own))) / med["paper"]}
    if nmpc:
        out["nmpc_solver_share"] = float(np.median(solver))
    if reference:
        short = base.replace(duration=10.0, controller=ControllerSpec("dob"))
        fast = min(simulate(short).compute_time for _ in range(repeats))
        ref = simulate(short, engine="reference")
        out["dob_reference_ms"] = ref.compute_time * 1e3
        out["dob_reference_ratio"] = ref.compute_time / fast
    return out
