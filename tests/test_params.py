"""PaperParams: Table I defaults and validation."""

import math

import pytest

from mm_pin import PaperParams, ParameterError


def test_defaults_are_table_one():
    """The defaults are Table I of the paper and the arm base of section IV."""
    p = PaperParams()
    expected = dict(r=0.075, b=0.171, l1=0.4, l2=0.4, m1=4, m2=4, mc=94, mw=5, Ic=6.609, Im=0.135,
                    Iw=0.010, d=0, xb=0.01, yb=-0.01)
    assert p.as_dict() == pytest.approx(expected)
    assert p.c == pytest.approx(0.075 / (2 * 0.171))
    assert p.reference_point == pytest.approx((math.sqrt(0.32) + 0.01, -0.01))
    assert p.total_mass == pytest.approx(112.0)


@pytest.mark.parametrize("field", ["r", "b", "l1", "l2", "m1", "m2", "mc", "mw", "Ic", "Im", "Iw"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_positive_fields_rejected(field, value):
    """A non-positive mass, length or inertia is rejected, naming the field, value and rule."""
    with pytest.raises(ParameterError) as info:
        PaperParams(**{field: value})
    assert info.value.field == field
    assert f"{field}={value!r}" in str(info.value)
    assert "> 0" in str(info.value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field", ["r", "d", "xb"])
def test_non_finite_rejected(field, value):
    """NaN and infinities are rejected for every field."""
    with pytest.raises(ParameterError, match=f"{field}=.*finite"):
        PaperParams(**{field: value})


def test_negative_d_and_inconsistent_inertias_rejected():
    """``d >= 0``; ``Ic > mc d^2``; a wheel's ``Iw <= 2 Im``."""
    with pytest.raises(ParameterError, match="d=-0.1.*>= 0"):
        PaperParams(d=-0.1)
    with pytest.raises(ParameterError, match="Ic="):
        PaperParams(d=0.3)  # mc d^2 = 8.46 > Ic
    with pytest.raises(ParameterError, match="Iw="):
        PaperParams(Iw=1.0)
    with pytest.raises(ParameterError, match="real number"):
        PaperParams(r="0.1")  # type: ignore[arg-type]


def test_frozen_and_replace():
    """Parameters are immutable; ``replace`` validates the copy."""
    p = PaperParams()
    with pytest.raises(AttributeError):
        p.r = 1.0  # type: ignore[misc]
    assert p.replace(mc=50).mc == 50.0
    with pytest.raises(ParameterError):
        p.replace(mc=-1)


def test_platform_inertia_must_exceed_its_parallel_axis_term():
    """``Ic`` is about P0; the inertia about the centre of mass, ``Ic - mc d^2``, must be positive: equal
    to ``mc d^2`` (a platform with all its mass at one point) is refused, a little more is accepted.
    The values are exact in binary (mc d^2 = 4 * 0.5^2 = 1)."""
    with pytest.raises(ParameterError, match="Ic=.*mc\\*d\\^2"):
        PaperParams(mc=4.0, d=0.5, Ic=1.0)
    assert PaperParams(mc=4.0, d=0.5, Ic=1.0 + 2.0**-20).Ic > 1.0


def test_wheel_axle_inertia_obeys_the_triangle_inequality():
    """A wheel's inertia about its axle is at most twice that about a diameter (``Iw <= 2 Im``, equality
    for a flat disc): ``Iw = 2 Im`` is accepted, ``Iw = 2.5 Im`` refused. Exact binary values."""
    assert PaperParams(Im=0.125, Iw=0.25).Iw == 0.25
    with pytest.raises(ParameterError, match="Iw=.*2\\*Im"):
        PaperParams(Im=0.125, Iw=0.3125)
