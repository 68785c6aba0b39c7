"""Motion primitives of the planner: route corners and straights, and the vehicle along them.

A primitive is one piece of a :class:`~trailersim.paths.Route`: a corner that turns the heading
of P's motion by ``delta`` (the route's own corner curve at ``min_radius`` with its curvature
blends, so that a chain of primitives *is* a route, point for point) followed by a straight of
length ``s > 0``, driven in one gear (+1 forwards, −1 in reverse). Every primitive starts and
ends on a straight, so a change of gear (a cusp) can follow any of them with the heading
continuous and the curvature zero on both sides, as the route and the reference planner need
(docs/routes.md, docs/reversing.md).

The vehicle along a primitive, from the geometry of P's path (docs/planning.md §2):

- a vehicle that **steers its trailer** (the hitch motor) holds the hitch angle of eq. 14, the
  reference the paper's planner gives it: ``β = arcsin(d c / 2)``, ``c = g κ`` the curvature as
  the vehicle sees it (κ the signed curvature of P's motion, g the gear). The trailer's heading is
  a function of the place on the path alone, so the configurations of a primitive are computed
  once, in its own frame;
- a **passive** trailer obeys its no-slip constraint, ``dθ/dσ = sin(φ − θ) / d`` with σ the
  distance P runs along the tractor's heading (eq. 3 with ``v = dσ/dt``), i.e. per metre of path
  ``dβ/ds = κ − g sin β / d``: it settles forwards and folds up in reverse. It is integrated from
  the hitch angle at the primitive's start (RK4 on the samples).

A train (docs/model.md §13) the same way, cart by cart: steered carts at eq. 14 generalised
(§13.5), passive ones by their recursion (dθ_i/dσ = ν_{i−1} sin ψ_i / d_i, ν_i = ν_{i−1} cos ψ_i).

**The passive trailer by its flat output** (:func:`trailer_along`; also the active vehicle, its
trailer driven as a passive axle): the primitive is the path of the trailer's axle K instead of
P's. A passive on-axle trailer moves along its own heading, so K's
path gives θ (its tangent, turned by π in reverse) and the tractor follows algebraically:
``P = K + d (cos θ, sin θ)``, ``β = φ − θ = arctan(d c)`` with ``c = g κ`` K's curvature as the
vehicle sees it. Nothing is integrated, nothing grows in reverse, and the hitch is straight
wherever K's path is (at both ends of every primitive); ``|β| ≤ arctan(d / min_radius)``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from trailersim.paths import Route

__all__ = ["CornerShape", "corner_shape", "Primitive", "along", "hitch_along", "trailer_along"]

#: Spacing of the samples of P along a primitive [m].
SAMPLE_SPACING = 0.01


@dataclass(frozen=True, eq=False)
class CornerShape:
    """A route corner in its own frame: it starts at the origin heading along +x and turns the
    heading of the motion by ``delta``.

    Attributes
    ----------
    delta : float
        Turn of the heading [rad], ``|delta| < pi``.
    setback : float
        Distance from the corner's waypoint to where it leaves and rejoins the legs [m].
    xy : ndarray, shape (n, 2)
        P along the corner [m], at most :data:`SAMPLE_SPACING` apart along the curve.
    psi, kappa : ndarray, shape (n,)
        Heading of the motion [rad] and signed curvature [1/m] there.
    ds : ndarray, shape (n,)
        Arc length from the previous sample [m] (``ds[0] = 0``).
    """

    delta: float
    setback: float
    xy: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    ds: np.ndarray

    @property
    def exit(self) -> np.ndarray:
        """Where the corner rejoins its second leg [m]."""
        e, d = self.setback, self.delta
        return np.array([e + e * math.cos(d), e * math.sin(d)])


@functools.lru_cache(maxsize=4096)
def corner_shape(delta: float, min_radius: float, transition_length: float) -> CornerShape:
    """The corner of :class:`~trailersim.paths.Route` turning by ``delta`` [rad] at
    ``min_radius`` and ``transition_length`` [m], sampled from a three-point route itself (the
    same construction, so a chain of primitives reproduces the route it is written as)."""
    if abs(delta) < 1e-12:
        z = np.zeros((1,))
        return CornerShape(0.0, 0.0, np.zeros((1, 2)), z, z, z)
    legs = 4.0 * (min_radius + transition_length) + 1.0
    route = Route(((-legs, 0.0), (0.0, 0.0), (legs * math.cos(delta), legs * math.sin(delta))),
                  speed=1.0, min_radius=min_radius, transition_length=transition_length,
                  stop_at_ends=False)
    e = float(route.corner_setbacks[1])
    s0 = legs - e
    length = route.length - 2.0 * s0
    n = max(int(math.ceil(length / SAMPLE_SPACING)), 2) + 1
    t = s0 + np.linspace(0.0, length, n)  # at speed 1 with no stops, time is arc length
    xy = route.evaluate(t)[:, 0, :] + np.array([e, 0.0])
    xy[0] = (0.0, 0.0)
    xy[-1] = (e + e * math.cos(delta), e * math.sin(delta))
    psi = route.heading(t)
    psi[0], psi[-1] = 0.0, delta
    kappa = route.curvature(t)
    kappa[0] = kappa[-1] = 0.0
    ds = np.concatenate([[0.0], np.full(n - 1, length / (n - 1))])
    for a in (xy, psi, kappa, ds):
        a.setflags(write=False)
    return CornerShape(float(delta), e, xy, psi, kappa, ds)


@dataclass(frozen=True, eq=False)
class Primitive:
    """A corner of ``delta`` then a straight of ``straight`` metres, in gear ``gear``, in the
    frame of its start (P at the origin, the motion along +x).

    Attributes
    ----------
    delta, straight, gear : float
        Turn [rad], straight [m] (> 0), gear (+1 forwards, −1 reverse).
    xy, psi, kappa, ds : ndarray
        P, the heading of the motion, the signed curvature and the arc length from the previous
        sample along the whole primitive (as :class:`CornerShape`).
    end : ndarray, shape (3,)
        P and the motion heading at the end ``[x, y, psi]``.
    length : float
        Arc length of P [m].
    """

    delta: float
    straight: float
    gear: float
    setback: float
    xy: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    ds: np.ndarray
    end: np.ndarray
    length: float

    @classmethod
    def make(cls, delta: float, straight: float, gear: float, min_radius: float,
             transition_length: float) -> Primitive:
        c = corner_shape(float(delta), float(min_radius), float(transition_length))
        n = max(int(math.ceil(straight / SAMPLE_SPACING)), 1)
        u = np.linspace(0.0, straight, n + 1)[1:]
        x0 = c.xy[-1]
        line = x0 + u[:, None] * np.array([math.cos(delta), math.sin(delta)])
        xy = np.vstack([c.xy, line])
        psi = np.concatenate([c.psi, np.full(n, float(delta))])
        kappa = np.concatenate([c.kappa, np.zeros(n)])
        ds = np.concatenate([c.ds, np.full(n, straight / n)])
        end = np.array([xy[-1, 0], xy[-1, 1], float(delta)])
        return cls(float(delta), float(straight), float(gear), c.setback, xy, psi, kappa, ds,
                   end, float(ds.sum()))


def along(prim: Primitive, pose: np.ndarray):
    """P and the vehicle's heading along ``prim`` started at ``pose = [x, y, psi]`` (P and the
    heading of the motion, world frame): ``(xy (n, 2), phi (n,), kappa (n,))``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x = pose[0] + c * prim.xy[:, 0] - s * prim.xy[:, 1]
    y = pose[1] + s * prim.xy[:, 0] + c * prim.xy[:, 1]
    phi = pose[2] + prim.psi + (0.0 if prim.gear > 0 else math.pi)
    return np.stack([x, y], axis=-1), phi, prim.kappa


def hitch_along(kappa: np.ndarray, ds: np.ndarray, gear, d, steered: bool,
                beta0=0.0) -> np.ndarray:
    """The hitch angles at the samples of a primitive (see the module's text): ψ_1 = φ − θ_1,
    ψ_i = θ_{i−1} − θ_i for a train (docs/model.md §13).

    Parameters
    ----------
    kappa, ds : ndarray, shape (n,)
        Signed curvature of P's motion [1/m] and arc length from the previous sample [m].
    gear : float or ndarray, shape (n,)
        +1 forwards, −1 reverse.
    d : float or sequence of float
        Hitch lengths d_1 … d_N [m].
    steered : bool
        The carts are steered by hitch motors (eq. 14 generalised, model.md §13.5: β_j =
        arcsin(d_j c / 2), ψ_1 = β_1, ψ_i = β_{i−1} + β_i) or passive (their constraints).
    beta0 : float or sequence of float
        The passive hitch angles at the first sample [rad].

    Returns
    -------
    ndarray, shape (n,) for one trailer (d a number), else (n, N)
    """
    single = np.ndim(d) == 0
    dd = np.atleast_1d(np.asarray(d, dtype=float))
    g = np.broadcast_to(np.asarray(gear, dtype=float), kappa.shape)
    if steered:
        beta = np.arcsin(np.clip(dd[None, :] * (g * kappa)[:, None] / 2.0, -1.0, 1.0))
        out = beta.copy()
        out[:, 1:] += beta[:, :-1]
        return out[:, 0] if single else out
    out = np.empty((kappa.size, dd.size))
    b = out[0] = np.broadcast_to(np.asarray(beta0, dtype=float), dd.shape)

    def rate(psi, k, gi):
        # per metre of P's path: the first hitch turns with the tractor, each next one with
        # the cart ahead (theta_i' = nu_{i-1} sin psi_i / d_i along the tractor's heading)
        turn = np.sin(psi) / dd * np.concatenate([[1.0], np.cumprod(np.cos(psi))[:-1]])
        ahead = np.concatenate([[gi * k], turn[:-1]])
        return gi * (ahead - turn)

    for i in range(1, kappa.size):
        h, k0, k1, gi = ds[i], kappa[i - 1], kappa[i], g[i]
        km = 0.5 * (k0 + k1)
        f1 = rate(b, k0, gi)
        f2 = rate(b + 0.5 * h * f1, km, gi)
        f3 = rate(b + 0.5 * h * f2, km, gi)
        f4 = rate(b + h * f3, k1, gi)
        b = out[i] = b + h * (f1 + 2.0 * f2 + 2.0 * f3 + f4) / 6.0
    return out[:, 0] if single else out


def trailer_along(prim: Primitive, d: float):
    """A one-trailer vehicle whose trailer moves as a passive axle, along ``prim`` driven as the
    path of its trailer axle K, in the frame of K at the start (K at the origin, the vehicle
    facing +x, the hitch straight):
    ``(P (n, 2), phi (n,), beta (n,))``, ``theta = phi − beta`` (see the module's text)."""
    g = 1.0 if prim.gear > 0 else -1.0
    theta = np.asarray(prim.psi, dtype=float)  # the motion frame turned to the vehicle's
    beta = np.arctan(float(d) * g * np.asarray(prim.kappa, dtype=float))
    p = g * np.asarray(prim.xy, dtype=float) + float(d) * np.column_stack(
        [np.cos(theta), np.sin(theta)])
    return p, theta + beta, beta
