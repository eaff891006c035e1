"""Checks of numeric arguments shared by the model, simulator, faults and residuals.

Each raises a ``ValueError`` that names the argument, says what was wrong and what is
allowed. Booleans, text and complex numbers are refused rather than converted: numpy would
turn ``True`` into 1, ``"1"`` into 1.0 and drop an imaginary part with only a warning.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Set
from typing import Any, TypeGuard

import numpy as np

__all__ = [
    "REAL_TYPES",
    "finite_non_negative",
    "finite_positive",
    "in_unit_interval",
    "integer",
    "is_integer",
    "is_real",
    "number",
    "positive_integer",
    "positive_number",
    "real_array",
    "real_number",
    "whole_number",
]

#: Scalar types accepted as real numbers (bool is a subclass of int and is refused apart).
REAL_TYPES = (int, float, np.integer, np.floating)


def is_real(value: object) -> bool:
    """True for an int or float scalar (Python or numpy), False for bool, complex, text."""
    return isinstance(value, REAL_TYPES) and not isinstance(value, bool | np.bool_)


def to_float(value: Any) -> float:
    """``float(value)`` of a real number; an integer beyond the float range is +-inf (where
    ``float`` raises OverflowError), so the range checks that follow name the argument."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def real_number(name: str, value: object, unit: str = "", *, finite: bool = True) -> float:
    """``value`` as a float, or a ValueError naming ``name`` (``unit`` goes in the message)."""
    what = f" in {unit}" if unit else ""
    if not is_real(value):
        kind = "a complex number" if isinstance(value, complex | np.complexfloating) else None
        got = kind or f"{type(value).__name__} {value!r:.40}"
        raise ValueError(f"{name} must be a real number{what}, got {got}")
    v = to_float(value)
    if finite and not math.isfinite(v):
        raise ValueError(f"{name} must be finite{what}, got {v}")
    return v


def positive_number(name: str, value: object, unit: str = "", *, zero: bool = False) -> float:
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``zero=True``), or a ValueError
    naming ``name`` and the bound (``unit`` goes in the message)."""
    v = real_number(name, value, unit)
    if v < 0 or (v == 0 and not zero):
        bound = ">= 0" if zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}{f' {unit}' if unit else ''}, got {v}")
    return v


def integer(name: str, value: object, minimum: int) -> int:
    """``value`` as an int ``>= minimum`` (Python or numpy integer, not bool), or a ValueError
    naming ``name`` and the bound."""
    return whole_number(name, value, f"an integer >= {minimum}", lambda v: v >= minimum)


def positive_integer(name: str, value: object, what: str = "a positive integer") -> int:
    """``value`` as an int >= 1 (Python or numpy integer, not bool), or a ValueError saying
    ``name`` must be ``what``."""
    return whole_number(name, value, what)


def is_integer(value: object) -> TypeGuard[int | np.integer[Any]]:
    """True for a Python or numpy integer, False for bool (and everything else)."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def whole_number(
    name: str,
    value: object,
    what: str = "a positive integer",
    ok: Callable[[int], bool] = lambda v: v >= 1,
) -> int:
    """``value`` as an int (Python or numpy integer, not bool) for which ``ok`` holds (default
    ``>= 1``), or the ValueError ``"{name} must be {what}, got {value!r}"``: ``what`` says
    what is allowed, in the words of the caller's docs."""
    if not (is_integer(value) and ok(int(value))):
        raise ValueError(f"{name} must be {what}, got {value!r:.40}")
    return int(value)


def number(
    name: str, value: object, what: str, ok: Callable[[float], bool] = math.isfinite
) -> float:
    """``value`` as a float when it is a real number (Python or numpy int or float; not bool,
    text or complex) for which ``ok`` holds (default: finite), or the ValueError
    ``"{name} must be {what}, got {value!r}"``; ``what`` says what is allowed (its unit too).

    ``ok`` sees ``float(value)`` (an integer beyond the float range as +-inf), so a bound
    written ``0 < v < math.inf`` or ``0 <= v <= 1`` also refuses NaN.
    """
    if not (is_real(value) and ok(to_float(value))):
        raise ValueError(f"{name} must be {what}, got {value!r:.40}")
    return to_float(value)


def finite_positive(v: float) -> bool:
    """``0 < v < inf`` (False for NaN): a predicate for :func:`number`."""
    return 0.0 < v < math.inf


def finite_non_negative(v: float) -> bool:
    """``0 <= v < inf`` (False for NaN): a predicate for :func:`number`."""
    return 0.0 <= v < math.inf


def in_unit_interval(v: float) -> bool:
    """``0 <= v <= 1`` (False for NaN): a predicate for :func:`number`."""
    return 0.0 <= v <= 1.0


def real_array(name: str, value: object, unit: str = "") -> np.ndarray:
    """A float64 copy of ``value`` (scalar or array-like of real numbers), not yet checked for
    finiteness or shape; a ValueError naming ``name`` for text, mappings, sets, ragged or
    complex input."""
    what = f" in {unit}" if unit else ""
    if isinstance(value, str | bytes | Mapping | Set) or value is None:
        raise ValueError(f"{name} must be numeric{what}, got {type(value).__name__} {value!r:.40}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or an array of numbers{what}: {exc}") from None
    kind = arr.dtype.kind
    if kind == "c":
        raise ValueError(
            f"{name} must be real{what}, got complex values (pass the real part explicitly)"
        )
    if kind == "O":
        # a list of numpy/Python scalars can still be all real
        flat: list[Any] = arr.ravel().tolist()
        if not all(is_real(v) for v in flat):
            bad = next(v for v in flat if not is_real(v))
            raise ValueError(f"{name} must hold real numbers{what}, got {bad!r:.40}")
    elif kind not in "iuf":
        raise ValueError(f"{name} must be numeric{what}, got an array of dtype {arr.dtype}")
    try:
        return np.array(arr, dtype=np.float64)
    except OverflowError:  # an integer beyond the float range
        raise ValueError(f"{name} must hold finite real numbers{what}, got {value!r:.40}") from None
