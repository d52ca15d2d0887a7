"""Physical quantities at the edges: parse "0.96 mm" / "40 kPa" into SI, format SI for people.

Inside the code everything is SI (m, kg, s, Pa). This module is the only place that knows units.
A dimension is a tuple of exponents of (m, kg, s).
"""

from __future__ import annotations

import math
import re

from .errors import InputError

Dim = tuple[int, int, int]
DIMENSIONLESS: Dim = (0, 0, 0)
LENGTH: Dim = (1, 0, 0)
TIME: Dim = (0, 0, 1)
FREQUENCY: Dim = (0, 0, -1)
PRESSURE: Dim = (-1, 1, -2)
VISCOSITY: Dim = (-1, 1, -1)
DENSITY: Dim = (-3, 1, 0)
FLOW_RATE: Dim = (3, 0, -1)
VOLUME: Dim = (3, 0, 0)
RESISTANCE: Dim = (-4, 1, -1)  # Pa s / m^3
COMPLIANCE: Dim = (4, -1, 2)  # m^3 / Pa
TENSION: Dim = (0, 1, -2)  # N/m: a force per length (a membrane's stress resultant)

_DIM_NAMES = {
    DIMENSIONLESS: "1",
    LENGTH: "m",
    TIME: "s",
    FREQUENCY: "Hz",
    PRESSURE: "Pa",
    VISCOSITY: "Pa s",
    DENSITY: "kg/m^3",
    FLOW_RATE: "m^3/s",
    VOLUME: "m^3",
    RESISTANCE: "Pa s/m^3",
    COMPLIANCE: "m^3/Pa",
    TENSION: "N/m",
}

_KIND = {
    DIMENSIONLESS: "pure number",
    LENGTH: "length",
    TIME: "time",
    FREQUENCY: "frequency",
    PRESSURE: "pressure",
    VISCOSITY: "viscosity",
    DENSITY: "density",
    FLOW_RATE: "flow rate",
    VOLUME: "volume",
    RESISTANCE: "hydraulic resistance",
    COMPLIANCE: "compliance",
    TENSION: "tension (force per length)",
}

# symbol -> (factor to SI, dimension); prefixes are applied on top of these.
_UNITS: dict[str, tuple[float, Dim]] = {
    "m": (1.0, LENGTH),
    "g": (1e-3, (0, 1, 0)),
    "s": (1.0, TIME),
    "Pa": (1.0, PRESSURE),
    "N": (1.0, (1, 1, -2)),
    "Hz": (1.0, FREQUENCY),
    "bar": (1e5, PRESSURE),
    "atm": (101325.0, PRESSURE),
    "psi": (6894.757293168, PRESSURE),
    "l": (1e-3, VOLUME),
    "L": (1e-3, VOLUME),
    "min": (60.0, TIME),
    "h": (3600.0, TIME),
    "P": (0.1, VISCOSITY),
    "1": (1.0, DIMENSIONLESS),
    "%": (0.01, DIMENSIONLESS),
}
_PREFIXES = {
    "G": 1e9,
    "M": 1e6,
    "k": 1e3,
    "d": 1e-1,
    "c": 1e-2,
    "m": 1e-3,
    "u": 1e-6,
    "µ": 1e-6,
    "μ": 1e-6,
    "n": 1e-9,
    "p": 1e-12,
}
_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_FACTOR = re.compile(r"^([^\^\d*/·.\s]+?)(?:\^|\*\*)?([-+]?\d+)?$")


def _unit_symbol(sym: str) -> tuple[float, Dim]:
    if sym in _UNITS:
        return _UNITS[sym]
    for p, f in _PREFIXES.items():
        if sym.startswith(p) and sym[len(p) :] in _UNITS and sym[len(p) :] not in ("1", "%"):
            g, d = _UNITS[sym[len(p) :]]
            return f * g, d
    raise KeyError(sym)


#: largest |exponent| of one unit factor (``m^3``); larger ones are refused, not computed
MAX_EXPONENT = 12


class UnitRangeError(ValueError):
    """A unit expression whose factor to SI is not a finite, non-zero number (``"kPa^999"``)."""


def parse_unit(text: str) -> tuple[float, Dim]:
    """Factor to SI and dimension of a unit expression such as ``"mPa s"``, ``"ml/min"``, ``"kg/m^3"``.

    Factors are separated by spaces, ``*`` or ``·``; a ``/`` puts the next factor in the denominator.
    Exponents are written ``m^3``, ``m**3`` or ``m3``, at most `MAX_EXPONENT` in magnitude.
    Raises ``KeyError`` (an unknown symbol) or `UnitRangeError` (an exponent beyond `MAX_EXPONENT`,
    or a factor that overflows or underflows).
    """
    factor, dim = 1.0, [0, 0, 0]
    tokens = re.findall(r"/|[^\s*·/]+", text.strip())
    sign = 1
    for tok in tokens:
        if tok == "/":
            sign = -1
            continue
        m = _FACTOR.match(tok)
        if not m:
            raise KeyError(tok)
        f, d = _unit_symbol(m.group(1))
        digits = (m.group(2) or "1").lstrip("+-").lstrip("0") or "0"
        if len(digits) > 3 or int(digits) > MAX_EXPONENT:
            raise UnitRangeError(f"exponent of {tok[:20]!r} beyond {MAX_EXPONENT}")
        e = int(m.group(2) or 1) * sign
        try:
            factor *= f**e
        except OverflowError:
            factor = math.inf
        if not (math.isfinite(factor) and factor > 0):
            raise UnitRangeError(f"the factor of {text.strip()[:30]!r} to SI is out of the range of numbers")
        dim = [a + b * e for a, b in zip(dim, d)]
        sign = 1
    return factor, tuple(dim)  # type: ignore[return-value]


def to_si(value, dim: Dim, field: str = "value") -> float:
    """Convert a scene value to SI: a number is taken as SI; a string carries its unit.

    Raises `InputError` naming ``field`` when the string cannot be read or has the wrong dimension.
    """
    if isinstance(value, bool):
        raise InputError(f"{field}: expected a number or a quantity with units, got {value!r}")
    if isinstance(value, (int, float)):
        try:
            return float(value)
        except OverflowError:  # an integer beyond any float
            raise InputError(f"{field}: {str(value)[:20]}... is too large for a number") from None
    if not isinstance(value, str):
        raise InputError(f"{field}: expected a number or a quantity string like '1.2 MPa', got {value!r}")
    m = _NUMBER.match(value)
    if not m:
        raise InputError(f"{field}: cannot read {_shown(value)} as a quantity (expected e.g. '0.96 mm')")
    number, unit = float(m.group(1)), m.group(2)
    if not unit:
        return number
    try:
        factor, d = parse_unit(unit)
    except KeyError as exc:
        raise InputError(f"{field}: unknown unit {_shown(str(exc.args[0]))} in {_shown(value)}") from None
    except UnitRangeError as exc:
        raise InputError(f"{field}: cannot read {_shown(value)} as a quantity ({exc})") from None
    if d != dim:
        raise InputError(
            f"{field}: {_shown(value)} is not a {_KIND.get(dim, 'quantity')} (expected units of {dim_name(dim)})"
        )
    return _scale(m.group(1), factor)


def _shown(value: str) -> str:
    """``repr(value)``, shortened to one readable piece of a line."""
    text = repr(value)
    return text if len(text) <= 40 else text[:30] + "..." + text[-6:]


def _scale(number_text: str, factor: float) -> float:
    """number * factor, correctly rounded when the factor is a power of ten ('0.96 mm' == 0.00096)."""
    exponent = math.log10(factor)
    if abs(exponent - round(exponent)) < 1e-12:
        return (
            float(f"{number_text}e{round(exponent)}")
            if "e" not in number_text.lower()
            else float(number_text) * 10.0 ** round(exponent)
        )
    return float(number_text) * factor


def dim_name(dim: Dim) -> str:
    if dim in _DIM_NAMES:
        return _DIM_NAMES[dim]
    parts = [f"{s}^{e}" for s, e in zip(("m", "kg", "s"), dim) if e]
    return " ".join(parts) or "1"


def convert(value_si, unit: str):
    """Express an SI value (scalar or array) in ``unit`` (e.g. ``convert(Q, "ml/min")``)."""
    factor, _ = parse_unit(unit)
    return value_si / factor


def fmt(value_si: float, unit: str, digits: int = 4) -> str:
    """Format an SI value in ``unit`` with ``digits`` significant digits, e.g. ``'2.540 ml/min'``."""
    if value_si is None or (isinstance(value_si, float) and math.isinf(value_si)):
        return "inf" if value_si is not None else "-"
    return f"{convert(value_si, unit):.{digits}g} {unit}"


_DISPLAY = {
    PRESSURE: ("Pa", "kPa", "MPa", "GPa"),
    LENGTH: ("nm", "µm", "mm", "m"),
    VISCOSITY: ("mPa s", "Pa s"),
    TIME: ("ms", "s"),
    TENSION: ("mN/m", "N/m", "kN/m"),
}


def fmt_auto(value_si, dim: Dim | None) -> str:
    """An SI value in the largest display unit of its dimension that keeps it >= 1:
    ``fmt_auto(6e5, PRESSURE) == '600 kPa'``; numbers of other dimensions as plain ``%.4g``."""
    if not isinstance(value_si, (int, float)) or isinstance(value_si, bool):
        return str(value_si)
    units = _DISPLAY.get(dim)
    if not units or value_si == 0:
        return f"{value_si:.4g}"
    chosen = units[0]
    for u in units:
        if abs(convert(value_si, u)) >= 1 - 1e-12:
            chosen = u
    return f"{convert(value_si, chosen):.4g} {chosen}"
