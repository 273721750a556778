"""SI units of the FMU variables, as FMI 2.0 ``<Unit>`` definitions.

A unit is written as dot-separated factors with optional integer exponents, one optional ``/`` and a
parenthesised denominator where it has several factors: ``m/s``, ``kg.m2``, ``N.m/rad``, ``N.m.s/(m.rad)``.
The factors below are enough for this project; an unknown factor is an error at build time, so a typo
never reaches a model description.
"""

from __future__ import annotations

import re

# Exponents of the FMI 2.0 base units (kg, m, s, A, K, mol, cd, rad) for each known factor.
_FACTORS: dict[str, dict[str, int]] = {
    "1": {},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "Hz": {"s": -1},
}
_TOKEN = re.compile(r"^([A-Za-z]+|1)(-?\d+)?$")
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _factor_exponents(part: str, unit: str) -> dict[str, int]:
    exps: dict[str, int] = {}
    for token in part.split("."):
        match = _TOKEN.match(token)
        if not match or match.group(1) not in _FACTORS:
            raise ValueError(f"unit {unit!r}: unknown factor {token!r}")
        power = int(match.group(2) or 1)
        for base, e in _FACTORS[match.group(1)].items():
            exps[base] = exps.get(base, 0) + e * power
    return exps


def base_exponents(unit: str) -> dict[str, int]:
    """Exponents of the SI base units of ``unit``.

    Parameters
    ----------
    unit : str
        Unit string such as ``"N.m/rad"``.

    Returns
    -------
    dict of str to int
        Non-zero exponents by FMI base-unit name (``{"kg": 1, "m": 2, "s": -2, "rad": -1}``).
    """
    num, slash, den = unit.partition("/")
    exps = _factor_exponents(num, unit)
    if slash:
        den = den.removeprefix("(").removesuffix(")")
        for base, e in _factor_exponents(den, unit).items():
            exps[base] = exps.get(base, 0) - e
    return {b: exps[b] for b in BASE_UNITS if exps.get(b)}
