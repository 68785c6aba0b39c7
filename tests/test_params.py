"""Tests of trailersim.model.params: the paper's Table 3, derived quantities, validation, round
trips."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trailersim.errors import ParameterError
from trailersim.model.params import VehicleParams

# Table 3 of Liu, Yue, Guo, Zhang (2020), transcribed independently of params.py.
TABLE_3 = {
    "a": 0.0,
    "b": 0.06,
    "d": 0.4,
    "l": 0.03,
    "r": 0.05,
    "m1": 1.5,
    "m2": 0.75,
    "m3": 0.05,
    "m4": 0.07,
    "Iw": 6e-5,
    "Itw": 6e-5,
    "J1": 0.0049,
    "J2": 0.0009,
}
UNITS = {
    "a": "m",
    "b": "m",
    "d": "m",
    "l": "m",
    "r": "m",
    "m1": "kg",
    "m2": "kg",
    "m3": "kg",
    "m4": "kg",
    "Iw": "kg m^2",
    "Itw": "kg m^2",
    "J1": "kg m^2",
    "J2": "kg m^2",
}
STRICTLY_POSITIVE = ("b", "d", "r", "m1", "m2", "J1", "J2")
ZERO_ALLOWED = ("a", "l", "m3", "m4", "Iw", "Itw")


def test_paper_preset_is_table_3():
    assert VehicleParams.paper().to_dict() == TABLE_3


def test_derived_quantities_match_the_paper():
    # The paper states m0 = 2.49 kg, A = 0.356 kg m, I_phi = 0.00673 kg m^2,
    # I_theta = 0.143924 kg m^2 (text after appendix eq. 54; docs/model.md §1).
    p = VehicleParams.paper()
    assert math.isclose(p.m0, 2.49, rel_tol=1e-12)
    assert math.isclose(p.A, 0.356, rel_tol=1e-12)
    assert math.isclose(p.I_phi, 0.00673, rel_tol=1e-12)
    assert math.isclose(p.I_theta, 0.143924, rel_tol=1e-12)


def test_derived_quantities_with_nonzero_a_as_body_sums():
    # With a != 0 (unlike the paper), check each lumped quantity as the sum over the bodies of
    # mass, first moment about P and yaw inertia about P (parallel-axis theorem), term by term.
    p = VehicleParams.paper().replace(a=0.1, l=0.04)
    d_kc = p.d - p.a  # distance P to trailer centroid
    wheel_dist2_trailer = p.d**2 + p.b**2  # P to a trailer wheel, squared
    assert math.isclose(p.m0, 1.5 + 0.75 + 2 * 0.05 + 2 * 0.07, rel_tol=1e-14)
    assert math.isclose(p.A, 0.75 * d_kc + 2 * 0.07 * 0.4, rel_tol=1e-14)
    assert math.isclose(
        p.I_phi, (1.5 * 0.04**2 + 0.0049) + 2 * (0.05 * 0.06**2 + 6e-5), rel_tol=1e-14
    )
    assert math.isclose(
        p.I_theta,
        (0.75 * d_kc**2 + 0.0009) + 2 * (0.07 * wheel_dist2_trailer + 6e-5),
        rel_tol=1e-14,
    )


def test_derived_quantities_are_not_stored():
    p = VehicleParams.paper()
    assert "m0" not in p.to_dict()
    assert not any(f.name in {"m0", "A", "I_phi", "I_theta"} for f in dataclasses.fields(p))
    assert p.replace(m1=2.0).m0 == pytest.approx(2.99, rel=1e-12)


def test_frozen():
    p = VehicleParams.paper()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.m1 = 2.0  # type: ignore[misc]


def test_keyword_only():
    with pytest.raises(TypeError):
        VehicleParams(*TABLE_3.values())  # type: ignore[misc]


def test_ints_are_converted_to_float():
    p = VehicleParams.paper().replace(m1=2, a=0)
    assert type(p.m1) is float and p.m1 == 2.0
    assert type(p.a) is float
    q = VehicleParams.paper().replace(m2=np.int64(3), J1=np.float32(0.5))
    assert type(q.m2) is float and type(q.J1) is float


@pytest.mark.parametrize("name", ZERO_ALLOWED)
def test_zero_allowed(name):
    p = VehicleParams.paper().replace(**{name: 0})
    assert getattr(p, name) == 0.0


def test_all_zero_allowed_at_once_still_positive_definite():
    p = VehicleParams.paper().replace(**{name: 0.0 for name in ZERO_ALLOWED})
    assert p.m0 > 0 and p.I_phi > 0 and p.I_theta > 0
    assert p.m0 * p.I_theta - p.A**2 > 0


def _assert_message(exc_info, *fragments):
    msg = str(exc_info.value)
    for fragment in fragments:
        assert fragment in msg, f"{fragment!r} not in {msg!r}"


def test_negative_mass():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(m1=-1.0)
    _assert_message(exc, "VehicleParams.m1", "-1.0", "kg", "> 0")
    assert str(exc.value) == (
        "VehicleParams.m1 = -1.0 kg is invalid: a mass must be a finite number > 0"
    )


@pytest.mark.parametrize("name", STRICTLY_POSITIVE)
def test_zero_strictly_positive_field(name):
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(**{name: 0.0})
    _assert_message(exc, f"VehicleParams.{name}", "0.0", UNITS[name], "> 0")


@pytest.mark.parametrize("name", ZERO_ALLOWED)
def test_negative_nonnegative_field(name):
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(**{name: -0.01})
    _assert_message(exc, f"VehicleParams.{name}", "-0.01", UNITS[name], ">= 0")


def test_zero_length():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(d=0)
    _assert_message(exc, "VehicleParams.d", "0.0 m", "length", "> 0")


def test_nan():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(J2=float("nan"))
    _assert_message(exc, "VehicleParams.J2", "nan", "finite")


@pytest.mark.parametrize("value", [math.inf, -math.inf])
def test_inf(value):
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(r=value)
    _assert_message(exc, "VehicleParams.r", repr(value), "finite")


@pytest.mark.parametrize("a", [0.4, 0.5])
def test_a_not_less_than_d(a):
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(a=a)  # d = 0.4
    _assert_message(exc, "VehicleParams.a", repr(a), "d = 0.4", "a < d")


def test_a_just_below_d_is_valid():
    assert VehicleParams.paper().replace(a=0.399).a == 0.399


def test_string():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(b="0.06")
    _assert_message(exc, "VehicleParams.b", "'0.06'", "str")


@pytest.mark.parametrize("value", [True, False, np.bool_(True)])
def test_bool(value):
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(m2=value)
    _assert_message(exc, "VehicleParams.m2", repr(value), "bool")


def test_complex():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(l=0.03 + 0j)
    _assert_message(exc, "VehicleParams.l", "0.03+0j", "complex")


def test_none():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(Iw=None)
    _assert_message(exc, "VehicleParams.Iw", "None")


def test_parameter_error_is_value_error():
    with pytest.raises(ValueError):
        VehicleParams.paper().replace(m3=-1)


def test_unknown_field_in_replace():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.paper().replace(mass=1.0)
    _assert_message(exc, "'mass'", "unknown", "m1", "J2")


def test_unknown_key_in_from_dict():
    data = {**TABLE_3, "track": 0.12, "m_1": 1.0}
    with pytest.raises(ParameterError) as exc:
        VehicleParams.from_dict(data)
    _assert_message(exc, "'track'", "'m_1'", "unknown", "Itw")


def test_missing_key_in_from_dict():
    data = {k: v for k, v in TABLE_3.items() if k not in ("J1", "r")}
    with pytest.raises(ParameterError) as exc:
        VehicleParams.from_dict(data)
    _assert_message(exc, "missing", "r", "J1")


def test_from_dict_not_a_mapping():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.from_dict([("a", 0.0)])
    _assert_message(exc, "mapping", "list")


def test_from_dict_validates_values():
    with pytest.raises(ParameterError) as exc:
        VehicleParams.from_dict({**TABLE_3, "m4": -0.07})
    _assert_message(exc, "VehicleParams.m4", "-0.07")


def test_replace_returns_new_and_keeps_original():
    p = VehicleParams.paper()
    q = p.replace(m2=1.0)
    assert q.m2 == 1.0 and p.m2 == 0.75
    assert q.replace(m2=0.75) == p


positive = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False, allow_infinity=False)
nonneg = st.floats(min_value=0.0, max_value=1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None)
@given(
    b=positive,
    d=positive,
    r=positive,
    m1=positive,
    m2=positive,
    J1=positive,
    J2=positive,
    l=nonneg,
    m3=nonneg,
    m4=nonneg,
    Iw=nonneg,
    Itw=nonneg,
    a_frac=st.floats(min_value=0.0, max_value=0.999),
)
def test_round_trip_and_positive_definiteness(a_frac, **fields):
    p = VehicleParams(a=a_frac * fields["d"], **fields)
    assert VehicleParams.from_dict(p.to_dict()) == p
    assert p.m0 > 0 and p.I_phi > 0 and p.I_theta > 0
    # The reduced inertia matrix is positive definite at the worst hitch angle (sin^2 = 1).
    assert p.m0 * p.I_theta - p.A**2 > 0
