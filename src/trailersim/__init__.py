"""trailersim: active- and passive-articulated tractor-trailers, planned, controlled, simulated.

Reproduces and extends Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for
a class of active articulated tractor-trailer vehicle with on-axle structure", European Journal of
Control (2020), doi:10.1016/j.ejcon.2019.12.003.

>>> import trailersim
>>> result = trailersim.simulate(trailersim.Scenario.paper(duration=2.0))
>>> result.status
'ok'
"""

from __future__ import annotations

from trailersim._version import __version__

from trailersim import paths
from trailersim.control.base import Controller, ControllerFailure, Observation
from trailersim.control.cascade import Cascade, MPCPosture, SlidingModeTorque
from trailersim.control.dob import DOBSettings, DOBTorque
from trailersim.control.mpc import MPCController, MPCSettings
from trailersim.control.policy import PolicyController
from trailersim.control.registry import CONTROLLERS, ControllerSpec, register_controller
from trailersim.control.reversing import HitchCascade, HitchCascadeSettings
from trailersim.control.smc import SMCController, SMCSettings
from trailersim.errors import (
    ParameterError,
    PathError,
    SettingsError,
    TrailersimError,
    TrailersimWarning,
)
from trailersim.sim.faults import Faults
from trailersim.geometry import VehicleGeometry, vehicle_outlines
from trailersim.model import ActiveVehicle, PassiveVehicle, VehicleModel, register_vehicle, rk4_step
from trailersim.model.params import VehicleParams
from trailersim.reference import ReferenceState, ReferenceTrajectory
from trailersim.sim import Scenario, SimulationResult, Status, simulate
from trailersim.geometry.site import Obstacle, Site


def __getattr__(name: str):
    # the file layer (pydantic) and the study engine load on first use
    if name == "load_scenario":
        from trailersim.files import load_scenario

        return load_scenario
    if name == "swept_path":  # shapely loads on first use
        from trailersim.analysis.swept import swept_path

        return swept_path
    if name in ("load_study", "run_study"):
        from trailersim import batch

        return getattr(batch, name)
    raise AttributeError(f"module 'trailersim' has no attribute {name!r}")


__all__ = [
    "__version__",
    "load_scenario",
    "load_study",
    "run_study",
    "paths",
    "VehicleParams",
    "VehicleGeometry",
    "vehicle_outlines",
    "Site",
    "Obstacle",
    "swept_path",
    "VehicleModel",
    "register_vehicle",
    "ActiveVehicle",
    "PassiveVehicle",
    "rk4_step",
    "ReferenceTrajectory",
    "ReferenceState",
    "MPCSettings",
    "MPCController",
    "SMCSettings",
    "SMCController",
    "Controller",
    "ControllerFailure",
    "ControllerSpec",
    "CONTROLLERS",
    "register_controller",
    "DOBSettings",
    "DOBTorque",
    "Observation",
    "Cascade",
    "MPCPosture",
    "SlidingModeTorque",
    "HitchCascade",
    "HitchCascadeSettings",
    "PolicyController",
    "Status",
    "Scenario",
    "SimulationResult",
    "simulate",
    "Faults",
    "TrailersimError",
    "TrailersimWarning",
    "ParameterError",
    "PathError",
    "SettingsError",
]
