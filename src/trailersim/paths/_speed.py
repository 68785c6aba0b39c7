"""The smooth step shared by a route's curvature blends and its speed profile, and the speed
profile itself: arc length run as a function of time, stopping at the stops of a route.

The blend is the septic smooth step ``S(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7`` on ``[0, 1]``:
``S(0) = 0``, ``S(1) = 1``, its first three derivatives vanish at both ends (so a quantity blended
by it is C3 where it joins a constant one), ``max S' = S'(1/2) = 35/16`` and ``integral S = 1/2``.

A *run* is a stretch of route between two stops (the route's ends, when it stops there, and its
cusps). On a run of length ``L`` the speed rises as ``v = V S(tau / T)`` over ``T = (35/16) V / a``
(so that ``|dv/dt| <= a``, reached at mid-ramp) covering ``V T / 2`` of arc length, cruises at
``V``, and falls back mirror-wise; a run too short for both ramps at the cruising speed ``V`` runs
at the peak ``V' = sqrt(16 a L / 35) < V`` without cruising. ``v ∈ C3`` (so the arc length is C4 in
time); near a stop ``v ~ tau^4`` and the distance from it ``~ |tau|^5``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import Polynomial

from trailersim.errors import PathError

__all__: list[str] = []

#: The septic smooth step and its derivatives 0..3, and its integral from 0.
_S = [Polynomial([0, 0, 0, 0, 35, -84, 70, -20])]
for _ in range(3):
    _S.append(_S[-1].deriv())
_S_INT = _S[0].integ()
#: max S' (at x = 1/2): a ramp of duration T to speed V has peak acceleration _S1_MAX V / T.
S1_MAX = 35.0 / 16.0


#: Their coefficients, lowest order first: a Polynomial's call costs some 30 µs of bookkeeping
#: around the few products (a route evaluated point by point makes it the bulk of the time).
_COEFS = [tuple(float(c) for c in p.coef) for p in _S]
_COEFS_INT = tuple(float(c) for c in _S_INT.coef)


def smooth_step(x: np.ndarray, order: int) -> np.ndarray:
    """The ``order``-th derivative of the smooth step S at ``x`` in [0, 1] (order -1: its
    integral from 0): Horner's scheme in the order of ``numpy.polynomial.polynomial.polyval``,
    so the values are the Polynomial's to the last bit."""
    c = _COEFS_INT if order < 0 else _COEFS[order]
    r = c[-1] + x * 0.0
    for a in c[-2::-1]:
        r = a + r * x
    return r


class SpeedProfile:
    """Arc length ``s(t)`` [m] and its time derivatives 1..4 along a route of ``length`` [m].

    Parameters
    ----------
    length : float
        Route length [m].
    stops : sequence of float
        Arc lengths of the cusps, increasing, strictly inside ``(0, length)`` [m].
    speed : float
        Cruising speed [m/s].
    accel_limit : float
        Bound on ``|dv/dt|`` [m/s^2].
    stop_at_ends : bool
        Start from rest at ``s = 0`` and stop at ``s = length``; otherwise start and end at
        ``speed`` (then before ``t = 0`` and after the end, ``s`` continues at ``speed``).

    Raises
    ------
    PathError
        When a run with a flying end is too short to reach its stop from ``speed`` within
        ``accel_limit``.
    """

    def __init__(self, length, stops, speed, accel_limit, stop_at_ends) -> None:
        self.speed, self.flying = float(speed), not stop_at_ends
        bounds = [0.0, *stops, float(length)]
        ramp_t = S1_MAX * speed / accel_limit
        ramp_s = 0.5 * speed * ramp_t
        # phases: (t0, s0, kind, V, T); kind 0 cruise (T = its duration), +1 ramp up, -1 down
        phases, t = [], 0.0
        for k in range(len(bounds) - 1):
            s0, s1 = bounds[k], bounds[k + 1]
            run = s1 - s0
            up = k > 0 or stop_at_ends
            down = k < len(bounds) - 2 or stop_at_ends
            n_ramps = int(up) + int(down)
            if n_ramps == 2 and run < 2 * ramp_s:
                peak = math.sqrt(accel_limit * run / S1_MAX)
                ramp = S1_MAX * peak / accel_limit
                phases += [(t, s0, 1, peak, ramp), (t + ramp, s0 + 0.5 * run, -1, peak, ramp)]
                t += 2 * ramp
                continue
            if n_ramps == 1 and run < ramp_s:
                raise PathError(
                    f"Route: the stretch from s = {s0:.4g} m to the stop at s = {s1:.4g} m "
                    f"({run:.4g} m) is too short to stop from speed {speed:g} m/s within "
                    f"accel_limit {accel_limit:g} m/s^2 ({ramp_s:.4g} m needed); lengthen it, "
                    "lower speed or raise accel_limit"
                )
            s = s0
            if up:
                phases.append((t, s, 1, speed, ramp_t))
                t, s = t + ramp_t, s + ramp_s
            cruise = run - n_ramps * ramp_s
            phases.append((t, s, 0, speed, cruise / speed))
            t, s = t + cruise / speed, s + cruise
            if down:
                phases.append((t, s, -1, speed, ramp_t))
                t += ramp_t
        self.duration = t
        self.length = float(length)
        self._t0 = np.array([p[0] for p in phases])
        self._s0 = np.array([p[1] for p in phases])
        self._kind = np.array([p[2] for p in phases])
        self._v = np.array([p[3] for p in phases])
        self._T = np.array([p[4] for p in phases])
        #: times at which the route stops at its cusps, and at all its stops (the ends too if
        #: it stops there) [s]
        self.cusp_times = np.array([p[0] + p[4] for p in phases if p[2] == -1][:len(stops)])
        self.stop_times = np.array(
            [p[0] + p[4] for p in phases if p[2] == -1] if not stop_at_ends
            else [0.0] + [p[0] + p[4] for p in phases if p[2] == -1]
        )

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """``[s, s', s'', s''', s'''']`` at times ``t`` (1-D), shape ``(5, t.size)``."""
        out = np.zeros((5, t.size))
        j = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, self._t0.size - 1)
        tau = t - self._t0[j]
        kind, v, T, s0 = self._kind[j], self._v[j], self._T[j], self._s0[j]
        before, after = t < 0.0, t > self.duration
        cruise = (kind == 0) & ~before & ~after
        out[0, cruise] = s0[cruise] + v[cruise] * tau[cruise]
        out[1, cruise] = v[cruise]
        for sign in (1, -1):
            m = (kind == sign) & ~before & ~after
            if not np.any(m):
                continue
            x = tau[m] / T[m]
            vm, Tm = v[m], T[m]
            if sign == 1:
                out[0, m] = s0[m] + vm * Tm * smooth_step(x, -1)
                for k in range(1, 5):
                    out[k, m] = vm * smooth_step(x, k - 1) / Tm ** (k - 1)
            else:  # mirror: v = V S(1 - x), s = s_end - V T Sint(1 - x)
                xr = 1.0 - x
                out[0, m] = s0[m] + 0.5 * vm * Tm - vm * Tm * smooth_step(xr, -1)
                for k in range(1, 5):
                    out[k, m] = (-1) ** (k - 1) * vm * smooth_step(xr, k - 1) / Tm ** (k - 1)
        v_end = self.speed if self.flying else 0.0
        out[0, before] = v_end * t[before]
        out[1, before] = v_end
        out[0, after] = self.length + v_end * (t[after] - self.duration)
        out[1, after] = v_end
        return out
