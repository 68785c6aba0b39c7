"""Planning to a goal through a site: a route with its cusps, from a start pose to a goal pose,
for the vehicle of a scenario (docs/planning.md)."""

from trailersim.planning.plan import STATUSES, Execution, Plan, PlannerSettings, plan

__all__ = ["plan", "Plan", "PlannerSettings", "Execution", "STATUSES"]
