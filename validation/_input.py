"""Checking and coercing the arrays and arguments the public functions receive."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

NanPolicy = Literal["raise", "omit"]

#: Fewest samples any test accepts. D'Agostino's kurtosis test, part of the D'Agostino-Pearson
#: test, is only valid from 20 samples on (scipy warns below), and the cumulative periodogram
#: needs a few Fourier frequencies.
MIN_SAMPLES = 20

_NAN_POLICIES = ("raise", "omit")


def check_alpha(alpha: float) -> float:
    """Return ``alpha`` as a float after checking 0 < alpha < 1."""
    try:
        value = float(alpha)
    except (TypeError, ValueError):
        raise ValueError(
            f"alpha must be a significance level strictly between 0 and 1, got {alpha!r}"
        ) from None
    if not 0.0 < value < 1.0:
        raise ValueError(
            f"alpha must be a significance level strictly between 0 and 1, got {alpha!r}"
        )
    return value


def check_fs(fs: float) -> float:
    """Return the sampling frequency as a float after checking it is positive and finite."""
    try:
        value = float(fs)
    except (TypeError, ValueError):
        raise ValueError(
            f"fs must be a positive finite sampling frequency in Hz, got {fs!r}"
        ) from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"fs must be a positive finite sampling frequency in Hz, got {fs!r}")
    return value


def check_nan_policy(nan_policy: str) -> NanPolicy:
    """Return ``nan_policy`` after checking it is one of the allowed values."""
    if nan_policy not in _NAN_POLICIES:
        raise ValueError(f"nan_policy must be 'raise' or 'omit', got {nan_policy!r}")
    return nan_policy  # type: ignore[return-value]


def as_columns(
    x: ArrayLike, nan_policy: str = "raise", *, name: str = "x"
) -> tuple[list[NDArray[np.float64]], list[int], list[str], bool]:
    """Split ``x`` into clean 1-D float columns.

    Parameters
    ----------
    x : array_like
        1-D series of samples, or 2-D array shaped (samples, residuals). A pandas Series or
        DataFrame is accepted; DataFrame column names become the residual names.
    nan_policy : {"raise", "omit"}
        "raise": a NaN or infinite sample is a ValueError naming its position. "omit": such
        samples are dropped from their column (the remaining samples are closed up, which is
        only harmless for the autocorrelation when they are few).
    name : str
        Argument name used in error messages.

    Returns
    -------
    columns : list of ndarray
        One finite float64 array per residual.
    omitted : list of int
        Number of non-finite samples dropped from each column.
    names : list of str
        Residual names.
    is_2d : bool
        Whether the input was 2-D (the caller then returns one result per column).
    """
    policy = check_nan_policy(nan_policy)
    names: list[str] | None = None
    columns_attr = getattr(x, "columns", None)
    if columns_attr is not None:
        names = [str(c) for c in columns_attr]
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be an array of real numbers; it could not be converted: {exc}"
        ) from None
    if arr.ndim == 1:
        is_2d = False
        arr2 = arr[:, None]
        if names is None:
            series_name = getattr(x, "name", None)
            names = [str(series_name) if series_name is not None else name]
    elif arr.ndim == 2:
        is_2d = True
        n_rows, n_cols = arr.shape
        if n_rows < n_cols:
            raise ValueError(
                f"{name} must be shaped (samples, residuals) with samples along axis 0, got shape "
                f"{arr.shape}: fewer samples than residuals means the array is probably "
                f"transposed; pass {name}.T"
            )
        arr2 = arr
        if names is None:
            names = [f"{name}[:, {j}]" for j in range(n_cols)]
    else:
        raise ValueError(
            f"{name} must be 1-D (samples,) or 2-D (samples, residuals), got {arr.ndim}-D "
            f"with shape {arr.shape}"
        )
    columns: list[NDArray[np.float64]] = []
    omitted: list[int] = []
    for j in range(arr2.shape[1]):
        col = arr2[:, j]
        label = names[j] if is_2d else name
        finite = np.isfinite(col)
        n_bad = int(col.size - np.count_nonzero(finite))
        if n_bad:
            if policy == "raise":
                first = int(np.flatnonzero(~finite)[0])
                raise ValueError(
                    f"{label} contains {n_bad} non-finite sample(s) (NaN or inf), the first at "
                    f"index {first} ({float(col[first])!r}); clean the data or pass "
                    "nan_policy='omit'"
                )
            col = col[finite]
        col = np.ascontiguousarray(col, dtype=np.float64)
        check_length(col, label)
        if col[0] == col[-1] and np.all(col == col[0]):
            raise ValueError(
                f"{label} is constant (every sample equals {float(col[0])!r}); whiteness and "
                "normality are undefined for a series without variance"
            )
        columns.append(col)
        omitted.append(n_bad)
    return columns, omitted, names, is_2d


def check_length(col: NDArray[np.float64], label: str) -> None:
    """Raise a ValueError when a series is shorter than :data:`MIN_SAMPLES`."""
    if col.size < MIN_SAMPLES:
        raise ValueError(
            f"{label} has {col.size} finite sample(s); at least {MIN_SAMPLES} are needed for "
            "the whiteness and normality tests"
        )


def default_lag(n: int) -> int:
    """Default Ljung-Box lag for ``n`` samples: ``min(round(ln n), 20, n // 5)``, at least 1."""
    return max(1, min(round(math.log(n)), 20, n // 5))


def resolve_lags(lags: int | Sequence[int] | None, n: int, label: str = "x") -> NDArray[np.int64]:
    """Return the Ljung-Box lags to report, checked against the series length.

    The default is ``min(round(ln n), 20, n // 5)`` (see :func:`validation.whiteness`);
    every requested lag must lie in ``1 .. n // 5``.
    """
    max_allowed = n // 5
    if lags is None:
        return np.arange(1, default_lag(n) + 1, dtype=np.int64)
    if isinstance(lags, (bool, np.bool_, str, bytes)):
        raise ValueError(f"lags must be a positive integer or a sequence of them, got {lags!r}")
    if isinstance(lags, (int, np.integer)):
        requested = [int(lags)]
        as_range = True
    else:
        try:
            requested = [int(v) for v in lags]
        except (TypeError, ValueError):
            raise ValueError(
                f"lags must be a positive integer or a sequence of them, got {lags!r}"
            ) from None
        if any(float(v) != int(v) for v in lags):
            raise ValueError(f"lags must be integers, got {lags!r}")
        as_range = False
        if not requested:
            raise ValueError("lags must not be an empty sequence")
    if min(requested) < 1:
        raise ValueError(f"lags must be positive integers (lag >= 1), got {lags!r}")
    if max(requested) > max_allowed:
        raise ValueError(
            f"{label} has {n} samples, too short for lags={lags!r}: the Ljung-Box test here "
            f"allows lags up to n // 5 = {max_allowed}; pass a smaller lags or a longer series"
        )
    if as_range:
        return np.arange(1, requested[0] + 1, dtype=np.int64)
    return np.unique(np.asarray(requested, dtype=np.int64))
