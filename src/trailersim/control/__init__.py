"""The two levels of the paper's controller (Fig. 4): the LTV-MPC and the sliding-mode law (the
controllers of the protocol that run them are in :mod:`trailersim.control.cascade`); and
:class:`PolicyController`, any callable ``obs -> action`` as a controller of the protocol."""

from __future__ import annotations

from trailersim._renamed import old_name
from trailersim.control.mpc import LTVMPC, MPCSettings, MPCStep
from trailersim.control.policy import PolicyController
from trailersim.control.smc import SlidingModeLaw, SMCSettings

__all__ = ["LTVMPC", "MPCSettings", "MPCStep", "PolicyController", "SlidingModeLaw",
           "SMCSettings"]


def __getattr__(name: str):
    return old_name(__name__, globals(), name)  # the old class names, deprecated
