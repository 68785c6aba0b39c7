"""Paths of the tractor point P as functions of time.

A path gives the position P = (x, y) of the tractor axle midpoint (also the hitch) and its time
derivatives up to fourth order. The reference planner (:mod:`trailersim.reference`, eqs. 10-16)
needs them all: the speed and heading use the first derivative, the yaw rate the second, its
derivative the third, and the derivative of the trailer yaw rate (the time derivative of eq. 16)
the fourth.

The contract, shared by every path (see ``docs/architecture.md``)::

    path.evaluate(t)   # ndarray, shape np.shape(t) + (5, 2): [..., k, :] = d^k/dt^k (x, y)
    path.position(t)   # ndarray, shape np.shape(t) + (2,)
    path.duration      # float (natural time span from t = 0) or None (unbounded)
    path.describe()    # one line for logs

Paths are defined for every real ``t``, also outside ``[0, duration]`` (negative times are used by
the exact planner, which looks back a distance d behind P at t ~ 0): the analytic paths by their
formulas, :class:`Waypoints` by straight continuations along its end tangents.

Concrete paths (frozen dataclasses, validated at construction; bad values raise
:class:`~trailersim.errors.PathError` naming the field, the value and the valid range):

- :class:`Lotus` -- the paper's reference path (eq. 46).
- :class:`Circle`, :class:`StraightLine`, :class:`FigureEight` (lemniscate of Gerono),
  :class:`LaneChange` (C4 polynomial transition) -- analytic.
- :class:`Waypoints` -- a quintic interpolating spline through user points, parametrised by arc
  length so that the speed along it is exactly the requested one.
- :class:`Route` -- straight legs between waypoints with corners rounded at a minimum radius
  (smooth curvature blends), per-leg directions with cusps, a speed profile stopping at cusps and
  ends within an acceleration limit; it defines ``direction(t)`` (+1 forwards, -1 reversing).
  ``docs/routes.md``.
- :class:`Reversed` -- any path driven in reverse gear (``path.backwards()``): the same points
  at the same times, ``direction(t) = -1`` (the optional member of the contract, see
  :class:`Path`).

The harmonic paths (Lotus, Circle, StraightLine, FigureEight) share one evaluator: each
coordinate is written as ``c0 + c1 t + sum_i A_i cos(w_i t + psi_i)``, whose k-th derivative is
``sum_i A_i w_i^k cos(w_i t + psi_i + k pi/2)`` (plus ``c1`` for k = 1): no hand-derived
derivative formulas, exact to rounding.

Modules: :mod:`~trailersim.paths.base` (the :class:`Path` protocol, :class:`Reversed` and the
validation helpers), :mod:`~trailersim.paths.analytic` (the analytic paths),
:mod:`~trailersim.paths.waypoints` (:class:`Waypoints`) and :mod:`~trailersim.paths.route`
(:class:`Route`, with its speed profile in ``paths._speed``). Every public name is importable
from ``trailersim.paths``.

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eq. 46 (the lotus path).
"""

from trailersim.paths.analytic import Circle, FigureEight, LaneChange, Lotus, StraightLine
from trailersim.paths.base import N_DERIVATIVES as N_DERIVATIVES  # not in __all__, as before
from trailersim.paths.base import Path, Reversed
from trailersim.paths.route import Route
from trailersim.paths.waypoints import Waypoints

__all__ = ["Circle", "FigureEight", "LaneChange", "Lotus", "Path", "Reversed", "Route",
           "StraightLine", "Waypoints"]
