"""Controllers by name: the registry behind ``[controller] kind = ...`` in scenario files.

A *kind* is a name, a settings dataclass (its fields are the keys of the ``[controller]`` table,
validated like every other section), the paper's layers it builds on (``layers``: its LTV-MPC's
settings :class:`~trailersim.control.mpc.MPCSettings`, the ``[mpc]`` table, and its sliding-mode
law's :class:`~trailersim.control.smc.SMCSettings`, the ``[smc]`` table) and a builder
``build(scenario, settings) -> controller`` (any controller of :mod:`trailersim.control.base`).
A :class:`ControllerSpec` holds all of a controller's settings: ``kind``, ``settings``, and
``mpc`` / ``smc`` for the kinds built on those layers; a builder reads them from
``scenario.controller``. Built in:

- ``"paper"``: the paper's cascade, the LTV-MPC (``spec.mpc``) over the SMC (``spec.smc``); no
  further settings;
- ``"dob"``: the same MPC over the sliding-mode law with the disturbance estimated by an observer
  (:class:`~trailersim.control.dob.DOBTorque`), designed with the scenario's actuator limits
  (anti-windup; the MPC's moves bounded by the implied accelerations,
  :class:`~trailersim.control.aware.LimitAwareMPC`) and its measurement delay (a predictor,
  :class:`~trailersim.control.aware.Predicted`), each switchable in :class:`DOBSettings`;
- ``"corridor"``: the MPC with the site's obstacles as softened constraints on the predicted
  bodies (:class:`~trailersim.control.corridor.CorridorMPC`, docs/corridors.md) over the SMC;
- ``"nmpc"``, ``"nmpc_corridor"``: the nonlinear MPC (docs/nmpc.md), without and with the site's
  obstacles as constraints (:class:`~trailersim.control.nmpc_corridor.NMPCCorridor`), over the
  SMC (``spec.smc``; no ``mpc``: the NLP's horizon and weights are its own settings);
- ``"hitch_cascade"``: the reversing cascade for one trailer (the active one's commanded as a
  passive axle), its velocities tracked by the SMC (``spec.smc``; no ``mpc``).

Another module adds a kind with one call::

    register_controller("nmpc", build_nmpc, NMPCSettings, "nonlinear MPC over the SMC")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from trailersim.control.mpc_settings import MPCSettings
from trailersim.control.smc import SMCSettings
from trailersim.errors import SettingsError

__all__ = ["ControllerKind", "ControllerSpec", "CONTROLLERS", "LAYERS", "register_controller",
           "controller_from_spec"]

#: The paper's layers a kind may build on: the spec's field -> its settings class.
LAYERS = {"mpc": MPCSettings, "smc": SMCSettings}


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
    #: The paper's layers the kind builds on (keys of :data:`LAYERS`): the spec's ``mpc`` and
    #: ``smc`` it reads.
    layers: tuple[str, ...] = ("mpc", "smc")

    def applies_to(self, model) -> bool:
        """The kind is made for ``model`` (a :class:`~trailersim.model.VehicleModel`)."""
        return self.applies is None or bool(self.applies(model))


#: kind -> :class:`ControllerKind`, in registration order.
CONTROLLERS: dict[str, ControllerKind] = {}


def register_controller(kind: str, build: Callable[[Any, Any], Any], settings: type | None = None,
                        description: str = "", applies: Callable[[Any], bool] | None = None,
                        layers: tuple[str, ...] = ("mpc", "smc")) -> ControllerKind:
    """Register (or replace) a controller kind.

    Parameters
    ----------
    kind : str
        The name written in scenario files and in ``trailersim compare --controllers``
        (letters, digits, ``_``, ``-``).
    build : callable
        ``build(scenario, settings) -> controller``; the layers' settings are
        ``scenario.controller.mpc`` and ``.smc``. A builder that returns None gets the paper's
        cascade with them.
    settings : dataclass type, optional
        The kind's settings (a frozen dataclass whose defaults build a valid instance; its fields
        are the keys of the ``[controller]`` table). None: the kind takes no settings.
    description : str
        One line, shown by ``trailersim compare --help`` and in docs.
    applies : callable, optional
        ``applies(model) -> bool``: the vehicles the kind is made for (default: any); the
        others are left out of ``trailersim compare`` unless named.
    layers : tuple of str
        The paper's layers the kind builds on, of ``("mpc", "smc")`` (default both): its spec
        carries their settings (the ``[mpc]`` and ``[smc]`` tables of a file); a kind without one
        refuses it in its spec and ignores the scenario's ``mpc=`` / ``smc=``.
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
    if isinstance(layers, str) or not all(isinstance(x, str) and x in LAYERS
                                          for x in tuple(layers)):
        raise SettingsError(f"controller kind {kind!r}: layers = {layers!r} is invalid: give a "
                            f"tuple of {tuple(LAYERS)}")
    entry = ControllerKind(kind, build, settings, description, applies, tuple(layers))
    CONTROLLERS[kind] = entry
    return entry


@dataclass(frozen=True, eq=False)
class ControllerSpec:
    """Which controller a scenario runs, with all its settings.

    Attributes
    ----------
    kind : str
        A key of :data:`CONTROLLERS` (default ``"paper"``).
    settings : dataclass instance or None
        The kind's own settings (the ``[controller]`` keys); None: its defaults.
    mpc : MPCSettings or None
        The settings of the paper's LTV-MPC (eqs. 17-29; ``[mpc]``), for a kind built on it
        (``paper``, ``dob``, ``corridor``). None: not given — in a scenario, the scenario's
        (its ``mpc=``, its file's ``[mpc]``, or the controller's it replaces in
        :meth:`Scenario.replace <trailersim.Scenario.replace>`), the paper's (Section 6)
        otherwise; a scenario's controller always holds them. Must be None for a kind without it.
    smc : SMCSettings or None
        The settings of the paper's sliding-mode law (eqs. 30-45; ``[smc]``), for a kind built
        on it (every built-in kind), None as for ``mpc``.

    Two specs are equal when they run the same controller: a layer left None counts as the
    paper's settings (``ControllerSpec("paper") == Scenario().controller``).

    Examples
    --------
    >>> from trailersim.control.mpc import MPCSettings
    >>> ControllerSpec("dob", mpc=MPCSettings(Np=10)).mpc.Np
    10
    """

    kind: str = "paper"
    settings: Any = None
    mpc: MPCSettings | None = None
    smc: SMCSettings | None = None

    def __post_init__(self) -> None:
        entry = CONTROLLERS.get(self.kind) if isinstance(self.kind, str) else None
        if entry is None:
            raise SettingsError(f"ControllerSpec.kind = {self.kind!r} is invalid: choose one of "
                                f"{tuple(CONTROLLERS)}")
        for name, cls in LAYERS.items():
            value = getattr(self, name)
            if name not in entry.layers:
                if value is not None:
                    raise SettingsError(
                        f"ControllerSpec.{name} = {value!r} is invalid: the controller "
                        f"{self.kind!r} has no {_LAYER_NAMES[name]}; leave it None")
            elif value is not None and not isinstance(value, cls):
                raise SettingsError(f"ControllerSpec.{name} = {value!r} is invalid: give "
                                    f"{cls.__name__} (or None: the paper's)")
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

    def _key(self) -> tuple:
        r = self.resolved()
        return (r.kind, r.settings, r.mpc, r.smc)

    def __eq__(self, other) -> bool:
        if not isinstance(other, ControllerSpec):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def layers(self) -> tuple[str, ...]:
        """The paper's layers this kind builds on (of ``"mpc"``, ``"smc"``)."""
        return CONTROLLERS[self.kind].layers

    def resolved(self, given: ControllerSpec | None = None, **layers) -> ControllerSpec:
        """This spec with every layer it builds on set: from ``layers`` (``mpc=``, ``smc=``, not
        None), else its own, else ``given``'s (a spec it replaces), else the paper's defaults.
        A layer the kind does not build on is ignored (the ``nmpc`` kind has no LTV-MPC)."""
        changes = {}
        for name in self.layers:
            value = layers.get(name)
            if value is None:
                value = getattr(self, name)
            if value is None and given is not None:
                value = getattr(given, name, None)
            if value is None:
                value = LAYERS[name]()
            if value is not getattr(self, name):
                changes[name] = value
        return self.replace(**changes) if changes else self


_LAYER_NAMES = {"mpc": "LTV-MPC of the paper (its settings are its kind's own)",
                "smc": "sliding-mode torque layer of the paper"}


def controller_from_spec(spec: ControllerSpec, scenario, **options):
    """The controller ``spec`` names, built for ``scenario`` (whose controller becomes ``spec``
    when it is another). ``options`` go to the kind's builder as keywords (the paper's takes
    ``fail_at``, MPC steps whose QP is treated as failed)."""
    if not isinstance(spec, ControllerSpec):
        raise SettingsError(f"controller spec = {spec!r} is invalid: give a ControllerSpec")
    if scenario.controller != spec:
        scenario = scenario.replace(controller=spec)
    return CONTROLLERS[spec.kind].build(scenario, spec.settings, **options)


def _build_paper(scenario, settings, fail_at=()):
    from trailersim.control.cascade import Cascade

    spec = scenario.controller
    return Cascade.paper(spec.mpc, spec.smc, fail_at=fail_at)


def _build_dob(scenario, settings):
    from trailersim.control.aware import LimitAwareMPC, Predicted
    from trailersim.control.cascade import Cascade, MPCPosture
    from trailersim.control.dob import DOBTorque

    spec = scenario.controller
    posture = (LimitAwareMPC(spec.mpc, settings.move_margin) if settings.know_limits
               else MPCPosture(spec.mpc))
    cascade = Cascade(posture, DOBTorque(spec.smc, settings))
    return Predicted(cascade, delay=None if settings.know_delay else 0.0)


def _build_nmpc(scenario, settings):
    from trailersim.control.cascade import Cascade, SlidingModeTorque
    from trailersim.control.nmpc import NonlinearMPC

    return Cascade(NonlinearMPC(settings), SlidingModeTorque(scenario.controller.smc))


def _build_corridor(scenario, settings):
    from trailersim.control.cascade import Cascade, SlidingModeTorque
    from trailersim.control.corridor import CorridorMPC

    spec = scenario.controller
    return Cascade(CorridorMPC(spec.mpc, settings), SlidingModeTorque(spec.smc))


def _build_nmpc_corridor(scenario, settings):
    from trailersim.control.cascade import Cascade, SlidingModeTorque
    from trailersim.control.nmpc_corridor import NMPCCorridor

    return Cascade(NMPCCorridor(settings), SlidingModeTorque(scenario.controller.smc))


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
                        "paper's SMC", applies=lambda m: m.n_trailers == 1, layers=("smc",))
    register_controller("corridor", _build_corridor, CorridorSettings,
                        "the paper's MPC with the site's obstacles as softened half-planes on the "
                        "predicted bodies (docs/corridors.md) over the paper's SMC",
                        applies=lambda m: m.steered_trailer and m.n_trailers == 1)
    register_controller("nmpc_corridor", _build_nmpc_corridor, NMPCCorridorSettings,
                        "the nonlinear MPC with the site's obstacles as softened half-planes on "
                        "the predicted body discs (docs/nmpc.md §9) over the paper's SMC",
                        applies=lambda m: m.steered_trailer and m.n_trailers == 1,
                        layers=("smc",))
    register_controller("hitch_cascade", _build_hitch_cascade, HitchCascadeSettings,
                        "the reversing cascade for one trailer, passive or steered as a passive "
                        "axle (Evestedt et al. 2016; docs/reversing.md)",
                        applies=lambda m: not m.steered_trailer and m.n_trailers == 1,
                        layers=("smc",))


_register_builtins()
