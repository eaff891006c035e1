"""Turning what the public functions receive into clean float columns, refusing what is not."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._input import MIN_SAMPLES, check_nan_policy

__all__ = ["as_columns", "as_real_array", "check_length"]

_KIND_WORDS = {
    "b": "booleans",
    "c": "complex numbers",
    "U": "text",
    "S": "text (bytes)",
    "M": "datetimes",
    "m": "timedeltas",
    "V": "structured records",
}


def _refuse(name: str, what: str, where: str = "") -> ValueError:
    hint = f"; pass {name}.real if the imaginary part is to be dropped" if "complex" in what else ""
    return ValueError(
        f"{name} must hold real numbers (int or float), but {where or name} holds {what}{hint}"
    )


def _element_word(value: object) -> str | None:
    """Why an element of an object array is not a real number, or None if it is one."""
    if value is None:
        return None
    if isinstance(value, (str, bytes)):
        return f"text ({value!r})"
    if isinstance(value, (bool, np.bool_)):
        return f"a boolean ({value!r})"
    if isinstance(value, numbers.Real):
        return None
    if isinstance(value, numbers.Complex):
        return f"complex numbers ({value!r})"
    if type(value).__name__ in ("NAType", "NaTType"):  # pandas' missing-value markers
        return None
    return f"a {type(value).__name__} ({value!r})"


def _from_objects(arr: NDArray[np.object_], name: str) -> NDArray[np.float64]:
    out = np.empty(arr.shape, dtype=np.float64)
    for index, value in np.ndenumerate(arr):
        word = _element_word(value)
        if word is not None:
            raise _refuse(name, word, f"{name}[{', '.join(map(str, index))}]")
        try:
            out[index] = np.nan if value is None or type(value).__name__ == "NAType" else value
        except OverflowError:  # an integer beyond the float range
            where = f"{name}[{', '.join(map(str, index))}]"
            raise ValueError(f"{where} is beyond the float range: {value!r:.40}") from None
    return out


def _plain_number_dtype(dtype: Any) -> bool:
    return bool(
        pd.api.types.is_numeric_dtype(dtype)
        and not pd.api.types.is_bool_dtype(dtype)
        and not pd.api.types.is_complex_dtype(dtype)
    )


def as_real_array(x: ArrayLike, name: str = "x") -> NDArray[np.float64]:
    """Return ``x`` as a float64 array; text, booleans, complex numbers are a ValueError.

    Integers and floats of any width are converted; pandas' missing values (``pd.NA``) and
    ``None`` become NaN (the caller's ``nan_policy`` then applies). Nothing is converted
    silently: a string that looks like a number is still text.
    """
    if isinstance(x, (str, bytes)):
        raise _refuse(name, "text")
    if isinstance(x, (pd.Series, pd.DataFrame)):
        dtypes = list(x.dtypes) if isinstance(x, pd.DataFrame) else [x.dtype]
        if dtypes and all(_plain_number_dtype(d) for d in dtypes):
            # Nullable Float64/Int64 columns: pd.NA becomes NaN without a per-element loop.
            return x.to_numpy(dtype=np.float64, na_value=np.nan)
        raw = np.asarray(x.to_numpy())
    else:
        raw = np.asarray(x)
    kind = raw.dtype.kind
    if kind in "iuf":
        return np.asarray(raw, dtype=np.float64)
    if kind == "O":
        return _from_objects(raw, name)
    raise _refuse(name, _KIND_WORDS.get(kind, f"values of type {raw.dtype}"))


def check_length(col: NDArray[np.float64], label: str) -> None:
    """Raise a ValueError when a series is shorter than :data:`MIN_SAMPLES`."""
    if col.size < MIN_SAMPLES:
        raise ValueError(
            f"{label} has {col.size} finite sample(s); at least {MIN_SAMPLES} are needed for "
            "the whiteness and normality tests"
        )


def _two_d(
    arr: NDArray[np.float64], name: str, names: list[str] | None
) -> tuple[NDArray[np.float64], list[str], bool]:
    if arr.ndim == 1:
        return arr[:, None], names or [name], False
    if arr.ndim == 2:
        n_rows, n_cols = arr.shape
        if n_rows < n_cols:
            raise ValueError(
                f"{name} must be shaped (samples, residuals) with samples along axis 0, got shape "
                f"{arr.shape}: fewer samples than residuals means the array is probably "
                f"transposed; pass {name}.T"
            )
        return arr, names or [f"{name}[:, {j}]" for j in range(n_cols)], True
    raise ValueError(
        f"{name} must be 1-D (samples,) or 2-D (samples, residuals), got {arr.ndim}-D "
        f"with shape {arr.shape}"
    )


def _clean_column(
    col: NDArray[np.float64], label: str, policy: str
) -> tuple[NDArray[np.float64], int]:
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
    return col, n_bad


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
        One finite float64 array per residual, in the input's units.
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
    elif getattr(x, "name", None) is not None and getattr(x, "ndim", 0) == 1:
        names = [str(getattr(x, "name"))]  # noqa: B009 - duck-typed pandas Series
    arr2, names, is_2d = _two_d(as_real_array(x, name), name, names)
    columns: list[NDArray[np.float64]] = []
    omitted: list[int] = []
    for j in range(arr2.shape[1]):
        col, n_bad = _clean_column(arr2[:, j], names[j] if is_2d else name, policy)
        columns.append(col)
        omitted.append(n_bad)
    return columns, omitted, names, is_2d
