"""Small checks shared by the converters; each raises MessageValidationError."""
from __future__ import annotations

import math
import numbers

from packing_msgs_py.errors import MessageValidationError

UINT32_MAX = 2**32 - 1


def finite_float(value: float, what: str) -> float:
    """`value` as a float, or an error if it is not a number, NaN or infinite."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise MessageValidationError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise MessageValidationError(f"{what} must be a finite number, got {value!r}")
    return number


def positive_float(value: float, what: str) -> float:
    """`value` as a finite float greater than zero."""
    number = finite_float(value, what)
    if number <= 0.0:
        raise MessageValidationError(f"{what} must be positive, got {value!r}")
    return number


def non_negative_float(value: float, what: str) -> float:
    """`value` as a finite float of at least zero."""
    number = finite_float(value, what)
    if number < 0.0:
        raise MessageValidationError(f"{what} must not be negative, got {value!r}")
    return number


def uint32(value: int, what: str) -> int:
    """`value` as an int that fits a uint32 field."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise MessageValidationError(f"{what} must be an integer, got {value!r}")
    number = int(value)
    if not 0 <= number <= UINT32_MAX:
        raise MessageValidationError(f"{what} must be in [0, {UINT32_MAX}] (uint32), got {number}")
    return number
