"""The scenario: everything one closed-loop run needs, immutable and validated."""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import InitVar, dataclass, field

import numpy as np

from trailersim._validate import as_real
from trailersim.control.mpc import MPCSettings
from trailersim.control.registry import ControllerSpec
from trailersim.control.smc import SMCSettings
from trailersim.errors import SettingsError
from trailersim.geometry import VehicleGeometry
from trailersim.geometry.site import Site
from trailersim.model import VEHICLES, VehicleModel, vehicle_model, with_trailers
from trailersim.model.params import VehicleParams
from trailersim.paths import Lotus, Path
from trailersim.reference import ReferenceTrajectory
from trailersim.reference.train import TrainReference
from trailersim.sim.disturbance import Disturbance, PaperDisturbance
from trailersim.sim.faults import Faults

__all__ = ["Scenario", "PAPER_INITIAL_ERROR", "MAX_SAMPLES", "PLANNERS", "INITIAL_VELOCITIES",
           "JACKKNIFE_ANGLE"]

#: qe(0) of Section 6, in the reference frame (docs/model.md §9): [ex, ey, ephi, etheta]
#: [m, m, rad, rad].
PAPER_INITIAL_ERROR = (-0.4, -0.2, math.pi / 5, math.pi / 20)

#: Longest run, in plant steps. Every step is recorded: with the reference, the disturbance, the
#: noise draws and the records of the paper's controller, about 50 floats (400 bytes) a step for
#: the active vehicle, so the limit is about 8 GB.
MAX_SAMPLES = 2e7

#: Default jackknife limit on the hitch angle |φ − θ| [rad]: 90°, the upper end of the 30°–90°
#: that the reversing literature counts (Evestedt, Ljungqvist, Axehill 2016; docs/reversing.md).
JACKKNIFE_ANGLE = math.pi / 2

PLANNERS = ("paper", "exact")
INITIAL_VELOCITIES = ("reference", "rest")


def _number(name: str, value, *, positive: bool = False, nonneg: bool = False) -> float:
    shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
    value = as_real(value)
    if value is None:
        raise SettingsError(f"Scenario.{name} = {shown} is invalid: must be a number")
    if not math.isfinite(value) or (positive and value <= 0) or (nonneg and value < 0):
        cond = " > 0" if positive else (" >= 0" if nonneg else "")
        raise SettingsError(f"Scenario.{name} = {shown} is invalid: must be a finite number{cond}")
    return value


def _choice(name: str, value, options: tuple[str, ...]) -> None:
    if not isinstance(value, str) or value not in options:
        raise SettingsError(f"Scenario.{name} = {value!r} is invalid: choose one of {options}")


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs; immutable.

    Attributes
    ----------
    vehicle : str or VehicleModel
        A registered name — ``"active"`` (steering motor at the hitch, mecanum trailer wheels) or
        ``"passive"`` (the traditional trailer) — or any :class:`~trailersim.model.VehicleModel`
        instance (its parameters become ``params``).
    params : VehicleParams
        The plant's parameters (the controller uses the same unless ``model_params`` is given);
        default: the instance's, or the paper's Table 3.
    path : Path
        Path of the tractor point P as a function of time (default: the lotus, eq. 46).
    planner : {"paper", "exact"}
        Reference planner: eq. 14, or the exact same-path planner.
    duration : float
        Simulated time [s] (paper: 80), rounded down to a whole number of plant steps
        (:attr:`n_steps`); whatever the controller, the run's grid is ``t = 0, h, …, n_steps h``
        with ``h = plant_step``. A controller with a rate is called every ``rate`` from t = 0;
        when its rate does not divide the run, the last call covers the part left.
    initial_error : tuple of 4 floats
        ``qe(0) = [ex, ey, ephi, etheta]`` in the reference frame [m, m, rad, rad]
        (paper: [−0.4, −0.2, π/5, π/20]).
    initial_velocity : {"reference", "rest"}
        ``u(0)``: the reference velocities at t = 0, or zero (docs/model.md §10.6).
    mpc : MPCSettings, optional
        Constructor argument only: the settings of the paper's LTV-MPC, folded into
        ``controller`` (its ``controller.mpc``) when its kind builds on that MPC, ignored when it
        does not (``nmpc``). Reading ``scenario.mpc`` is deprecated: it is
        ``scenario.controller.mpc``.
    smc : SMCSettings, optional
        Constructor argument only: the settings of the paper's sliding-mode torque law, folded
        into ``controller`` (``controller.smc``) likewise. Reading ``scenario.smc`` is
        deprecated: it is ``scenario.controller.smc``.
    disturbance : Disturbance
        The disturbance ``τd(t)`` (default: eq. 47).
    seed : int
        Seed of every random draw of the run (disturbance noise).
    plant_step : float
        Step of the plant integrator and of the run's grid, the rate of the SMC [s] (default
        1 ms); the MPC's ``controller.mpc.T`` must be an integer multiple of it.
    divergence_bound : float
        The run stops as diverged when the distance of P from its reference exceeds this [m].
    jackknife_angle : float
        The run stops as ``"jackknifed"`` when the hitch angle |φ − θ| (wrapped to (−π, π])
        exceeds this [rad], in (0, π]; default π/2 (90°, :data:`JACKKNIFE_ANGLE`). π disables
        it. Checked on the recorded samples, independently of the controller.
    model_params : VehicleParams or None
        The controller's model of the vehicle, if different from the plant (model mismatch).
    faults : Faults
        Faults to inject (sensor noise and delay, actuator limits, model scaling, QP failures);
        none by default.
    geometry : VehicleGeometry or None
        Body and wheel outlines of the plant (docs/swept_path.md); None (the default) takes
        :meth:`VehicleGeometry.for_params` of ``params``, so it follows changed parameters.
        Only the swept-path analysis, the site check and the drawings read it: the dynamics
        use ``params`` alone. :attr:`vehicle_geometry` is the one in force.
    site : Site or None
        Walls, racks and keep-out zones around the run (:class:`~trailersim.geometry.site.Site`),
        checked for clearance by the metrics and drawn in the trajectory figures; none by
        default.
    controller : ControllerSpec
        The controller a run takes when :func:`~trailersim.simulate` is given none: a registered
        kind and all its settings — its own, and the MPC's and the SMC's for the kinds built on
        them (:mod:`trailersim.control.registry`; ``[controller]``, ``[mpc]`` and ``[smc]`` in
        scenario files). Default ``"paper"``: the paper's cascade with the paper's settings.
        A velocity controller given to :func:`~trailersim.simulate` is tracked by the SMC of
        ``controller.smc``.
    """

    vehicle: str | VehicleModel = "active"
    params: VehicleParams | None = None
    path: Path = field(default_factory=Lotus)
    planner: str = "paper"
    duration: float = 80.0
    initial_error: tuple[float, ...] = PAPER_INITIAL_ERROR
    initial_velocity: str = "reference"
    mpc: InitVar[MPCSettings | None] = None
    smc: InitVar[SMCSettings | None] = None
    disturbance: Disturbance = field(default_factory=PaperDisturbance)
    seed: int = 0
    plant_step: float = 1e-3
    divergence_bound: float = 5.0
    jackknife_angle: float = JACKKNIFE_ANGLE
    model_params: VehicleParams | None = None
    faults: Faults = field(default_factory=Faults)
    geometry: VehicleGeometry | None = None
    site: Site | None = None
    controller: ControllerSpec = field(default_factory=ControllerSpec)

    def __post_init__(self, mpc: MPCSettings | None, smc: SMCSettings | None) -> None:
        if not isinstance(self.controller, ControllerSpec):
            raise SettingsError(
                f"Scenario.controller = {self.controller!r} is invalid: must be a "
                "trailersim.control.registry.ControllerSpec")
        if mpc is not None and not isinstance(mpc, MPCSettings):
            raise SettingsError(f"Scenario.mpc = {mpc!r} is invalid: must be MPCSettings")
        if smc is not None and not isinstance(smc, SMCSettings):
            raise SettingsError(f"Scenario.smc = {smc!r} is invalid: must be SMCSettings")
        object.__setattr__(self, "controller", self.controller.resolved(mpc=mpc, smc=smc))
        if not isinstance(self.faults, Faults):
            raise SettingsError(f"Scenario.faults = {self.faults!r} is invalid: must be Faults")
        if self.geometry is not None and not isinstance(self.geometry, VehicleGeometry):
            raise SettingsError(
                f"Scenario.geometry = {self.geometry!r} is invalid: must be None (the default "
                "outlines of params) or a trailersim.geometry.VehicleGeometry")
        if self.site is not None and not isinstance(self.site, Site):
            raise SettingsError(
                f"Scenario.site = {self.site!r} is invalid: must be None or a "
                "trailersim.geometry.site.Site")
        self._resolve_vehicle()
        _choice("planner", self.planner, PLANNERS)
        _choice("initial_velocity", self.initial_velocity, INITIAL_VELOCITIES)
        if not isinstance(self.params, VehicleParams):
            raise SettingsError(
                f"Scenario.params = {self.params!r} is invalid: must be a VehicleParams"
            )
        if self.model_params is not None and not isinstance(self.model_params, VehicleParams):
            raise SettingsError(
                f"Scenario.model_params = {self.model_params!r} is invalid: must be None or a "
                "VehicleParams"
            )
        if not isinstance(self.disturbance, Disturbance):
            raise SettingsError(
                f"Scenario.disturbance = {self.disturbance!r} is invalid: must be a Disturbance"
            )
        if not hasattr(self.path, "evaluate"):
            raise SettingsError(
                f"Scenario.path = {self.path!r} is invalid: must be a trailersim.paths path"
            )
        object.__setattr__(self, "duration", _number("duration", self.duration, positive=True))
        h = _number("plant_step", self.plant_step, positive=True)
        object.__setattr__(self, "plant_step", h)
        if self.duration / h < 1 - 1e-9:
            raise SettingsError(
                f"Scenario.duration = {self.duration:g} s is invalid: it must be at least one "
                f"plant step (plant_step = {h:g} s)"
            )
        samples = self.duration / h
        if samples > MAX_SAMPLES:
            raise SettingsError(
                f"Scenario.duration = {self.duration:g} s is too long for plant_step = {h:g} s: "
                f"{samples:.3g} samples exceed the limit of {MAX_SAMPLES:.0e} (every sample is "
                "recorded); shorten the run or split it"
            )
        mpc_T = self.controller.mpc.T if self.controller.mpc is not None else h
        ratio = mpc_T / h
        if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 * ratio or (
            round(ratio) < 1
        ):
            raise SettingsError(
                f"Scenario.plant_step = {h} is invalid: the MPC sample time T = {mpc_T} s "
                "must be an integer multiple of it (e.g. 1e-3 or 5e-4)"
            )
        object.__setattr__(
            self, "divergence_bound", _number("divergence_bound", self.divergence_bound,
                                              positive=True)
        )
        jk = _number("jackknife_angle", self.jackknife_angle, positive=True)
        if not jk <= math.pi:
            raise SettingsError(
                f"Scenario.jackknife_angle = {self.jackknife_angle!r} is invalid: must be an "
                "angle in (0, π] rad (π disables the check)")
        object.__setattr__(self, "jackknife_angle", jk)
        e0 = self.initial_error
        nq = self.model.n_q
        # per-entry settings: one per coordinate, or the paper's 4 (the trailer's repeated for
        # every further cart of a train, docs/model.md §13.6)
        if len(self.faults.q_noise_std) != nq and len(self.faults.q_noise_std) != 4:
            raise SettingsError(
                f"Scenario.faults.q_noise_std = {self.faults.q_noise_std} is invalid for the "
                f"vehicle {self.vehicle_name!r}: give {nq} numbers, one per entry of "
                f"{list(self.model.q_names)}")
        try:
            bad = isinstance(e0, (str, bytes)) or np.ndim(e0) != 1 or len(e0) not in (nq, 4)
        except (TypeError, ValueError):  # no length, or a ragged nesting
            bad = True
        if not bad:
            bad = any(isinstance(x, (bool, np.bool_)) or not isinstance(
                x, (int, float, np.integer, np.floating)) for x in e0)
        if not bad:
            try:
                e0 = tuple(float(x) for x in e0)
            except OverflowError:
                bad = True
        if bad or not all(math.isfinite(x) for x in e0):
            raise SettingsError(
                f"Scenario.initial_error = {self.initial_error!r} is invalid: give {nq} finite "
                f"numbers {list(self.model.q_names)}, errors in the reference frame "
                "(m, m, rad, rad)" + ("" if nq == 4 else " (or 4: the trailer's repeated)")
            )
        object.__setattr__(self, "initial_error", e0)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or (
            self.seed < 0
        ):
            raise SettingsError(
                f"Scenario.seed = {self.seed!r} is invalid: must be an integer >= 0"
            )

    @classmethod
    def paper(cls, vehicle: str | VehicleModel = "active", trailers=None, **changes
              ) -> Scenario:
        """The experiment of Section 6: lotus path, qe(0) = [−0.4, −0.2, π/5, π/20], 80 s,
        eq. 47's disturbance, the paper's MPC and SMC settings (disturbance unknown to the SMC
        unless ``smc=SMCSettings(known_disturbance=True)``).

        ``trailers``: the same kind of vehicle towing that many carts (a count, or a sequence of
        :class:`~trailersim.model.TrailerParams`; :func:`~trailersim.model.with_trailers`), with
        the paper's per-entry settings sized to the train (docs/model.md §13.6). A train of two
        or more carts is planned with ``planner="exact"`` (every cart on the path) unless
        ``planner`` is given: eq. 14 generalised holds the carts on the path only at constant
        curvature (docs/trains.md)."""
        if trailers is not None:
            vehicle = with_trailers(vehicle, trailers, changes.pop("params", None))
            if vehicle.n_trailers > 1:
                changes.setdefault("planner", "exact")
        return cls(vehicle=vehicle).replace(**changes) if changes else cls(vehicle=vehicle)

    def _resolve_vehicle(self) -> None:
        """``vehicle`` a registered name or a model; ``params`` defaulting to the model's."""
        v = self.vehicle
        if isinstance(v, VehicleModel):
            if self.params is None:
                object.__setattr__(self, "params", v.params)
            elif self.params != v.params:
                raise SettingsError(
                    "Scenario.params differs from Scenario.vehicle.params: give the parameters "
                    "once (vehicle=model.with_params(p), or params=None)")
        elif isinstance(v, str) and v in VEHICLES:
            if self.params is None:
                object.__setattr__(self, "params", VehicleParams.paper())
        else:
            raise SettingsError(
                f"Scenario.vehicle = {v!r} is invalid: choose one of {tuple(VEHICLES)} or give a "
                "trailersim.model.VehicleModel instance")

    def replace(self, **changes) -> Scenario:
        """A modified copy (validated); unknown fields are refused. With a model instance as the
        vehicle, new ``params`` go into the model, and a new model brings its own ``params``.
        ``mpc`` / ``smc`` are folded into the controller (as in the constructor); a new
        ``controller`` keeps the scenario's MPC and SMC settings where it gives none (its
        ``mpc`` / ``smc`` None, as ``ControllerSpec("dob")``)."""
        valid = {f.name for f in dataclasses.fields(self) if f.init} | {"mpc", "smc"}
        unknown = sorted(set(changes) - valid)
        if unknown:
            raise SettingsError(
                f"Scenario has no field {unknown[0]!r}; valid fields: {sorted(valid)}")
        changes.setdefault("mpc", None)
        changes.setdefault("smc", None)
        if isinstance(changes.get("controller"), ControllerSpec):
            changes["controller"] = changes["controller"].resolved(self.controller)
        if "params" in changes and not isinstance(changes["params"], VehicleParams):
            raise SettingsError(
                f"Scenario.params = {changes['params']!r} is invalid: must be a VehicleParams")
        if isinstance(changes.get("vehicle"), VehicleModel) and "params" not in changes:
            changes["params"] = None
        elif "params" in changes and "vehicle" not in changes and isinstance(
                self.vehicle, VehicleModel) and isinstance(changes["params"], VehicleParams):
            changes["vehicle"] = self.vehicle.with_params(changes["params"])
        return dataclasses.replace(self, **changes)

    @property
    def n_steps(self) -> int:
        """Plant steps of the run: ``duration`` rounded down to whole ``plant_step`` s (the grid
        has ``n_steps + 1`` samples, t = 0 … ``n_steps * plant_step``), whatever the
        controller."""
        return int(math.floor(self.duration / self.plant_step + 1e-9))

    @property
    def model(self) -> VehicleModel:
        """The plant's model (``vehicle`` with ``params``)."""
        return vehicle_model(self.vehicle, self.params)

    @property
    def vehicle_geometry(self) -> VehicleGeometry:
        """The outlines in force: ``geometry``, or the defaults of ``params``
        (:meth:`VehicleGeometry.for_params`)."""
        return self.geometry if self.geometry is not None else VehicleGeometry.for_params(
            self.params)

    @property
    def past_path_end(self) -> float:
        """Seconds the run lasts beyond the end of a bounded path (0 when it does not): the
        reference then follows the path's own continuation (a route's straight on along its last
        tangent, an analytic path's formula)."""
        end = getattr(self.path, "duration", None)
        return max(0.0, self.duration - float(end)) if end is not None else 0.0

    @property
    def vehicle_name(self) -> str:
        """The vehicle's name (the registered name, or the model's ``name``)."""
        return self.vehicle if isinstance(self.vehicle, str) else self.vehicle.name

    def make_vehicle(self, params: VehicleParams | None = None) -> VehicleModel:
        """The vehicle model of this scenario with ``params`` (default: the plant's)."""
        return vehicle_model(self.vehicle, params if params is not None else self.params)

    def controller_params(self) -> VehicleParams:
        """The parameters of the controller's model: ``model_params`` (or the plant's), with the
        masses and inertias scaled by ``faults.model_mass_scale``."""
        base = self.model_params if self.model_params is not None else self.params
        return self.faults.model_params(base)

    def make_reference(self) -> ReferenceTrajectory | TrainReference:
        """The reference trajectory of this scenario (validated over the run, plus the MPC's
        look-ahead when the hitch-angle limit needs future reference values); a train's plans
        every cart (:class:`~trailersim.reference.train.TrainReference`)."""
        horizon = self.duration
        mpc = self.controller.mpc
        if mpc is not None and mpc.hitch_angle_limit is not None:
            horizon += mpc.Np * mpc.T
        lengths = self.model.hitch_lengths
        if len(lengths) > 1:
            return TrainReference(self.path, lengths, planner=self.planner, duration=horizon)
        return ReferenceTrajectory(self.path, self.params, planner=self.planner, duration=horizon)


def _deprecated_layer(name: str, cls: type):
    def view(self):
        warnings.warn(f"Scenario.{name} is deprecated: a controller's settings live with its "
                      f"kind, read scenario.controller.{name}", DeprecationWarning, stacklevel=2)
        value = getattr(self.controller, name)
        return value if value is not None else cls()

    view.__doc__ = (f"Deprecated: ``controller.{name}`` (the paper's defaults when the kind has "
                    f"none); give ``{name}=`` to the constructor or to :meth:`Scenario.replace`.")
    return property(view)


# After the dataclass is made, so that the constructor arguments keep their place and default.
Scenario.mpc = _deprecated_layer("mpc", MPCSettings)
Scenario.smc = _deprecated_layer("smc", SMCSettings)
