"""Vehicle models: the protocol, the built-in vehicles, the registry of names, the integrator.

``Scenario(vehicle=...)`` takes a registered name (``"active"``, ``"passive"``, ``"train"``,
``"passive_train"``) or any :class:`VehicleModel` instance, like
``scipy.integrate.solve_ivp(method=...)`` takes a name or a solver class. :func:`register_vehicle`
adds a name (so that scenario files can use it).

>>> from trailersim.model import vehicle_model
>>> vehicle_model("passive").n_u
2
"""

from __future__ import annotations

from trailersim.errors import SettingsError
from trailersim.model.active import ActiveVehicle
from trailersim.model.base import (
    DEFAULT_PLANT_STEP,
    TractorTrailer,
    VehicleModel,
    rk4_step,
    wrap_angle,
)
from trailersim.model.params import VehicleParams
from trailersim.model.passive import PassiveVehicle
from trailersim.model.train import MAX_TRAILERS, PassiveTrainVehicle, TrailerParams, TrainVehicle

__all__ = [
    "DEFAULT_PLANT_STEP",
    "VehicleModel",
    "TractorTrailer",
    "ActiveVehicle",
    "PassiveVehicle",
    "TrainVehicle",
    "PassiveTrainVehicle",
    "TrailerParams",
    "MAX_TRAILERS",
    "VEHICLES",
    "register_vehicle",
    "vehicle_model",
    "with_trailers",
    "train_spec",
    "rk4_step",
    "wrap_angle",
]

#: Registered vehicle names → model classes (what ``Scenario(vehicle="name")`` and scenario files
#: accept).
for _cls in (ActiveVehicle, TrainVehicle):  # each kind of vehicle and its train (§13)
    _cls.train_class = TrainVehicle
for _cls in (PassiveVehicle, PassiveTrainVehicle):
    _cls.train_class = PassiveTrainVehicle

VEHICLES: dict[str, type[VehicleModel]] = {
    ActiveVehicle.name: ActiveVehicle,
    PassiveVehicle.name: PassiveVehicle,
    TrainVehicle.name: TrainVehicle,  # one trailer unless built with trailers=N (docs/model.md §13)
    PassiveTrainVehicle.name: PassiveTrainVehicle,
}


def register_vehicle(cls: type[VehicleModel], name: str | None = None) -> type[VehicleModel]:
    """Register a :class:`VehicleModel` subclass under ``name`` (default ``cls.name``); usable as
    a decorator. Refuses to shadow an existing name with another class."""
    if not (isinstance(cls, type) and issubclass(cls, VehicleModel)):
        raise SettingsError(f"register_vehicle({cls!r}) is invalid: give a VehicleModel subclass")
    key = cls.name if name is None else name
    if not isinstance(key, str) or not key.isidentifier():
        raise SettingsError(f"register_vehicle name = {key!r} is invalid: give an identifier")
    if VEHICLES.get(key, cls) is not cls:
        raise SettingsError(
            f"register_vehicle name = {key!r} is taken by {VEHICLES[key].__name__}: choose another"
        )
    VEHICLES[key] = cls
    return cls


def vehicle_model(vehicle: str | VehicleModel, params: VehicleParams | None = None) -> VehicleModel:
    """The model for a registered name or an instance, with ``params`` if given.

    Raises
    ------
    SettingsError
        For an unknown name or an object that is not a :class:`VehicleModel`.
    """
    if isinstance(vehicle, VehicleModel):
        return vehicle if params is None or params == vehicle.params else vehicle.with_params(
            params)
    if isinstance(vehicle, str) and vehicle in VEHICLES:
        cls = VEHICLES[vehicle]
        return cls() if params is None else cls(params)
    raise SettingsError(
        f"vehicle = {vehicle!r} is invalid: choose one of {tuple(VEHICLES)} or give a "
        "trailersim.model.VehicleModel instance"
    )


def with_trailers(vehicle: str | VehicleModel, trailers, params: VehicleParams | None = None
                  ) -> VehicleModel:
    """The same kind of vehicle towing ``trailers`` carts (docs/model.md §13): ``"active"`` →
    :class:`TrainVehicle`, ``"passive"`` → :class:`PassiveTrainVehicle`.

    ``trailers`` is a count (the trailer of ``params`` repeated) or a sequence of
    :class:`TrailerParams`. A count of 1 returns the one-trailer model itself (the paper's
    vehicle, with its closed-form compiled dynamics).

    >>> with_trailers("active", 3).n_q
    6
    """
    model = vehicle_model(vehicle, params)
    cls = type(model).train_class
    if cls is None:
        raise SettingsError(
            f"trailers = {trailers!r} is invalid for the vehicle {model.name!r}: it has no train "
            "(trailers apply to 'active' and 'passive')")
    if isinstance(trailers, int) and not isinstance(trailers, bool) and trailers == 1 and (
            not isinstance(model, cls)):
        return model
    return cls(params=model.params, trailers=trailers)


def train_spec(model: VehicleModel) -> tuple[str, int | tuple[TrailerParams, ...]] | None:
    """What :func:`with_trailers` needs to build ``model`` again: the registered name of its kind
    of vehicle and its trailers (a count when every cart is the trailer of ``model.params``, else
    every cart); None for a model that is not a train (what a scenario file writes as
    ``[vehicle] kind, trailers``)."""
    if not isinstance(model, (TrainVehicle, PassiveTrainVehicle)):
        return None
    base = ActiveVehicle if isinstance(model, TrainVehicle) else PassiveVehicle
    own = TrailerParams.from_vehicle(model.params)
    carts = tuple(model.carts)
    return base.name, (len(carts) if all(c == own for c in carts) else carts)
