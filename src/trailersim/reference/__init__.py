"""Reference trajectory of the tractor-trailer vehicle (eqs. 10-16, and an exact planner).

Given a path of the tractor point P (:mod:`trailersim.paths`), :class:`ReferenceTrajectory`
computes the reference posture ``q_r = [x_r, y_r, phi_r, theta_r]``, the reference inputs
``u_r = [v_r, w1_r, w2_r]``, their time derivatives, and the trailer reference point
``K_r = (x2_r, y2_r)``.

Tractor part (both planners, eqs. 10-11, 15)::

    v_r = |dP/dt|,   phi_r = atan2(dy_r/dt, dx_r/dt),   w1_r = (x' y'' - y' x'') / v_r^2
    dv_r/dt = (x' x'' + y' y'') / v_r,
    dw1_r/dt = (x' y''' - y' x''') / v_r^2 - 2 (P'.P'') w1_r / v_r^2

Two planners for the trailer
----------------------------
``planner="paper"`` (eqs. 12, 14, 16): ``theta_r = phi_r - arcsin(d w1_r / (2 v_r))``: the
trailer is set as the chord of the *osculating* circle of the path at P, so that on a circle both
P and K lie on it. It needs ``|d w1_r / (2 v_r)| < 1`` (turning radius above d/2).
``K_r = P_r - d (cos theta_r, sin theta_r)`` (eq. 12) is exactly on the path only where the
curvature is constant; on the paper's lotus it leaves the path by a few centimetres (measured in
the tests: up to 2.92 cm, near t = 27.9 s; docs/model.md §11.3).

``planner="exact"`` (same-path planner): ``K_r = P(s*)`` with ``s* < t`` the latest earlier time at
which the chord distance ``|P(t) - P(s*)|`` equals d, and ``theta_r`` the direction of that chord,
``atan2(P(t) - P(s*))``. K_r is on the path by construction. Differentiating
``|P(t) - P(s)|^2 = d^2`` with ``Delta = P(t) - P(s)``::

    ds/dt  = (Delta . P'(t)) / (Delta . P'(s))
    Delta' = P'(t) - P'(s) ds/dt
    d2s/dt2 = (|Delta'|^2 + Delta . P''(t) - (Delta . P''(s)) (ds/dt)^2) / (Delta . P'(s))
    Delta'' = P''(t) - P''(s) (ds/dt)^2 - P'(s) d2s/dt2
    w2_r = (Delta x Delta') / d^2,     dw2_r/dt = (Delta x Delta'') / d^2

(``x`` the planar cross product). It needs only second derivatives of the path, no curvature
condition, but an s* must exist (the path must get d away from P going back), and the chord
must cross the path transversally at K_r (``Delta . P'(s*) > 0``). On a circle the two planners
coincide (``phi_r - theta_r = arcsin(d / 2R)``). For ``t`` near 0, ``s* < 0``: the path is
evaluated before its start (see :mod:`trailersim.paths`).

Angles
------
``phi_r`` and ``theta_r`` are continuous (unwrapped; on the lotus ``atan2`` passes +-pi near
t = 19.6 s), with ``phi_r(0)`` in (-pi, pi]. At construction the reference is computed on a grid
over ``[0, duration]`` (step 0.01 s or finer, refined automatically so that the heading turns by
at most 0.25 rad and, for the exact planner, P moves at most d/10 between nodes), which also
validates the path. :meth:`ReferenceTrajectory.at` evaluates the formulas exactly at the asked
times and picks, for each angle, the ``2 pi k`` branch nearest to the grid's unwrapped value
interpolated there, elementwise, so a scalar call and a vector call give the same numbers.

Modules: :mod:`~trailersim.reference.trajectory` (:class:`ReferenceTrajectory`, its grid, the
validation and the angle branches) and :mod:`~trailersim.reference.planners` (the formulas of
both planners and the exact planner's solver). Every public name is importable from
``trailersim.reference``.

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eqs. 10-16.
"""

from trailersim.reference.trajectory import PLANNERS, ReferenceState, ReferenceTrajectory

__all__ = ["PLANNERS", "ReferenceState", "ReferenceTrajectory"]
