# SPDX-License-Identifier: GPL-3.0-or-later
"""Quantity strings at the input boundary (DESIGN section 2).

A case value is either a plain number, taken as SI, or a string "<number> <unit>" such as
"20 g/min", "4 L/min", "45 um", "25 deg" or "193 GPa", converted once, here, to the SI unit of the
field. Conversion goes through pint; for the (usual) multiplicative units the conversion factor is
cached, so that parsing is fast and ``format_quantity`` can check that the string it writes parses
back to exactly the same double (bit-exact dump/load round trip).

Gas flows in L/min are *volumetric* flows at the gas state of the case (``gas.temperature``,
``gas.pressure``; default 293.15 K, 101325 Pa), not "standard" litres: "4 L/min" is 4 litres per
minute of argon at that state. The gas is incompressible in the model, so no conversion to another
state is made.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache

import pint

__all__ = ["ureg", "parse_quantity", "format_quantity", "to_display", "UnitError"]

def _registry() -> pint.UnitRegistry:
    # pint's on-disk cache of the parsed definitions cuts the registry build from ~0.5 s to
    # ~0.06 s; where the user cache folder cannot be written, build it without the cache.
    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # pragma: no cover - depends on the file system
        return pint.UnitRegistry()


#: The unit registry of powderstream (one per process; pint registries do not mix).
ureg = _registry()

# "<number> <unit>": the number is a float literal (sign, decimals, exponent) and the rest the unit.
_NUMBER_UNIT = re.compile(
    r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?inf|nan)\s*(.*?)\s*$", re.IGNORECASE
)


class UnitError(ValueError):
    """A quantity string that cannot be read or has the wrong dimension (a ValueError so that
    pydantic reports it with the key path)."""


@lru_cache(maxsize=512)
def _factor(unit: str, si: str) -> tuple[float, float] | None:
    """Conversion (scale, offset) from ``unit`` to ``si``: value_si = scale * value + offset.

    Returns None if the unit is not multiplicative (then pint converts each value); raises
    UnitError for an unknown unit or a wrong dimension.
    """
    try:
        target = ureg.Unit(si) if si else ureg.dimensionless
    except Exception as exc:  # pragma: no cover - a bug in a field declaration, not user input
        raise RuntimeError(f"bad SI unit {si!r} in a field declaration") from exc
    try:
        src = ureg.Unit(unit) if unit else ureg.dimensionless
    except Exception:
        raise UnitError(f"unknown unit {unit!r}") from None
    if src.dimensionality != target.dimensionality:
        want = str(target.dimensionality) if si else "dimensionless"
        have = str(src.dimensionality) if unit else "dimensionless"
        raise UnitError(
            f"unit {unit or '(none)'!r} has dimension {have}, expected a unit of {want} "
            f"(SI: {si or '1'})"
        )
    try:
        one = ureg.Quantity(1.0, src).to(target).magnitude
        zero = ureg.Quantity(0.0, src).to(target).magnitude
    except pint.errors.OffsetUnitCalculusError:  # pragma: no cover - pint converts offsets here
        return None
    scale = one - zero
    if zero != 0.0:
        return None  # offset unit (degC, degF): converted by pint value by value
    return float(scale), 0.0


def parse_quantity(value: object, si: str) -> float:
    """Convert a case value to a float in the SI unit ``si`` ("" for dimensionless).

    A plain int/float is already SI. A string is "<number> <unit>"; the unit must have the
    dimension of ``si``. Booleans are refused (TOML ``true`` is not a number).
    """
    if isinstance(value, bool):
        raise UnitError("expected a number or a quantity string, got a boolean")
    if isinstance(value, (int, float)):
        return float(value)
    if not isinstance(value, str):
        raise UnitError(
            f"expected a number (SI: {si or 'dimensionless'}) or a quantity string such as "
            f"'{_example(si)}', got {type(value).__name__}"
        )
    m = _NUMBER_UNIT.match(value)
    if m is None:
        raise UnitError(
            f"cannot read {value!r} as '<number> <unit>' (for example '{_example(si)}')"
        )
    number, unit = float(m.group(1)), m.group(2).strip()
    if unit == "%":
        unit = "percent"
    f = _factor(unit, si)
    if f is None:
        return float(ureg.Quantity(number, unit).to(si).magnitude)
    return _scale(number, f[0])


def _scale(number: float, factor: float) -> float:
    """``number * factor``, correctly rounded when ``factor`` is the reciprocal of an integer.

    Why: small prefixes are not exact in binary (1e-6 is not), so 45 * 1e-6 gives
    4.4999999999999996e-05 while the user wrote 45 um = 4.5e-05. Dividing by the exact integer
    1e6 rounds once and gives the nearest double to the decimal value.
    """
    if 0.0 < factor < 1.0:
        inv = 1.0 / factor
        k = round(inv)
        if k > 0 and abs(inv - k) <= 1e-12 * inv:
            return number / k
    return number * factor


def to_display(value_si: float, si: str, display: str) -> float:
    """``value_si`` [si] expressed in ``display`` (same dimension)."""
    f = _factor(display, si)
    if f is None:
        return float(ureg.Quantity(value_si, si).to(display).magnitude)
    if 0.0 < f[0] < 1.0 and abs(1.0 / f[0] - round(1.0 / f[0])) <= 1e-12 / f[0]:
        return value_si * round(1.0 / f[0])  # exact integer multiplier, see _scale
    return value_si / f[0]


def format_quantity(value_si: float, si: str, display: str | None) -> str | float:
    """The readable form of ``value_si`` for a case file: "20 g/min" in the display unit.

    The shortest decimal that parses back to exactly ``value_si`` is chosen; if no display string
    does (a rare round-off case) the plain SI number is returned, which always round-trips.
    """
    if not display or not math.isfinite(value_si):
        return value_si
    x = to_display(value_si, si, display)
    for digits in range(6, 18):
        s = f"{x:.{digits}g}"
        text = f"{s} {display}"
        if parse_quantity(text, si) == value_si:
            return text
    return value_si


def _example(si: str) -> str:
    return {
        "kg/s": "20 g/min",
        "m^3/s": "4 L/min",
        "m": "45 um",
        "rad": "25 deg",
        "Pa": "193 GPa",
        "s": "10 ms",
        "K": "293.15 K",
        "m/s": "8 m/s",
    }.get(si, f"1 {si}" if si else "0.5")
