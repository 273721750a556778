"""The unit parser against hand-derived SI exponents."""

import pytest

from fmus.common.units import base_exponents


@pytest.mark.parametrize(
    "unit, expected",
    [
        ("1", {}),
        ("m/s", {"m": 1, "s": -1}),
        ("kg.m2", {"kg": 1, "m": 2}),
        ("kg/m3", {"kg": 1, "m": -3}),
        ("N.m", {"kg": 1, "m": 2, "s": -2}),
        ("N.m/rad", {"kg": 1, "m": 2, "s": -2, "rad": -1}),
        ("N.m.s/(m.rad)", {"kg": 1, "m": 1, "s": -1, "rad": -1}),
        ("W", {"kg": 1, "m": 2, "s": -3}),
        ("Hz", {"s": -1}),
        ("m2/s", {"m": 2, "s": -1}),
        ("rad/s2", {"rad": 1, "s": -2}),
        ("J/m", {"kg": 1, "m": 1, "s": -2}),
    ],
)
def test_base_exponents(unit, expected):
    assert base_exponents(unit) == expected


@pytest.mark.parametrize("unit", ["mps", "m/ss", "N.m/", "kg..m", "furlong"])
def test_unknown_factor_is_rejected(unit):
    with pytest.raises(ValueError, match="unit"):
        base_exponents(unit)
