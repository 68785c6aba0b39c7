"""The two-level controller of the paper (Fig. 4): MPC posture and SMC torque controllers; and
:class:`PolicyController`, any callable ``obs -> action`` as a controller of the protocol."""

from __future__ import annotations

from trailersim.control.mpc import MPCController, MPCSettings, MPCStep
from trailersim.control.policy import PolicyController
from trailersim.control.smc import SMCController, SMCSettings

__all__ = ["MPCController", "MPCSettings", "MPCStep", "PolicyController", "SMCController",
           "SMCSettings"]
