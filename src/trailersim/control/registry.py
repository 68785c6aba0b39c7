"""Controllers by name: the registry behind ``[controller] kind = ...`` in scenario files.

A *kind* is a name, a settings dataclass (its fields are the keys of the ``[controller]`` table,
validated like every other section) and a builder ``build(scenario, settings) -> controller``
(any controller of :mod:`trailersim.control.base`; ``None`` means the paper's controller, which
:func:`trailersim.simulate` runs on the fast engine). Built in:

- ``"paper"``: the paper's cascade, MPC (``scenario.mpc``) over SMC (``scenario.smc``); no settings;
- ``"dob"``: the same MPC over the sliding-mode law with the disturbance estimated by an observer
  (:class:`~trailersim.control.dob.DOBTorque`), designed with the scenario's actuator limits
  (anti-windup; the MPC's moves bounded by the implied accelerations,
  :class:`~trailersim.control.aware.LimitAwareMPC`) and its measurement delay (a predictor,
  :class:`~trailersim.control.aware.Predicted`), each switchable in :class:`DOBSettings`;
- ``"corridor"``: the MPC with the site's obstacles as softened constraints on the predicted
  bodies (:class:`~trailersim.control.corridor.CorridorMPC`, docs/corridors.md) over the SMC;
- ``"nmpc"``, ``"nmpc_corridor"``: the nonlinear MPC (docs/nmpc.md), without and with the site's
  obstacles as constraints (:class:`~trailersim.control.nmpc_corridor.NMPCCorridor`);
- ``"hitch_cascade"``: the passive trailer's reversing cascade.

Another module adds a kind with one call::

    register_controller("nmpc", build_nmpc, NMPCSettings, "nonlinear MPC over the SMC")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from trailersim.errors import SettingsError

__all__ = ["ControllerKind", "ControllerSpec", "CONTROLLERS", "register_controller",
           "controller_from_spec"]


@dataclass(frozen=True)
class ControllerKind:
    """One registered controller kind (see the module docstring)."""

    kind: str
    build: Callable[[Any, Any], Any]
    settings: type | None = None
    description: str = ""
    #: ``applies(model) -> bool``: the vehicles the kind is made for (None: any); what
    #: ``trailersim compare`` runs by default.
    applies: Callable[[Any], bool] | None = None

    def applies_to(self, model) -> bool:
        """The kind is made for ``model`` (a :class:`~trailersim.model.VehicleModel`)."""
        return self.applies is None or bool(self.applies(model))


#: kind -> :class:`ControllerKind`, in registration order.
CONTROLLERS: dict[str, ControllerKind] = {}


def register_controller(kind: str, build: Callable[[Any, Any], Any], settings: type | None = None,
                        description: str = "", applies: Callable[[Any], bool] | None = None
                        ) -> ControllerKind:
    """Register (or replace) a controller kind.

    Parameters
    ----------
    kind : str
        The name written in scenario files and in ``trailersim compare --controllers``
        (letters, digits, ``_``, ``-``).
    build : callable
        ``build(scenario, settings) -> controller`` (None: the paper's default controller).
    settings : dataclass type, optional
        The kind's settings (a frozen dataclass whose defaults build a valid instance; its fields
        are the keys of the ``[controller]`` table). None: the kind takes no settings.
    description : str
        One line, shown by ``trailersim compare --help`` and in docs.
    applies : callable, optional
        ``applies(model) -> bool``: the vehicles the kind is made for (default: any); the
        others are left out of ``trailersim compare`` unless named.
    """
    if not (isinstance(kind, str) and kind and kind.replace("_", "").replace("-", "").isalnum()):
        raise SettingsError(f"controller kind = {kind!r} is invalid: give a name of letters, "
                            "digits, '_' and '-'")
    if not callable(build):
        raise SettingsError(f"controller kind {kind!r}: build = {build!r} is invalid: give a "
                            "callable build(scenario, settings)")
    if settings is not None and not dataclasses.is_dataclass(settings):
        raise SettingsError(f"controller kind {kind!r}: settings = {settings!r} is invalid: give "
                            "a dataclass type or None")
    if applies is not None and not callable(applies):
        raise SettingsError(f"controller kind {kind!r}: applies = {applies!r} is invalid: give a "
                            "callable applies(model) -> bool or None")
    entry = ControllerKind(kind, build, settings, description, applies)
    CONTROLLERS[kind] = entry
    return entry


@dataclass(frozen=True)
class ControllerSpec:
    """Which controller a scenario runs: a registered ``kind`` and its ``settings``.

    Attributes
    ----------
    kind : str
        A key of :data:`CONTROLLERS` (default ``"paper"``).
    settings : dataclass instance or None
        The kind's settings; None: its defaults.
    """

    kind: str = "paper"
    settings: Any = None

    def __post_init__(self) -> None:
        entry = CONTROLLERS.get(self.kind) if isinstance(self.kind, str) else None
        if entry is None:
            raise SettingsError(f"ControllerSpec.kind = {self.kind!r} is invalid: choose one of "
                                f"{tuple(CONTROLLERS)}")
        if entry.settings is None:
            if self.settings is not None:
                raise SettingsError(f"ControllerSpec.settings = {self.settings!r} is invalid: "
                                    f"the controller {self.kind!r} takes no settings")
            return
        if self.settings is None:
            object.__setattr__(self, "settings", entry.settings())
        elif not isinstance(self.settings, entry.settings):
            raise SettingsError(
                f"ControllerSpec.settings = {self.settings!r} is invalid: the controller "
                f"{self.kind!r} takes {entry.settings.__name__}")

    def replace(self, **changes) -> ControllerSpec:
        """A modified copy (validated)."""
        return dataclasses.replace(self, **changes)


def controller_from_spec(spec: ControllerSpec, scenario):
    """The controller ``spec`` names, built for ``scenario`` (None: the paper's default)."""
    if not isinstance(spec, ControllerSpec):
        raise SettingsError(f"controller spec = {spec!r} is invalid: give a ControllerSpec")
    return CONTROLLERS[spec.kind].build(scenario, spec.settings)


def _build_paper(scenario, settings):
    return None  # simulate's default: the paper's cascade, on the fast engine when it can


def _build_dob(scenario, settings):
    from trailersim.control.aware import LimitAwareMPC, Predicted
    from trailersim.control.cascade import Cascade, MPCPosture
    from trailersim.control.dob import DOBTorque

    posture = (LimitAwareMPC(scenario.mpc, settings.move_margin) if settings.know_limits
               else MPCPosture(scenario.mpc))
    cascade = Cascade(posture, DOBTorque(scenario.smc, settings))
    return Predicted(cascade, delay=None if settings.know_delay else 0.0)


def _build_nmpc(scenario, settings):
    from trailersim.control.cascade import Cascade, SlidingModeTorque
    from trailersim.control.nmpc import NonlinearMPC

    return Cascade(NonlinearMPC(settings), SlidingModeTorque(scenario.smc))


def _build_corridor(scenario, settings):
    from trailersim.control.cascade import Cascade, SlidingModeTorque
    from trailersim.control.corridor import CorridorMPC

    return Cascade(CorridorMPC(scenario.mpc, settings), SlidingModeTorque(scenario.smc))


def _build_nmpc_corridor(scenario, settings):
    from trailersim.control.cascade import Cascade, SlidingModeTorque
    from trailersim.control.nmpc_corridor import NMPCCorridor

    return Cascade(NMPCCorridor(settings), SlidingModeTorque(scenario.smc))


def _build_hitch_cascade(scenario, settings):
    from trailersim.control.reversing import HitchCascade

    return HitchCascade(settings)


def _register_builtins() -> None:
    from trailersim.control.corridor import CorridorSettings
    from trailersim.control.dob import DOBSettings
    from trailersim.control.nmpc import NMPCSettings
    from trailersim.control.nmpc_corridor import NMPCCorridorSettings
    from trailersim.control.reversing import HitchCascadeSettings

    register_controller("paper", _build_paper, None,
                        "the paper's MPC over SMC (eqs. 17-45), disturbance unknown")
    register_controller("dob", _build_dob, DOBSettings,
                        "MPC over SMC with a disturbance observer, anti-windup, the torque "
                        "limits' accelerations in the MPC and a delay predictor")
    register_controller("nmpc", _build_nmpc, NMPCSettings,
                        "nonlinear MPC on the exact kinematics (CasADi; docs/nmpc.md) over the "
                        "paper's SMC", applies=lambda m: m.n_trailers == 1)
    register_controller("corridor", _build_corridor, CorridorSettings,
                        "the paper's MPC with the site's obstacles as softened half-planes on the "
                        "predicted bodies (docs/corridors.md) over the paper's SMC",
                        applies=lambda m: m.steered_trailer and m.n_trailers == 1)
    register_controller("nmpc_corridor", _build_nmpc_corridor, NMPCCorridorSettings,
                        "the nonlinear MPC with the site's obstacles as softened half-planes on "
                        "the predicted body discs (docs/nmpc.md §9) over the paper's SMC",
                        applies=lambda m: m.steered_trailer and m.n_trailers == 1)
    register_controller("hitch_cascade", _build_hitch_cascade, HitchCascadeSettings,
                        "the passive trailer's reversing cascade (Evestedt et al. 2016; "
                        "docs/reversing.md)",
                        applies=lambda m: not m.steered_trailer and m.n_trailers == 1)


_register_builtins()
