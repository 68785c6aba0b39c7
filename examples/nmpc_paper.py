"""The paper's experiment with the nonlinear MPC in the MPC's place, beside the paper's controller.

Both run examples/paper.toml (the lotus, 80 s, eq. 47 unknown to the controller) under the paper's
sliding-mode torque layer; only the posture controller differs (docs/nmpc.md).

    pip install '.[nmpc]'
    python examples/nmpc_paper.py                   # active vehicle, a table
    python examples/nmpc_paper.py --vehicle passive

The paper's cascade runs on the fast engine; the NMPC's through the generic loop
(``ts.simulate(..., controller=...)``), about 10 s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import trailersim as ts
from trailersim.control.nmpc import NonlinearMPC
from trailersim.files import load_scenario

PAPER_TOML = Path(__file__).with_name("paper.toml")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="active", help="active (default) or passive")
    args = ap.parse_args()
    scenario = load_scenario(PAPER_TOML).replace(vehicle=args.vehicle)
    controllers = {
        "paper (MPC + SMC)": None,
        "NMPC + SMC": ts.Cascade(NonlinearMPC(), ts.SlidingModeTorque()),
    }
    print(f"{'controller':18s} {'engine':>9s} {'status':>7s} {'ef':>7s} {'er':>7s} {'em':>7s} "
          f"{'peak |τ| [N m]':>20s} {'solve med/p99 [ms]':>19s} {'wall [s]':>8s}")
    for name, ctrl in controllers.items():
        t0 = time.perf_counter()
        res = ts.simulate(scenario, controller=ctrl)
        wall = time.perf_counter() - t0
        m = res.metrics()
        iae, qp = m["iae"], m["qp"]
        peak = " ".join(f"{x:.2f}" for x in m["peak_torque_Nm"])
        solve = f"{qp['median_solve_us'] / 1e3:.3f} / {qp['p99_solve_us'] / 1e3:.3f}"
        print(f"{name:18s} {res.engine:>9s} {res.status:>7s} {iae['ef']:7.2f} {iae['er']:7.2f} "
              f"{iae['em']:7.2f} {peak:>20s} {solve:>19s} {wall:8.1f}")
        if ctrl is not None:
            it = res.info["qp_iterations"]
            print(f"{'':18s} NLP iterations median {np.median(it):g}, max {it.max()}; "
                  f"failures {qp['failures']} of {qp['solves']}; solver "
                  f"{ctrl.posture.problem.solver_name}, tol {ctrl.posture.settings.tol:g}")


if __name__ == "__main__":
    main()
