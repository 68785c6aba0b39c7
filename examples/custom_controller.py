"""A tracking law of your own, through the controller protocol, beside the paper's controller.

Kanayama's kinematic tracking law (Kanayama, Kimura, Miyazaki, Noguchi, "A stable tracking
control method for an autonomous mobile robot", ICRA 1990) steers the tractor; the hitch motor
turns the trailer towards its reference heading. It is a velocity-output controller: the
scenario's torque layer (the paper's sliding-mode law) tracks its commands, exactly as it tracks
the MPC's in the paper's cascade.

    python examples/custom_controller.py            # lotus, 80 s, both controllers, a table

A controller is any object with ``rate``, ``output``, ``reset(scenario)`` and ``step(obs)``
(see ``trailersim.control.base``); nothing else is needed.
"""

from __future__ import annotations

import numpy as np

import trailersim as ts
from trailersim.control.kanayama import Kanayama  # read it: a controller is just this

__all__ = ["Kanayama", "main"]


def main() -> None:
    scenario = ts.Scenario.paper()
    runs = {
        "paper (MPC + SMC)": ts.simulate(scenario),
        "Kanayama + SMC": ts.simulate(scenario, controller=Kanayama()),
    }
    print(f"{'controller':22s} {'engine':>9s} {'status':>7s} {'ef (IAE)':>9s} {'er (IAE)':>9s} "
          f"{'swept [cm]':>10s} {'final |P err| [mm]':>18s}")
    for name, res in runs.items():
        m = res.metrics()
        fin = 1000 * float(np.hypot(*(res.q[-1, :2] - res.q_ref[-1, :2])))
        print(f"{name:22s} {res.engine:>9s} {res.status:>7s} {m['iae']['ef']:9.2f} "
              f"{m['iae']['er']:9.2f} {100 * m['swept_path_width_m']:10.2f} {fin:18.2f}")


if __name__ == "__main__":
    main()
