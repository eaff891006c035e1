"""Input validation shared by the detectors (private)."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import NDArray


def _real_array(x: Any, name: str) -> NDArray:
    """``x`` as a float64 array; complex, text, bool and other non-real data are refused.

    numpy would drop an imaginary part with only a warning and parse text such as
    ``"1.5"``; both would silently analyse something the caller did not pass.
    """
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be an array of real numbers, got {type(x).__name__} ({exc})"
        ) from exc
    kind = raw.dtype.kind
    if kind == "O":
        bad_at = [i for i, v in enumerate(raw.ravel()) if not _is_real_number(v)]
        if bad_at:
            bad = raw.ravel()[bad_at[0]]
            raise ValueError(
                f"{name} must be an array of real numbers, got an element {bad!r} "
                f"of type {type(bad).__name__}"
            )
    elif kind not in "iuf":
        what = {"c": "complex", "U": "text", "S": "bytes", "b": "boolean"}.get(kind, raw.dtype.name)
        raise ValueError(
            f"{name} must be an array of real numbers, got {what} values ({raw.dtype})"
        )
    try:
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be an array of real numbers: {exc}") from exc


def _is_real_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def as_signal(x: Any, name: str = "x", *, allow_2d: bool = True, min_len: int = 1) -> NDArray:
    """Return ``x`` as a C-contiguous float64 array, 1-D or (runs, samples) 2-D.

    Raises ValueError naming ``name`` for data that are not real numbers (complex,
    text, booleans), wrong dimensions, too few samples or non-finite values.
    """
    arr = _real_array(x, name)
    allowed = "1-D (samples,) or 2-D (runs, samples)" if allow_2d else "1-D (samples,)"
    if arr.ndim == 0 or arr.ndim > (2 if allow_2d else 1):
        raise ValueError(f"{name} must be {allowed}, got an array with {arr.ndim} dimension(s)")
    if arr.shape[-1] < min_len:
        raise ValueError(
            f"{name} must have at least {min_len} sample(s) along its last axis, "
            f"got {arr.shape[-1]}"
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name} must be finite (no NaN or inf), got {bad} non-finite value(s)")
    return np.ascontiguousarray(arr)


_NOT_REAL = (str, bytes, bool, np.bool_, complex, np.complexfloating)

#: longest window of the windowed detectors: their state keeps O(window) arrays
MAX_WINDOW = 10**7


def window_length(value: Any, name: str = "window", *, minimum: int = 1) -> int:
    """Validate a window length in samples: an integer from ``minimum`` to :data:`MAX_WINDOW`."""
    w = integer(value, name, minimum=minimum)
    if w > MAX_WINDOW:
        raise ValueError(
            f"{name} must be at most {MAX_WINDOW:g} samples (the detector keeps O(window) "
            f"arrays), got {w}"
        )
    return w


def _real(value: Any, name: str, what: str) -> float:
    """``value`` as a float; text and complex numbers are refused.

    ``float("1.0")`` would parse text, and ``float(np.complex128(1+2j))`` drops the
    imaginary part with only a warning.
    """
    if type(value) is float:  # the common case, without the checks below
        return value
    if isinstance(value, _NOT_REAL):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    if isinstance(value, np.ndarray) and value.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be {what}, got {value!r}")
    try:
        return float(value)
    except OverflowError:  # an integer beyond the float range: the range checks name it
        return math.inf if value > 0 else -math.inf
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be {what}, got {value!r}") from exc


def as_sample(x: Any, name: str = "x") -> float:
    """Return one finite sample as a Python float, else raise ValueError."""
    v = _real(x, name, "one real number")
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number (no NaN or inf), got {v}")
    return v


def positive(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """Validate a finite positive (or non-negative) real parameter."""
    v = _real(value, name, "a real number")
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        what = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be a finite {what} number, got {value!r}")
    return v


def confidence_level(value: Any) -> float:
    """Validate a ``confidence`` argument: a level strictly between 0 and 1."""
    c = _real(value, "confidence", "a number in (0, 1)")
    if not 0.0 < c < 1.0:
        raise ValueError(f"confidence must be a number in (0, 1), got {value!r}")
    return c


def threshold(value: Any, name: str) -> float:
    """Validate an alarm threshold: a positive number, or ``inf`` (the alarm never rises)."""
    v = _real(value, name, "a positive number or inf")
    if not (v > 0.0 and not math.isnan(v)):
        raise ValueError(f"{name} must be a positive number or inf (never alarm), got {value!r}")
    return v


def finite(value: Any, name: str) -> float:
    """Validate a finite real parameter."""
    v = _real(value, name, "a real number")
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def integer(value: Any, name: str, *, minimum: int | None = None) -> int:
    """Validate an integer parameter (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {v}")
    return v
