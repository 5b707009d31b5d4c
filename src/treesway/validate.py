"""Checks at the boundary: every public parameter enters through one of these.

Each error names the parameter, the value given and what is allowed; the CLI
prints it as one line and exits non-zero.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


class ParameterError(ValueError):
    """A parameter or input file had a value outside what is allowed."""


class SimulationError(RuntimeError):
    """A simulation state went non-finite (or beyond any physical size) and
    cannot be stepped further; the message names the tree and the time."""


def number(name: str, value: object, *, min: float | None = None, max: float | None = None,
           min_inclusive: bool = True, unit: str = "") -> float:
    """Return ``value`` as a finite float within bounds, or raise ParameterError."""
    if isinstance(value, bool):
        raise ParameterError(f"{name}: got {value!r}, expected a number{_unit(unit)}")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: got {value!r}, expected a number{_unit(unit)}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name}: got {value!r}, expected a finite number{_unit(unit)}")
    if min is not None and (v < min or (not min_inclusive and v == min)):
        op = ">=" if min_inclusive else ">"
        raise ParameterError(f"{name}: got {value!r}, expected a number {op} {min:g}{_unit(unit)}")
    if max is not None and v > max:
        raise ParameterError(f"{name}: got {value!r}, expected a number <= {max:g}{_unit(unit)}")
    return v


def positive(name: str, value: object, unit: str = "") -> float:
    return number(name, value, min=0.0, min_inclusive=False, unit=unit)


def non_negative(name: str, value: object, unit: str = "") -> float:
    return number(name, value, min=0.0, unit=unit)


def integer(name: str, value: object, *, min: int | None = None, max: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int,)) and not (
        isinstance(value, float) and value.is_integer()
    ):
        try:
            if isinstance(value, str) and value.strip().lstrip("-").isdigit():
                value = int(value)
            else:
                raise ValueError
        except ValueError:
            raise ParameterError(f"{name}: got {value!r}, expected an integer") from None
    v = int(value)  # type: ignore[arg-type]
    if min is not None and v < min:
        raise ParameterError(f"{name}: got {v}, expected an integer >= {min}")
    if max is not None and v > max:
        raise ParameterError(f"{name}: got {v}, expected an integer <= {max}")
    return v


def choice(name: str, value: object, allowed: Iterable[str]) -> str:
    allowed = list(allowed)
    if value not in allowed:
        raise ParameterError(f"{name}: got {value!r}, expected one of {', '.join(allowed)}")
    return str(value)


def _unit(unit: str) -> str:
    return f" ({unit})" if unit else ""
