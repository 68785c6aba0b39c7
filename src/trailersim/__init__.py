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

import importlib
import importlib.abc
import importlib.util
import sys

from trailersim import paths
from trailersim._renamed import old_name
from trailersim._version import __version__
from trailersim.control.base import Controller, ControllerFailure, Observation
from trailersim.control.cascade import Cascade, MPCPosture, SlidingModeTorque
from trailersim.control.dob import DOBSettings, DOBTorque
from trailersim.control.mpc import LTVMPC, MPCSettings
from trailersim.control.policy import PolicyController
from trailersim.control.registry import CONTROLLERS, ControllerSpec, register_controller
from trailersim.control.reversing import HitchCascade, HitchCascadeSettings
from trailersim.control.smc import SlidingModeLaw, SMCSettings
from trailersim.errors import (
    ParameterError,
    PathError,
    SettingsError,
    TrailersimError,
    TrailersimWarning,
)
from trailersim.geometry import VehicleGeometry, vehicle_outlines
from trailersim.geometry.site import Obstacle, Site
from trailersim.model import ActiveVehicle, PassiveVehicle, VehicleModel, register_vehicle, rk4_step
from trailersim.model.params import VehicleParams
from trailersim.planning import Plan, PlannerSettings, plan
from trailersim.reference import ReferenceState, ReferenceTrajectory
from trailersim.sim import Scenario, SimulationResult, Status, simulate
from trailersim.sim.faults import Faults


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
    if f"{__name__}.{name}" in ALIASES:  # a module by its former path (``ts.disturbance``)
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    return old_name(__name__, globals(), name)  # MPCController, SMCController: deprecated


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
    "LTVMPC",
    "SMCSettings",
    "SlidingModeLaw",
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
    "plan",
    "Plan",
    "PlannerSettings",
    "Faults",
    "TrailersimError",
    "TrailersimWarning",
    "ParameterError",
    "PathError",
    "SettingsError",
]


#: The public module names of earlier layouts -> the modules that now hold them. ``import
#: trailersim.metrics`` (or ``from trailersim.metrics import ...``) gives the very module object
#: ``trailersim.analysis.metrics``, loaded on first use; private modules have no alias.
ALIASES = {
    "trailersim.params": "trailersim.model.params",
    "trailersim.site": "trailersim.geometry.site",
    "trailersim.metrics": "trailersim.analysis.metrics",
    "trailersim.swept": "trailersim.analysis.swept",
    "trailersim.clearance": "trailersim.analysis.clearance",
    "trailersim.disturbance": "trailersim.sim.disturbance",
    "trailersim.faults": "trailersim.sim.faults",
    "trailersim.paper": "trailersim.experiments.paper",
    "trailersim.robustness": "trailersim.experiments.robustness",
    "trailersim.comparison": "trailersim.experiments.comparison",
    "trailersim.aisles": "trailersim.experiments.aisles",
    "trailersim.tuning": "trailersim.batch.tuning",
    "trailersim.report": "trailersim.output.write",
    "trailersim.run_folder": "trailersim.output.read",
    "trailersim.html_report": "trailersim.output.html_report",
    "trailersim.io": "trailersim._atomic",
    "trailersim.commonroad_export": "trailersim.bridges.commonroad",
    "trailersim.cli_study": "trailersim.cli.study",
    "trailersim.cli_view": "trailersim.cli.view",
    "trailersim.cli_export": "trailersim.cli.export",
    "trailersim.cli_compare": "trailersim.cli.compare",
    "trailersim.cli_tune": "trailersim.cli.tune",
    "trailersim.cli_types": "trailersim.cli.types",
    "trailersim.paths.reversed": "trailersim.paths.base",
}


class _AliasLoader(importlib.abc.Loader):
    """Loads an old name as the module of its new one (that module keeps its own spec)."""

    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec):
        module = importlib.import_module(self.target)
        self.own_spec = module.__spec__
        return module

    def exec_module(self, module) -> None:
        # the import system set the alias's spec on the module: give it back its own
        module.__spec__ = self.own_spec


class _AliasFinder(importlib.abc.MetaPathFinder):
    """Finds the names of :data:`ALIASES`; last on ``sys.meta_path``, so a real module wins."""

    def find_spec(self, fullname, path=None, target=None):
        new = ALIASES.get(fullname)
        return None if new is None else importlib.util.spec_from_loader(fullname,
                                                                        _AliasLoader(new))


if not any(type(f).__name__ == "_AliasFinder" for f in sys.meta_path):  # once (reloads too)
    sys.meta_path.append(_AliasFinder())
