"""Reference trajectory of the tractor-trailer vehicle (eqs. 10-16, and an exact planner).

Given a path of the tractor point P (:mod:`trailersim.paths`), :class:`ReferenceTrajectory`
computes the reference posture, inputs, their derivatives and the trailer reference point K_r,
with the paper's planner (eq. 14, ``planner="paper"``) or the exact same-path planner
(``planner="exact"``); the formulas and the conditions of both are in
:mod:`~trailersim.reference.planners` and docs/model.md §4.

Modules: :mod:`~trailersim.reference.trajectory` (:class:`ReferenceTrajectory`, its grid, the
validation and the angle branches), :mod:`~trailersim.reference.planners` (the formulas of
both planners and the exact planner's solver) and :mod:`~trailersim.reference.cusps` (the paper
planner through a cusp, where the gear flips and P stops; docs/reversing.md) and
:mod:`~trailersim.reference.train` (a train's reference, every cart; docs/trains.md). Every
public name is importable from ``trailersim.reference``.

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Eqs. 10-16.
"""

from trailersim.reference.train import TrainReference, TrainReferenceState
from trailersim.reference.trajectory import PLANNERS, ReferenceState, ReferenceTrajectory

__all__ = ["PLANNERS", "ReferenceState", "ReferenceTrajectory", "TrainReference",
           "TrainReferenceState"]
