"""Checking the scalar arguments of the public functions: alpha, fs, tolerances, lags."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray

NanPolicy = Literal["raise", "omit"]

#: Fewest samples any test accepts: the smallest record length at which the verdicts' sizes
#: are measured and held (docs/validation.md), with 9 Fourier frequencies for the cumulative
#: periodogram and 3 Ljung-Box lags.
MIN_SAMPLES = 20

_NAN_POLICIES = ("raise", "omit")


def _real_number(value: object) -> float | None:
    """``value`` as a float if it is a real number (not text, not a boolean), else None."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return None
    try:
        return float(value)
    except OverflowError:  # an integer beyond the float range: the range checks name it
        return math.inf if isinstance(value, numbers.Integral) and int(value) > 0 else -math.inf


def check_duration(n: int, fs: float) -> None:
    """Refuse an ``fs`` at which the time axis of ``n`` samples (``n / fs`` s) overflows."""
    with np.errstate(over="ignore"):
        duration = np.float64(n) / np.float64(fs)
    if not math.isfinite(float(duration)):
        raise ValueError(
            f"fs must give the {n}-sample record a finite duration n / fs, got fs = {fs!r} Hz "
            f"(n / fs is beyond the float range, {float(duration)} s); give fs in Hz"
        )


def check_alpha(alpha: float) -> float:
    """Return ``alpha`` as a float after checking 0 < alpha < 1."""
    value = _real_number(alpha)
    if value is None or not 0.0 < value < 1.0:
        raise ValueError(
            f"alpha must be a significance level strictly between 0 and 1, got {alpha!r}"
        )
    return value


def check_fs(fs: float) -> float:
    """Return the sampling frequency as a float after checking it is positive and finite."""
    value = _real_number(fs)
    if value is None or not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"fs must be a positive finite sampling frequency in Hz, got {fs!r}")
    return value


def check_rtol(rtol: float, name: str = "time_rtol") -> float:
    """Return a relative tolerance as a float after checking 0 < rtol < 1."""
    value = _real_number(rtol)
    if value is None or not (math.isfinite(value) and 0.0 < value < 1.0):
        raise ValueError(f"{name} must be a relative tolerance in (0, 1), got {rtol!r}")
    return value


def check_nan_policy(nan_policy: str) -> NanPolicy:
    """Return ``nan_policy`` after checking it is one of the allowed values."""
    if nan_policy not in _NAN_POLICIES:
        raise ValueError(f"nan_policy must be 'raise' or 'omit', got {nan_policy!r}")
    return nan_policy  # type: ignore[return-value]


def default_lag(n: int) -> int:
    """Default Ljung-Box lag for ``n`` samples: ``min(round(ln n), 20, n // 5)``, at least 1."""
    return max(1, min(round(math.log(n)), 20, n // 5))


def _lag_list(lags: object) -> list[int]:
    """The requested lags as ints; text, booleans and non-integers are refused."""
    message = f"lags must be a positive integer or a sequence of them, got {lags!r}"
    items = [lags] if isinstance(lags, (numbers.Number, str, bytes)) else lags
    try:
        values = list(items)  # type: ignore[call-overload]
    except TypeError:
        raise ValueError(message) from None
    out = []
    for v in values:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
            raise ValueError(message)
        if not isinstance(v, numbers.Integral) and not float(v).is_integer():
            raise ValueError(f"lags must be integers, got {lags!r}")
        out.append(int(v) if isinstance(v, numbers.Integral) else int(float(v)))
    if not out:
        raise ValueError("lags must not be an empty sequence")
    return out


def resolve_lags(lags: int | Sequence[int] | None, n: int, label: str = "x") -> NDArray[np.int64]:
    """Return the Ljung-Box lags to report, checked against the series length.

    The default is ``min(round(ln n), 20, n // 5)`` (see :func:`validation.whiteness`);
    an int h means lags 1 .. h, a sequence exactly those lags; every requested lag must lie
    in ``1 .. n // 5``.
    """
    max_allowed = n // 5
    if lags is None:
        return np.arange(1, default_lag(n) + 1, dtype=np.int64)
    requested = _lag_list(lags)
    if min(requested) < 1:
        raise ValueError(f"lags must be positive integers (lag >= 1), got {lags!r}")
    if max(requested) > max_allowed:
        raise ValueError(
            f"{label} has {n} samples, too short for lags={lags!r}: the Ljung-Box test here "
            f"allows lags up to n // 5 = {max_allowed}; pass a smaller lags or a longer series"
        )
    if isinstance(lags, numbers.Number):
        return np.arange(1, requested[0] + 1, dtype=np.int64)
    return np.unique(np.asarray(requested, dtype=np.int64))
