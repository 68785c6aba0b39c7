"""Kanayama's kinematic tracking law as a velocity-output controller of the protocol (Kanayama,
Kimura, Miyazaki, Noguchi, "A stable tracking control method for an autonomous mobile robot",
ICRA 1990) for the tractor, with a proportional law on the trailer's heading for the hitch motor.

It is also the model of a user's own controller: a class with ``rate``, ``output``,
``reset(scenario)`` and ``step(obs)`` (:mod:`trailersim.control.base`), nothing else
(examples/custom_controller.py runs it beside the paper's controller).
"""

from __future__ import annotations

import math

import numpy as np

from trailersim.model import wrap_angle

__all__ = ["Kanayama"]


class Kanayama:
    """Kanayama's law for the tractor, a proportional law for the trailer's heading.

    With the error in the tractor's frame ``[xe, ye] = R(−φ) (P_r − P)``, ``φe = φr − φ``:

        v  = vr cos φe + kx xe
        w1 = w1r + vr (ky ye + kφ sin φe)
        w2 = w2r + kθ (θr − θ)          (the hitch motor; omitted for a passive trailer)

    Parameters
    ----------
    kx : float
        Along-track gain [1/s].
    ky : float
        Cross-track gain [1/m²]; ``ky = kφ² / 4`` damps the linearised lateral error critically.
    kphi : float
        Heading gain [1/m].
    ktheta : float
        Trailer heading gain [1/s].
    rate : float
        Seconds between two commands (a multiple of the plant step).
    """

    output = "velocity"

    def __init__(self, kx=1.0, ky=25.0, kphi=10.0, ktheta=2.0, rate=0.01):
        self.kx, self.ky, self.kphi, self.ktheta, self.rate = kx, ky, kphi, ktheta, rate

    def reset(self, scenario):
        self.n_u = scenario.model.n_u  # 3 with the hitch motor, 2 for a passive trailer

    def step(self, obs):
        q, qr, ur = obs.q, obs.ref.q, obs.ref.u
        c, s = math.cos(q[2]), math.sin(q[2])
        dx, dy = qr[0] - q[0], qr[1] - q[1]
        xe, ye = c * dx + s * dy, -s * dx + c * dy
        ephi = wrap_angle(float(qr[2] - q[2]))
        vr, w1r = ur[0], ur[1]
        cmd = [vr * math.cos(ephi) + self.kx * xe,
               w1r + vr * (self.ky * ye + self.kphi * math.sin(ephi))]
        if self.n_u == 3:
            cmd.append(ur[2] + self.ktheta * wrap_angle(float(qr[3] - q[3])))
        return np.array(cmd)
