"""A reversing controller for the passive trailer: hitch-angle stabilisation under path tracking.

Reversing, a passive on-axle trailer obeys ``θ̇ = (v/d) sin β`` with the hitch angle
``β = φ − θ`` and ``v < 0``, so ``β̇ = w1 − (v/d) sin β`` is unstable about any equilibrium
(linearised, ``δβ̇ = −(v/d) cos β δβ`` with ``−v/d > 0``): a controller that steers the tractor
only (the paper's MPC, docs/model.md §10.5) lets the trailer jackknife. :class:`HitchCascade`
stabilises it with the cascade of Evestedt, Ljungqvist and Axehill (2016), adapted to the
differential-drive tractor, whose yaw rate ``w1`` is an input:

1. **Path tracking of the trailer** (outer loop, an LQ controller in the trailer's arc length).
   The trailer axle K moves along θ at ``v2 = v cos β`` like a unicycle; a passive trailer on
   the path has the path's heading at K (not the chord angle θr of the same-path reference,
   which a passive hitch cannot hold, docs/model.md §11.5). So K is projected on the path of P,
   ``P(s_K)`` with ``(K − P(s_K)) · P'(s_K) = 0`` (:class:`PathFoot`: in the run between
   cusps being driven, within 3 d of arc length of P), whose heading ``θp`` (the tangent, + π where
   the path is in reverse gear) and curvature as the vehicle sees it, ``c = w1/v`` (the signed
   curvature times the gear at s_K), give the lateral error ``e_y`` and the heading error
   ``e_θ = θ − θp``. Per metre ``ℓ`` travelled by K (``σ = sign v2``)::

       de_y/dℓ = σ e_θ,   de_θ/dℓ = κ_u = (θ̇ − c v2) / |v2|

   and the LQ gain ``K`` of ``(A = [[0, σ], [0, 0]], B = [0, 1]ᵀ, Q = diag(q_lateral,
   q_heading), R = 1)`` gives the trailer yaw rate ``θ̇_des = c v2 − |v2| K [e_y, e_θ]``, i.e.
   the hitch angle ``β_des = arcsin(d θ̇_des / v)``, limited to ``|β_des| ≤ hitch_max``.
2. **Hitch-angle stabilisation** (inner loop, the scalar LQ controller of the linearised hitch
   dynamics ``δβ̇ = a δβ + δw1``, ``a = −(v/d) cos β_des``)::

       w1 = (v/d) sin β_des − k_β (β − β_des),   k_β = a + √(a² + q_hitch)

   (the Riccati solution with unit input weight), which is stable for either sign of v.
   With ``hitch_rate_feedforward`` the rate of β_des (its backward difference between two
   calls in the same gear) is added to w1, so the loop follows a hitch angle that changes along
   the path (a corner's curvature blend) without the lag of a proportional loop (measured on a
   planned passive route whose hitch ramps from 0 to 45° over 0.2 m of the trailer's travel, the
   bay reversal's: without it P ended 3.4 cm and 7.4° from the goal, with it 3.1 mm and 0.02°;
   docs/planning.md §6).
3. **Speed**: the trailer's longitudinal error ``e_x`` from its time reference ``K_r`` (along
   θr) is removed by ``v2_des = vr cos βr − k_speed e_x``, ``v = v2_des / cos β``
   (``|cos β| ≥ 0.3``).

The output is the desired velocities ``[v, w1]`` (``output = "velocity"``), tracked by the
scenario's sliding-mode torque layer (eq. 33) as the paper's SMC tracks its MPC. It works forwards
too (σ = +1), but is meant for reverse gear.

**On the active vehicle** (its hitch motor makes θ̇ = w2 an input, u = [v, w1, w2]) the same
cascade drives the trailer *as a passive axle would move*: the output is ``[v, w1, w2]`` with
``w2 = v sin(φ − θ) / d``, the passive model's own trailer yaw rate
(:meth:`~trailersim.model.PassiveVehicle.trailer_yaw_rate`, docs/model.md §2) at the measured
configuration and the commanded v. Then K moves along θ with no lateral slip
(K̇ · n_θ = v sin(φ − θ) − d θ̇ = 0) and the vehicle's kinematics are the passive vehicle's, so
everything above — the error model, both loops and their gains — holds unchanged. This is what a
trailer route plans (docs/planning.md §2: K on the route, P placed by the passive trailer's flat
output); a law that used w2 to turn θ independently of β would let K slip sideways off the
planned configurations, and would need its own error model and tuning. What the active vehicle
gains is not a better trailer loop but the trailer-first manoeuvres of the passive lattice
(docs/planning.md §8). The paper's cascade remains its controller for every other route.

References
----------
.. [1] O. Evestedt, O. Ljungqvist, D. Axehill, "Path tracking and stabilization for a reversing
   general 2-trailer configuration using a cascaded control approach", IEEE Intelligent Vehicles
   Symposium (IV), 2016, pp. 1156–1161, doi:10.1109/IVS.2016.7535535.
.. [2] Liu, Yue, Guo, Zhang, European Journal of Control (2020), eqs. 12–16 (the reference
   trailer pose), eq. 33 (the torque layer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from trailersim._validate import checked_replace, finite_real
from trailersim.control.base import Observation
from trailersim.errors import SettingsError
from trailersim.model import PassiveVehicle, wrap_angle

__all__ = ["HitchCascade", "HitchCascadeSettings", "PathFoot"]

_COS_BETA_MIN = 0.3  # the division v = v2 / cos β is kept finite


@dataclass(frozen=True)
class HitchCascadeSettings:
    """Weights and limits of :class:`HitchCascade` (``ℓ``: the trailer's arc length).

    Attributes
    ----------
    q_lateral : float
        LQ weight on the trailer's lateral error e_y [1/m⁴] (default 16: the error decays
        over about half a metre of the trailer's travel).
    q_heading : float
        LQ weight on the trailer's heading error e_θ [1/(rad² m²)] (default 1).
    q_hitch : float
        LQ weight of the inner loop on the hitch-angle error [1/s²] (default 4: with unit input
        weight, ``k_β ≈ 2 /s`` above the open-loop instability ``|v|/d``).
    hitch_max : float
        Limit on the commanded hitch angle |β_des| [rad], in (0, π/2) (default 0.8, 46°).
    k_speed : float
        Gain on the trailer's longitudinal error [1/s] (default 0.5).
    rate : float
        Call period [s] (default 0.01), a multiple of the plant step.
    hitch_rate_feedforward : bool
        Add the rate of the desired hitch angle to the inner loop's yaw rate (default False:
        the figures of docs/reversing.md are without it; a planned passive route turns it on).
    """

    q_lateral: float = 16.0
    q_heading: float = 1.0
    q_hitch: float = 4.0
    hitch_max: float = 0.8
    k_speed: float = 0.5
    rate: float = 0.01
    hitch_rate_feedforward: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.hitch_rate_feedforward, (bool, np.bool_)):
            raise SettingsError(
                f"HitchCascadeSettings.hitch_rate_feedforward = "
                f"{self.hitch_rate_feedforward!r} is invalid: give true or false")
        object.__setattr__(self, "hitch_rate_feedforward", bool(self.hitch_rate_feedforward))
        for name in ("q_lateral", "q_heading", "q_hitch", "k_speed", "rate"):
            value = getattr(self, name)
            if not (finite_real(value) and value > 0):
                raise SettingsError(
                    f"HitchCascadeSettings.{name} = {value!r} is invalid: must be a finite "
                    "number > 0")
            object.__setattr__(self, name, float(value))
        h = self.hitch_max
        if not (finite_real(h) and 0 < h < math.pi / 2):
            raise SettingsError(
                f"HitchCascadeSettings.hitch_max = {h!r} is invalid: must be an angle in "
                "(0, π/2) rad")
        object.__setattr__(self, "hitch_max", float(h))

    def replace(self, **changes) -> HitchCascadeSettings:
        """A modified copy (validated); unknown fields are refused."""
        return checked_replace(self, changes)


def trailer_lq_gain(sigma: float, q_lateral: float, q_heading: float) -> np.ndarray:
    """The LQ gain ``K`` (shape (2,)) of the trailer's error model in its arc length,
    ``d[e_y, e_θ]/ds = [[0, σ], [0, 0]] [e_y, e_θ] + [0, 1]ᵀ κ_u``, ``κ_u = −K [e_y, e_θ]``."""
    A = np.array([[0.0, sigma], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    P = scipy.linalg.solve_continuous_are(A, B, np.diag([q_lateral, q_heading]), np.eye(1))
    return (B.T @ P)[0]


class HitchCascade:
    """The reversing cascade for the passive trailer (Evestedt, Ljungqvist, Axehill 2016).

    Parameters
    ----------
    settings : HitchCascadeSettings, optional
        Weights and limits (the defaults above).

    Notes
    -----
    ``output = "velocity"``, ``rate = settings.rate``. :meth:`info` records, per call,
    ``t_hitch``, ``hitch_desired`` (β_des [rad]), ``trailer_error`` (``[e_x, e_y, e_θ]``
    [m, m, rad]) and ``foot_time`` (the path time s_K of K's foot [s]). The output is
    ``[v, w1]`` for the passive trailer; for a vehicle whose trailer is steered (the active one)
    it is ``[v, w1, w2]``, the trailer commanded as a passive axle moves (the module's text).
    Trains are refused in ``reset``.

    References
    ----------
    .. [1] Evestedt, Ljungqvist, Axehill, IEEE IV 2016, doi:10.1109/IVS.2016.7535535.

    Examples
    --------
    >>> import trailersim as ts
    >>> line = ts.paths.StraightLine(speed=0.12).backwards()
    >>> sc = ts.Scenario.paper(vehicle="passive", path=line, duration=12.0)
    >>> ts.simulate(sc).status, ts.simulate(sc, controller=HitchCascade()).status
    ('jackknifed', 'ok')
    """

    output = "velocity"

    def __init__(self, settings: HitchCascadeSettings | None = None) -> None:
        self.settings = settings if settings is not None else HitchCascadeSettings()
        if not isinstance(self.settings, HitchCascadeSettings):
            raise SettingsError(
                f"HitchCascade settings = {settings!r} is invalid: give HitchCascadeSettings")
        self.rate = self.settings.rate

    def reset(self, scenario) -> None:
        model = scenario.make_vehicle(scenario.controller_params())
        if model.n_trailers != 1 or model.n_u != (3 if model.steered_trailer else 2):
            raise SettingsError(
                f"HitchCascade is for one trailer, passive (inputs [v, w1]) or steered as a "
                f"passive axle (inputs [v, w1, w2]); the vehicle {scenario.vehicle_name!r} "
                f"has {model.n_trailers} trailers and inputs {list(model.input_names)}: use "
                "the paper's controller")
        self.d = float(scenario.params.d)
        # the steered trailer is commanded as the passive model moves its trailer
        self._passive = PassiveVehicle(scenario.params) if model.steered_trailer else None
        s = self.settings
        self._gains = {sg: trailer_lq_gain(sg, s.q_lateral, s.q_heading) for sg in (-1.0, 1.0)}
        self._rec: list[tuple[float, float, float, float, float, float]] = []
        self._foot: PathFoot | None = None  # built at the first step, from the reference
        self._last: tuple[float, float, float] | None = None  # (t, β_des, σ) of the last call

    def step(self, obs: Observation) -> np.ndarray:
        s, d = self.settings, self.d
        # the reference at t as the loop sampled it (eqs. 10-16): φr, θr, vr and K_r
        r_phi, r_theta = float(obs.ref.q[2]), float(obs.ref.q[3])
        r_v = float(obs.ref.u[0])
        r_x2, r_y2 = (float(v) for v in obs.ref.trailer)
        x, y, phi, theta = (float(v) for v in obs.q[:4])
        x2, y2 = x - d * math.cos(theta), y - d * math.sin(theta)
        ct, st = math.cos(r_theta), math.sin(r_theta)
        ex = ct * (x2 - r_x2) + st * (y2 - r_y2)  # along θr, from the time reference K_r
        # K projected on the path of P (in the run being driven, near P and the last foot):
        # the path's heading θp and curvature κ there
        if self._foot is None:
            self._foot = PathFoot(obs.reference, window=3.0 * d)
        foot = self._foot
        s_K = foot.project(np.array([x2, y2]), obs.t)
        (px, py), (p1x, p1y), (p2x, p2y) = foot.local(s_K)
        speed2 = p1x * p1x + p1y * p1y
        # the gear at K's foot (that of the run being driven): heading and curvature as the
        # vehicle sees them there, c = w1 / v
        direction = getattr(foot.path, "direction", None)
        gear = 1.0 if direction is None else float(np.asarray(direction(s_K)))
        geometry = foot.geometry(s_K)
        if geometry is not None:  # the path's own heading and curvature (a Route's): also
            # where P stops, at a cusp or an end, and its time derivatives vanish
            theta_p, kappa = geometry
            c = gear * kappa
        else:
            c = gear * (p1x * p2y - p1y * p2x) / speed2**1.5
            theta_p = math.atan2(p1y, p1x) + (math.pi if gear < 0 else 0.0)
        cp, sp = math.cos(theta_p), math.sin(theta_p)
        ey = -sp * (x2 - px) + cp * (y2 - py)
        eth = wrap_angle(theta - theta_p)
        beta = wrap_angle(phi - theta)
        beta_r = wrap_angle(r_phi - r_theta)
        v2r = r_v * math.cos(beta_r)  # the reference trailer's speed along θr
        sigma = 1.0 if v2r >= 0 else -1.0
        # 3. speed: the trailer's longitudinal error, then v from v2 = v cos β
        v2 = v2r - s.k_speed * ex
        v = v2 / max(math.cos(beta), _COS_BETA_MIN)
        # 1. the trailer's path tracking (LQ in its arc length): θ̇_des, then β_des
        k = self._gains[sigma]
        theta_dot = c * v2 - abs(v2) * (k[0] * ey + k[1] * eth)
        lim = math.sin(s.hitch_max)
        z = d * theta_dot / v if abs(v) > 1e-9 else math.copysign(lim, theta_dot * sigma)
        beta_des = math.asin(min(max(z, -lim), lim))
        # 2. the hitch angle (scalar LQ of δβ̇ = a δβ + δw1)
        a = -(v / d) * math.cos(beta_des)
        k_beta = a + math.sqrt(a * a + s.q_hitch)
        w1 = (v / d) * math.sin(beta_des) - k_beta * wrap_angle(beta - beta_des)
        last, self._last = self._last, (obs.t, beta_des, sigma)
        if s.hitch_rate_feedforward and last is not None and last[2] == sigma \
                and obs.t > last[0]:
            w1 += (beta_des - last[1]) / (obs.t - last[0])
        self._rec.append((obs.t, beta_des, ex, ey, eth, s_K))
        if self._passive is not None:  # w2 = v sin(φ − θ) / d: K moves along θ, as planned
            w2 = float(self._passive.trailer_yaw_rate(obs.q[:4], (v, w1)))
            return np.array([v, w1, w2])
        return np.array([v, w1])

    def info(self) -> dict:
        rec = np.array(self._rec) if self._rec else np.empty((0, 6))
        return {"t_hitch": rec[:, 0], "hitch_desired": rec[:, 1], "trailer_error": rec[:, 2:5],
                "foot_time": rec[:, 5]}


class PathFoot:
    """The foot of a point K on the path of P: the path time ``s_K`` of the nearest point.

    Searched on a polyline of the path (vertices at most ``spacing`` apart, the path's time grid
    with the cusps inserted) and polished by one Newton step on ``(K − P(s)) · P'(s) = 0`` where
    that step stays on the segment found, restricted to

    - **the run being driven at t**: the stretch between the two cusps (or stopped ends,
      ``reference.cusp_times``) around t, where the gear is that of t. A route that comes back
      along itself passes its points once per run, and an end at rest has P' = 0 (to fourth
      order on a route): there a search in time alone cannot tell the legs apart or move at all;
    - **a window of arc length** ``window`` on either side of P(t) and of the previous foot.

    Beyond the ends of the run (K behind a start, ahead of an end) the foot is the run's end
    point: K is measured against the line tangent there.

    The path is evaluated once, at the polyline's vertices (its position and first two time
    derivatives, and a route's own heading and curvature): :meth:`local` and :meth:`geometry`
    interpolate them (the position by cubic Hermite interpolation, within h^4 |P''''| / 384 of
    the path for vertices h apart in time, the rest linearly), so a controller's call evaluates
    no path (a route's evaluation at one instant costs some 0.5 ms of NumPy overhead).

    Parameters
    ----------
    reference : ReferenceTrajectory
        Its ``path``, ``duration`` [s] and ``cusp_times`` [s].
    window : float
        Half width of the arc-length window [m] (HitchCascade: 3 d).
    spacing : float
        Largest vertex spacing of the polyline [m] (default 2 mm: the polyline is within
        κ spacing² / 8 of the path, 5e-7 m at κ = 1 /m).
    """

    #: Most vertices of the polyline (the spacing grows beyond).
    MAX_VERTICES = 400_000

    def __init__(self, reference, window: float, spacing: float = 2e-3) -> None:
        self.path = reference.path
        self.window = float(window)
        self.cusps = np.asarray(reference.cusp_times, dtype=float)
        T = float(reference.duration)
        probe = np.linspace(0.0, T, 2001)
        v_max = float(np.max(np.hypot(*self._evaluate(probe)[:, 1].T)))
        v_max = max(v_max, 1e-9)
        pad = [self._pad(0.0, -1.0, v_max), self._pad(T, 1.0, v_max)]
        t0, t1 = -pad[0], T + pad[1]
        dt = min(0.01, spacing / v_max)
        dt = max(dt, (t1 - t0) / self.MAX_VERTICES)
        t = np.linspace(t0, t1, int(math.ceil((t1 - t0) / dt)) + 1)
        self.t = np.unique(np.concatenate([t, self.cusps]))
        D = self._evaluate(self.t)
        self.p, self._v, self._a = D[:, 0], D[:, 1], D[:, 2]
        heading = getattr(self.path, "heading", None)
        curvature = getattr(self.path, "curvature", None)
        self._geometry = None
        if callable(heading) and callable(curvature):
            self._geometry = (np.asarray(heading(self.t), dtype=float),
                              np.asarray(curvature(self.t), dtype=float))
        self.S = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.p, axis=0).T))])
        self._S_prev: float | None = None

    def _evaluate(self, t) -> np.ndarray:
        return np.asarray(self.path.evaluate(np.asarray(t, dtype=float)), dtype=float)

    def _pad(self, end: float, side: float, v_max: float) -> float:
        """Time [s] beyond ``end`` over which P runs at least ``window`` of arc length (at most
        2**10 times the time at the top speed)."""
        tau = self.window / v_max
        for _ in range(10):
            p = self._evaluate(end + side * np.linspace(0.0, tau, 201))[:, 0]
            if np.sum(np.hypot(*np.diff(p, axis=0).T)) >= self.window:
                break
            tau *= 2.0
        return tau

    def _segment(self, s: float) -> tuple[int, float]:
        i = min(max(int(np.searchsorted(self.t, s, side="right")) - 1, 0), self.t.size - 2)
        return i, (s - self.t[i]) / (self.t[i + 1] - self.t[i])

    def local(self, s: float) -> np.ndarray:
        """The path's position and first two time derivatives at path time ``s``, shape (3, 2),
        interpolated between the vertices (see the class's text)."""
        i, lam = self._segment(s)
        h = self.t[i + 1] - self.t[i]
        l2, l3 = lam * lam, lam * lam * lam
        pos = ((2 * l3 - 3 * l2 + 1) * self.p[i] + (l3 - 2 * l2 + lam) * h * self._v[i]
               + (3 * l2 - 2 * l3) * self.p[i + 1] + (l3 - l2) * h * self._v[i + 1])
        vel = self._v[i] + lam * (self._v[i + 1] - self._v[i])
        acc = self._a[i] + lam * (self._a[i + 1] - self._a[i])
        return np.array([pos, vel, acc])

    def geometry(self, s: float) -> tuple[float, float] | None:
        """The path's own heading [rad] and signed curvature [1/m] at path time ``s``
        (interpolated), or None for a path without them."""
        if self._geometry is None:
            return None
        i, lam = self._segment(s)
        heading, curvature = self._geometry
        return (float(heading[i] + lam * (heading[i + 1] - heading[i])),
                float(curvature[i] + lam * (curvature[i + 1] - curvature[i])))

    def project(self, K: np.ndarray, t: float) -> float:
        """The path time ``s_K`` of K's foot at time ``t`` [s]."""
        t_, S = self.t, self.S
        run = int(np.searchsorted(self.cusps, t, side="right"))
        a = self.cusps[run - 1] if run > 0 else -np.inf
        b = self.cusps[run] if run < self.cusps.size else np.inf
        lo_run = int(np.searchsorted(t_, a, side="left"))
        hi_run = int(np.searchsorted(t_, b, side="right")) - 1
        S_P = float(np.interp(t, t_, S))
        S_lo = min(S_P, self._S_prev if self._S_prev is not None else S_P) - self.window
        S_hi = max(S_P, self._S_prev if self._S_prev is not None else S_P) + self.window
        lo = max(lo_run, int(np.searchsorted(S, S_lo, side="left")) - 1, 0)
        hi = min(hi_run, int(np.searchsorted(S, S_hi, side="right")), t_.size - 1)
        if hi <= lo:  # the window is narrower than one segment of the run
            lo, hi = max(min(lo, hi_run - 1), 0), max(min(lo, hi_run - 1), 0) + 1
        A, B = self.p[lo:hi], self.p[lo + 1: hi + 1]
        AB = B - A
        lam = np.einsum("ij,ij->i", K - A, AB) / np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-300)
        lam = np.clip(lam, 0.0, 1.0)
        dist2 = np.sum((A + lam[:, None] * AB - K) ** 2, axis=1)
        k = int(np.argmin(dist2))
        ta, tb = t_[lo + k], t_[lo + k + 1]
        s_K = float(ta + lam[k] * (tb - ta))
        D = self.local(s_K)
        r = K - D[0]
        g, gp = r @ D[1], r @ D[2] - D[1] @ D[1]
        if gp < 0 and ta <= s_K - g / gp <= tb:  # Newton's step towards the exact foot
            s_K -= g / gp
        self._S_prev = float(S[lo + k] + lam[k] * (S[lo + k + 1] - S[lo + k]))
        return s_K

