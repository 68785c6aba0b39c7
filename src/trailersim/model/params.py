"""Physical parameters of the tractor-trailer vehicle (the paper's Table 3).

One frozen, validated dataclass, :class:`VehicleParams`, holds the thirteen geometric and inertial
parameters of the vehicle. The four lumped quantities the dynamics use (m0, A, Iφ, Iθ, appendix
eq. 54) are computed from them on access, never stored, so they cannot disagree with the fields.

References
----------
.. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class of active
   articulated tractor-trailer vehicle with on-axle structure", European Journal of Control (2020),
   doi:10.1016/j.ejcon.2019.12.003. Table 3 (values), appendix eqs. 50-54 (derived quantities).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any, ClassVar

from trailersim.errors import ParameterError

__all__ = ["VehicleParams"]


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class VehicleParams:
    """Geometry and inertia of the tractor-trailer vehicle, SI units.

    Points (see the paper's Fig. 2): P is the midpoint of the tractor axle and also the hitch,
    Pc the tractor centroid (ahead of P), K the midpoint of the trailer axle, Kc the trailer
    centroid (on the segment K-P). All fields are keyword-only; ``VehicleParams.paper()`` gives
    the paper's values. Integers are accepted and stored as ``float``.

    Attributes
    ----------
    a : float
        Distance from the trailer axle midpoint K to the trailer centroid Kc, measured toward the
        hitch P [m]. ``0 <= a < d``; 0 puts the trailer centroid on its axle (the paper's value).
    b : float
        Half the track width: distance from an axle midpoint to each of its wheels, the same for
        tractor and trailer [m]. ``> 0``.
    d : float
        Distance from the hitch P to the trailer axle midpoint K [m]. ``> 0``.
    l : float
        Distance from the hitch P (tractor axle midpoint) forward to the tractor centroid Pc [m].
        ``>= 0``; 0 puts the tractor centroid on its axle.
    r : float
        Wheel radius, tractor driving wheels [m]. ``> 0``.
    m1 : float
        Mass of the tractor body, wheels excluded [kg]. ``> 0``.
    m2 : float
        Mass of the trailer body, wheels excluded [kg]. ``> 0``.
    m3 : float
        Mass of one tractor wheel [kg]. ``>= 0``; 0 lumps the wheels into the body.
    m4 : float
        Mass of one trailer wheel [kg]. ``>= 0``; 0 lumps the wheels into the body.
    Iw : float
        Moment of inertia of one tractor wheel about the vertical axis [kg m²]. ``>= 0``.
    Itw : float
        Moment of inertia of one trailer wheel about the vertical axis [kg m²]. ``>= 0``.
    J1 : float
        Moment of inertia of the tractor body about the vertical axis through Pc [kg m²]. ``> 0``.
    J2 : float
        Moment of inertia of the trailer body about the vertical axis through Kc [kg m²]. ``> 0``.

    Raises
    ------
    trailersim.errors.ParameterError
        If a field is not a finite real number (``bool``, ``str``, complex, NaN and ±inf are
        refused), is outside its range above, or ``a >= d``, or if the fields are so large that
        a derived quantity (m0, A, Iφ, Iθ or m0 Iθ − A²) overflows. The message names the
        field(s), the value(s) and the valid range.

    Notes
    -----
    Why some fields may be zero: the wheel masses and wheel inertias (m3, m4, Iw, Itw) may be
    idealised away (massless wheels, their mass lumped into the bodies), and the centroid offsets
    l and a are zero when a centroid sits on its axle, as the paper's trailer does (a = 0). The
    bodies themselves must have mass and yaw inertia (m1, m2, J1, J2 > 0): that is what makes
    the inertia matrix M(q) positive definite for every configuration (the paper's Property 1),
    and the geometric lengths b, d, r divide the dynamics (N(q) has 1/r, the passive trailer's
    yaw rate has 1/d), so they must be positive.

    The derived quantities (:attr:`m0`, :attr:`A`, :attr:`I_phi`, :attr:`I_theta`) are
    properties. Their positivity, and that of β = m0 Iθ − A² sin²(φ − θ) at every hitch angle,
    follows from the field ranges above (Cauchy-Schwarz gives A² < m0 Iθ when m1 > 0); it is
    checked again after the fields so that a future change to the formulas cannot slip through.

    References
    ----------
    .. [1] Liu, Yue, Guo, Zhang, European Journal of Control (2020),
       doi:10.1016/j.ejcon.2019.12.003, Table 3 and appendix eqs. 50-54.

    Examples
    --------
    >>> p = VehicleParams.paper()
    >>> round(p.m0, 12), round(p.A, 12), round(p.I_phi, 12), round(p.I_theta, 12)
    (2.49, 0.356, 0.00673, 0.143924)
    >>> p.replace(m2=1.0).m2
    1.0
    """

    a: float
    b: float
    d: float
    l: float
    r: float
    m1: float
    m2: float
    m3: float
    m4: float
    Iw: float
    Itw: float
    J1: float
    J2: float

    # field name -> (unit, kind of quantity, strictly positive?)
    _RULES: ClassVar[dict[str, tuple[str, str, bool]]] = {
        "a": ("m", "a centroid offset", False),
        "b": ("m", "a length", True),
        "d": ("m", "a length", True),
        "l": ("m", "a centroid offset", False),
        "r": ("m", "a length", True),
        "m1": ("kg", "a mass", True),
        "m2": ("kg", "a mass", True),
        "m3": ("kg", "a wheel mass", False),
        "m4": ("kg", "a wheel mass", False),
        "Iw": ("kg m^2", "a wheel inertia", False),
        "Itw": ("kg m^2", "a wheel inertia", False),
        "J1": ("kg m^2", "a body inertia", True),
        "J2": ("kg m^2", "a body inertia", True),
    }

    def __post_init__(self) -> None:
        for name, (unit, kind, strict) in self._RULES.items():
            value = _as_real(name, getattr(self, name))
            in_range = value > 0.0 if strict else value >= 0.0
            if not (math.isfinite(value) and in_range):
                raise ParameterError(
                    f"VehicleParams.{name} = {value!r} {unit} is invalid: {kind} must be a "
                    f"finite number {'> 0' if strict else '>= 0'}"
                )
            object.__setattr__(self, name, value)
        if not self.a < self.d:
            raise ParameterError(
                f"VehicleParams.a = {self.a!r} m is invalid with d = {self.d!r} m: the trailer "
                f"centroid Kc must lie between the trailer axle K and the hitch P, 0 <= a < d"
            )
        # Finite fields can still overflow the derived quantities (``b = 1e308`` gives
        # b**2 = inf, which Python's float power raises as OverflowError): refuse them, naming
        # the fields each derived quantity is made of.
        for name, formula, used in _DERIVED:
            try:
                value = float(getattr(self, name))
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                values = ", ".join(f"{f} = {getattr(self, f)!r}" for f in used)
                raise ParameterError(
                    f"VehicleParams.{name} = {formula} overflows with {values}: these fields "
                    f"are far outside any physical range; give values whose derived "
                    f"quantities are finite"
                )
        # Implied by the ranges above; kept as a guard on the formulas (see Notes).
        for name, value in (("m0", self.m0), ("I_phi", self.I_phi), ("I_theta", self.I_theta)):
            if not value > 0.0:  # pragma: no cover - unreachable with valid fields
                raise ParameterError(
                    f"VehicleParams.{name} = {value!r} (derived) is invalid: must be > 0"
                )
        try:
            det = self.m0 * self.I_theta - self.A**2
        except OverflowError:
            det = math.inf
        if not math.isfinite(det):
            raise ParameterError(
                f"VehicleParams: m0 * I_theta - A**2 overflows with m0 = {self.m0!r}, "
                f"I_theta = {self.I_theta!r}, A = {self.A!r}: the masses and lengths are far "
                f"outside any physical range; give values whose derived quantities are finite"
            )
        if not det > 0.0:  # pragma: no cover - unreachable with valid fields
            raise ParameterError(
                f"VehicleParams: m0 * I_theta - A**2 = {det!r} "
                f"is invalid: the reduced inertia matrix must be positive definite (> 0)"
            )

    # ------------------------------------------------------------------ derived (eq. 54)
    @property
    def m0(self) -> float:
        """Total mass m0 = m1 + m2 + 2 m3 + 2 m4 [kg] (appendix, after eq. 54)."""
        return self.m1 + self.m2 + 2.0 * self.m3 + 2.0 * self.m4

    @property
    def A(self) -> float:
        """First moment of the trailer about P, A = m2 (d − a) + 2 m4 d [kg m] (eq. 54)."""
        return self.m2 * (self.d - self.a) + 2.0 * self.m4 * self.d

    @property
    def I_phi(self) -> float:
        """Tractor yaw inertia about P, Iφ = m1 l² + J1 + 2 m3 b² + 2 Iw [kg m²] (eq. 54)."""
        return self.m1 * self.l**2 + self.J1 + 2.0 * self.m3 * self.b**2 + 2.0 * self.Iw

    @property
    def I_theta(self) -> float:
        """Trailer yaw inertia about P [kg m²] (eq. 54).

        Iθ = m2 (d − a)² + J2 + 2 m4 d² + 2 m4 b² + 2 Itw.
        """
        return (
            self.m2 * (self.d - self.a) ** 2
            + self.J2
            + 2.0 * self.m4 * self.d**2
            + 2.0 * self.m4 * self.b**2
            + 2.0 * self.Itw
        )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def paper(cls) -> VehicleParams:
        """The paper's vehicle (Table 3).

        Returns
        -------
        VehicleParams
            a = 0 m, b = 0.06 m, d = 0.4 m, l = 0.03 m, r = 0.05 m, m1 = 1.5 kg, m2 = 0.75 kg,
            m3 = 0.05 kg, m4 = 0.07 kg, Iw = Itw = 6e-5 kg m², J1 = 0.0049 kg m²,
            J2 = 0.0009 kg m². Derived: m0 = 2.49 kg, A = 0.356 kg m, Iφ = 0.00673 kg m²,
            Iθ = 0.143924 kg m².

        References
        ----------
        .. [1] Liu, Yue, Guo, Zhang, "Trajectory planning and robust tracking control for a class
           of active articulated tractor-trailer vehicle with on-axle structure", European
           Journal of Control (2020), doi:10.1016/j.ejcon.2019.12.003, Table 3.
        """
        return cls(
            a=0.0,
            b=0.06,
            d=0.4,
            l=0.03,
            r=0.05,
            m1=1.5,
            m2=0.75,
            m3=0.05,
            m4=0.07,
            Iw=6e-5,
            Itw=6e-5,
            J1=0.0049,
            J2=0.0009,
        )

    def replace(self, **changes: float) -> VehicleParams:
        """A copy with some fields changed, validated like a new instance.

        Parameters
        ----------
        **changes : float
            New values, by field name.

        Returns
        -------
        VehicleParams

        Raises
        ------
        trailersim.errors.ParameterError
            For an unknown field name (the message lists the valid ones) or an invalid value.
        """
        _check_keys(changes, "VehicleParams.replace()")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """The fields as a plain ``{name: float}`` dict (derived quantities not included)."""
        return {name: getattr(self, name) for name in _field_names()}

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> VehicleParams:
        """Build from a mapping holding exactly the thirteen fields.

        For a partial set of values on top of the paper's, use
        ``VehicleParams.paper().replace(**mapping)``.

        Parameters
        ----------
        mapping : Mapping[str, float]
            ``{field name: value}``, e.g. the output of :meth:`to_dict` or a parsed config file.

        Returns
        -------
        VehicleParams

        Raises
        ------
        trailersim.errors.ParameterError
            For unknown keys (named, with the valid ones listed), missing keys, or invalid values.
        """
        if not isinstance(mapping, Mapping):
            raise ParameterError(
                f"VehicleParams.from_dict() needs a mapping of field names to numbers, "
                f"got {type(mapping).__name__}"
            )
        _check_keys(mapping, "VehicleParams.from_dict()")
        missing = [name for name in _field_names() if name not in mapping]
        if missing:
            raise ParameterError(
                f"VehicleParams.from_dict(): missing field(s) {', '.join(missing)}; all of "
                f"{', '.join(_field_names())} are required (or use "
                f"VehicleParams.paper().replace(**mapping) for a partial set)"
            )
        return cls(**dict(mapping))


# derived quantity -> (formula, fields it is made of), for the overflow check
_DERIVED: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("m0", "m1 + m2 + 2 m3 + 2 m4", ("m1", "m2", "m3", "m4")),
    ("A", "m2 (d - a) + 2 m4 d", ("m2", "m4", "d", "a")),
    ("I_phi", "m1 l^2 + J1 + 2 m3 b^2 + 2 Iw", ("m1", "l", "J1", "m3", "b", "Iw")),
    (
        "I_theta",
        "m2 (d - a)^2 + J2 + 2 m4 d^2 + 2 m4 b^2 + 2 Itw",
        ("m2", "d", "a", "J2", "m4", "b", "Itw"),
    ),
)


def _field_names() -> tuple[str, ...]:
    """Names of the thirteen fields, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(VehicleParams))


def _as_real(name: str, value: object) -> float:
    """``float(value)`` for a real number; ParameterError naming the field otherwise."""
    # bool is an int subclass (numpy's bool is not a number at all): refuse both explicitly,
    # a flag given for a length or mass is a mistake, not the number 1.
    if isinstance(value, bool) or type(value).__name__ in ("bool_", "bool"):
        raise ParameterError(
            f"VehicleParams.{name} = {value!r} is invalid: a bool is not a number; give a "
            f"finite real number"
        )
    if not isinstance(value, numbers.Real):
        raise ParameterError(
            f"VehicleParams.{name} = {value!r} is invalid: must be a finite real number "
            f"(int or float), got {type(value).__name__}"
        )
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range, e.g. 10**400
        raise ParameterError(
            f"VehicleParams.{name} = {value!r} is invalid: too large for a float; give a "
            f"finite real number"
        ) from None


def _check_keys(keys: Mapping[str, Any], where: str) -> None:
    valid = _field_names()
    unknown = [str(k) for k in keys if k not in valid]
    if unknown:
        raise ParameterError(
            f"{where}: unknown field(s) {', '.join(repr(k) for k in unknown)}; valid fields are "
            f"{', '.join(valid)}"
        )
