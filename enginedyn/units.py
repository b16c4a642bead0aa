"""Numbers with units: ``8e5``, ``"8 bar"``, ``"80 mm"``, ``"3000 rpm"`` -> float in SI (pint)."""

from __future__ import annotations

import math
from functools import lru_cache

import pint


@lru_cache(maxsize=1)
def _registry() -> pint.UnitRegistry:
    return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


def to_si(value: object, unit: str) -> float:
    """Return ``value`` as a finite float in ``unit``.

    ``value`` is a number (taken as already in ``unit``), a numeric string such as ``"8e5"``
    or a string with units such as ``"8 bar"``. Raises ``ValueError`` with a short reason.
    """
    if isinstance(value, bool) or value is None:
        raise ValueError(f"expected a number in {unit}, got {value!r}")
    if isinstance(value, (int, float)):
        try:
            number = float(value)
        except OverflowError:
            raise ValueError("number too large to be a float") from None
    elif isinstance(value, str):
        text = value.strip()
        try:
            number = float(text)
        except ValueError:
            number = _parse_quantity(text, unit)
    else:
        raise ValueError(f"expected a number in {unit}, got {type(value).__name__} {value!r}")
    if not math.isfinite(number):
        raise ValueError(f"expected a finite number, got {value!r}")
    return number


def _parse_quantity(text: str, unit: str) -> float:
    ureg = _registry()
    try:
        quantity = ureg.Quantity(text)
    except Exception as exc:  # pint raises many different exception types on bad text
        raise ValueError(f"expected a number or a quantity with units in {unit}, got {text!r}") from exc
    if not isinstance(quantity, pint.Quantity):
        return float(quantity)
    try:
        return float(quantity.to(unit).magnitude)
    except pint.DimensionalityError:
        raise ValueError(f"{text!r} cannot be converted to {unit}") from None
