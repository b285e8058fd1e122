"""SI unit strings: parsing into base-unit exponents and simple unit algebra.

A unit string is ``"1"`` (dimensionless) or a space-separated product of symbols with an
optional integer exponent suffix, optionally followed by one ``/`` and a denominator product:
``"N/m"``, ``"N s/m"``, ``"N m s/rad"``, ``"kg m2"``, ``"m/s2"``, ``"1/s"``, ``"Pa"``.
``rad`` is kept as its own base unit, as the FMI 2.0 ``BaseUnit`` element allows, so that
N/m and N/rad stay distinguishable.
"""
from __future__ import annotations

import re

from ..errors import CosimError

#: FMI 2.0 ``BaseUnit`` exponent attributes, in schema order.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: Symbols we accept, as base-unit exponents. Only coherent SI units (factor 1), so that a
#: value never needs scaling between FMUs that agree on the dimension.
SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1},
    "mol": {"mol": 1}, "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "Hz": {"s": -1},
}

_FACTOR = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


class UnitError(CosimError, ValueError):
    """A unit string cannot be parsed."""


def _parse_product(text: str, unit: str) -> list[tuple[str, int]]:
    """Split ``"N m2"`` into ``[("N", 1), ("m", 2)]``; ``"1"`` is the empty product."""
    tokens = text.replace("*", " ").split()
    if tokens == ["1"]:
        return []
    factors = []
    for token in tokens:
        match = _FACTOR.match(token)
        if match is None or match.group(1) not in SYMBOLS:
            raise UnitError(f"unit '{unit}': unknown factor '{token}'; "
                            f"known symbols: {', '.join(SYMBOLS)} (exponent as suffix, e.g. m2)")
        factors.append((match.group(1), int(match.group(2) or 1)))
    if not factors:
        raise UnitError(f"unit '{unit}': empty product")
    return factors


def factors(unit: str) -> list[tuple[str, int]]:
    """Return the signed factors of ``unit`` in written order.

    Parameters
    ----------
    unit : str
        Unit string, e.g. ``"N s/m"``.

    Returns
    -------
    list of (str, int)
        ``[("N", 1), ("s", 1), ("m", -1)]`` for ``"N s/m"``.
    """
    parts = unit.strip().split("/")
    if len(parts) > 2 or not parts[0].strip():
        raise UnitError(f"unit '{unit}': use at most one '/' with a numerator ('1/s', not '/s')")
    result = _parse_product(parts[0], unit)
    if len(parts) == 2:
        result += [(sym, -exp) for sym, exp in _parse_product(parts[1], unit)]
    return result


def base_exponents(unit: str) -> dict[str, int]:
    """Return the non-zero base-unit exponents of ``unit``.

    Parameters
    ----------
    unit : str
        Unit string.

    Returns
    -------
    dict
        E.g. ``{"kg": 1, "s": -1}`` for ``"N s/m"``; ``{}`` for ``"1"``.
    """
    total = dict.fromkeys(BASE_UNITS, 0)
    for sym, exp in factors(unit):
        for base, e in SYMBOLS[sym].items():
            total[base] += e * exp
    return {b: e for b, e in total.items() if e}


def _format(signed: list[tuple[str, int]]) -> str:
    """Write signed factors back as ``numerator/denominator``."""
    def product(items):
        return " ".join(s if e == 1 else f"{s}{e}" for s, e in items)
    num = [(s, e) for s, e in signed if e > 0]
    den = [(s, -e) for s, e in signed if e < 0]
    text = product(num) or "1"
    return f"{text}/{product(den)}" if den else text


def ratio(numerator: str, denominator: str) -> str:
    """Unit of ``numerator / denominator``, simplified symbol by symbol.

    Used for Jacobian ports: ``ratio("N", "rad/s") == "N s/rad"``,
    ``ratio("N m", "m") == "N"``, ``ratio("N", "1") == "N"``.

    Parameters
    ----------
    numerator, denominator : str
        Unit strings.

    Returns
    -------
    str
        The quotient, with like symbols merged in first-appearance order.
    """
    merged: dict[str, int] = {}
    for sym, exp in factors(numerator) + [(s, -e) for s, e in factors(denominator)]:
        merged[sym] = merged.get(sym, 0) + exp
    return _format([(s, e) for s, e in merged.items() if e])


def exponent_vector(exponents: dict[str, int]) -> tuple[int, ...]:
    """Exponents as a tuple in :data:`BASE_UNITS` order (zeros included), for comparisons.

    Parameters
    ----------
    exponents : dict
        Base unit -> exponent, e.g. from :func:`base_exponents` or an FMI ``BaseUnit``.

    Returns
    -------
    tuple of int
    """
    return tuple(int(exponents.get(b, 0)) for b in BASE_UNITS)


def same_dimension(a: str, b: str) -> bool:
    """True if the unit strings ``a`` and ``b`` have the same base-unit exponents.

    ``same_dimension("N", "kg m/s2")`` is True, ``same_dimension("N", "N m")`` False; either
    string must parse (:class:`UnitError` otherwise).
    """
    return exponent_vector(base_exponents(a)) == exponent_vector(base_exponents(b))
