"""The two-level controller of the paper (Fig. 4): MPC posture and SMC torque controllers."""

from __future__ import annotations

from trailersim.control.mpc import MPCController, MPCSettings, MPCStep
from trailersim.control.smc import SMCController, SMCSettings

__all__ = ["MPCController", "MPCSettings", "MPCStep", "SMCController", "SMCSettings"]
