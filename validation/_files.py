"""Validating one column of a CSV or Parquet recording."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ._input import check_alpha, check_fs, check_nan_policy
from ._report import ResidualReport, validate_residual

__all__ = ["validate_file"]

_CSV_SUFFIXES = (".csv", ".csv.gz", ".csv.bz2", ".csv.xz", ".csv.zst", ".tsv")
_PARQUET_SUFFIXES = (".parquet", ".pq")


def _kind(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(_CSV_SUFFIXES):
        return "csv"
    if name.endswith(_PARQUET_SUFFIXES):
        return "parquet"
    allowed = ", ".join(_CSV_SUFFIXES + _PARQUET_SUFFIXES)
    raise ValueError(f"path must name a CSV or Parquet recording ({allowed}), got {str(path)!r}")


def _row_label(kind: str, row: int) -> str:
    # Data rows are counted from 0; a CSV reader also wants the line (header is line 1).
    return f"row {row} (CSV line {row + 2})" if kind == "csv" else f"row {row}"


def _read_columns(path: Path, kind: str, wanted: list[str]) -> tuple[pd.DataFrame, list[str]]:
    if kind == "csv":
        sep = "\t" if path.name.lower().endswith(".tsv") else ","
        available = [str(c) for c in pd.read_csv(path, sep=sep, nrows=0).columns]
        present = [c for c in wanted if c in available]
        # Read as text so that a non-numeric cell can be reported exactly as written.
        frame = pd.read_csv(path, sep=sep, usecols=present, dtype=str, keep_default_na=False)
    else:
        import pyarrow.parquet as pq

        available = [str(c) for c in pq.ParquetFile(path).schema_arrow.names]
        present = [c for c in wanted if c in available]
        frame = pd.read_parquet(path, columns=present)
    return frame, available


def _read(path: Path, kind: str, wanted: list[str]) -> tuple[pd.DataFrame, list[str]]:
    try:
        return _read_columns(path, kind, wanted)
    except ImportError as exc:
        # A .csv.zst needs the optional zstandard package; say so instead of an ImportError.
        raise ValueError(f"path {str(path)!r} needs an optional package to be read: {exc}") from exc


def _numeric(series: pd.Series, column: str, kind: str, *, allow_nan: bool) -> NDArray[np.float64]:
    """Convert a column to float, naming the first bad row on failure."""
    if pd.api.types.is_bool_dtype(series.dtype):
        raise ValueError(f"column {column!r} holds booleans, not numbers")
    if pd.api.types.is_numeric_dtype(series.dtype):
        values = series.to_numpy(dtype=np.float64, na_value=np.nan)
    else:
        text = series.astype(str).str.strip()
        # Empty cells and the usual spellings of NaN are missing values, not text errors.
        missing = text.str.lower().isin(["", "nan", "na", "n/a", "null", "none", "<na>"])
        values = pd.to_numeric(text.where(~missing, "nan"), errors="coerce").to_numpy(
            dtype=np.float64
        )
        bad = np.isnan(values) & ~missing.to_numpy()
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"column {column!r} must hold numbers, but {_row_label(kind, row)} holds "
                f"{series.iloc[row]!r}"
            )
    if not allow_nan:
        nonfinite = ~np.isfinite(values)
        if nonfinite.any():
            row = int(np.flatnonzero(nonfinite)[0])
            raise ValueError(
                f"column {column!r} has {int(nonfinite.sum())} missing or non-finite value(s), "
                f"the first at {_row_label(kind, row)} ({float(values[row])!r}); clean the "
                "recording or pass nan_policy='omit'"
            )
    return values


def _time_seconds(series: pd.Series, column: str, kind: str) -> NDArray[np.float64]:
    if pd.api.types.is_datetime64_any_dtype(series.dtype):
        if series.isna().any():
            row = int(np.flatnonzero(series.isna().to_numpy())[0])
            raise ValueError(
                f"time column {column!r} is missing a value at {_row_label(kind, row)}"
            )
        return (series - series.iloc[0]).dt.total_seconds().to_numpy(dtype=np.float64)
    if pd.api.types.is_timedelta64_dtype(series.dtype):
        return series.dt.total_seconds().to_numpy(dtype=np.float64)
    return _numeric(series, column, kind, allow_nan=False)


def _infer_fs(t: NDArray[np.float64], column: str, kind: str, rtol: float) -> float:
    if t.size < 2:
        raise ValueError(f"time column {column!r} needs at least 2 rows to infer fs, got {t.size}")
    steps = np.diff(t)
    decreasing = steps <= 0.0
    if decreasing.any():
        row = int(np.flatnonzero(decreasing)[0]) + 1
        raise ValueError(
            f"time column {column!r} must be strictly increasing, but {_row_label(kind, row)} "
            f"has t = {float(t[row])!r} after t = {float(t[row - 1])!r}"
        )
    dt = (t[-1] - t[0]) / (t.size - 1)
    off = np.abs(steps - dt) > rtol * dt
    if off.any():
        row = int(np.flatnonzero(off)[0]) + 1
        raise ValueError(
            f"time column {column!r} must be uniformly sampled to infer fs, but the step to "
            f"{_row_label(kind, row)} is {float(steps[row - 1])!r} s against a mean step of "
            f"{float(dt)!r} s (allowed relative deviation {rtol:g}); resample the recording or "
            "pass fs"
        )
    return float(1.0 / dt)


def validate_file(
    path: str | os.PathLike[str],
    column: str,
    *,
    fs: float | None = None,
    time_column: str = "time",
    alpha: float = 0.05,
    nan_policy: str = "raise",
    time_rtol: float = 1e-3,
) -> ResidualReport:
    """Validate one column of a CSV or Parquet recording as white Gaussian noise.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.csv`` (optionally compressed, or ``.tsv``) file with a header row, or a
        ``.parquet``/``.pq`` file.
    column : str
        Name of the residual column.
    fs : float, optional
        Sampling frequency in Hz. When None it is inferred from ``time_column``, which must
        then be uniformly sampled. When given and the file has ``time_column``, the rate of
        that column (from its mean step) must agree with ``fs`` to ``time_rtol``.
    time_column : str
        Name of the time column: numbers in seconds, or datetimes/timedeltas.
    alpha : float
        Significance level of the verdicts.
    nan_policy : {"raise", "omit"}
        Missing or non-finite residual values raise a ValueError naming the first such row,
        or are dropped ("omit"; fs is still inferred from the complete time column).
    time_rtol : float
        Largest allowed relative deviation of a time step from the mean step, and of ``fs``
        from the time column's rate.

    Returns
    -------
    ResidualReport
        The report of :func:`validation.validate_residual`, named after ``column``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        Unknown file type; missing column or time column; text that is not a number, a
        missing value (with ``nan_policy="raise"``) or a time column that is not strictly
        increasing or not uniform -- each naming the column and the first bad row; a given
        ``fs`` disagreeing with the time column; and the errors of
        :func:`validation.validate_residual`.
    """
    alpha = check_alpha(alpha)
    policy = check_nan_policy(nan_policy)
    if fs is not None:
        fs = check_fs(fs)
    if not (np.isfinite(time_rtol) and 0.0 < time_rtol < 1.0):
        raise ValueError(f"time_rtol must be a relative tolerance in (0, 1), got {time_rtol!r}")
    file = Path(path)
    kind = _kind(file)
    if not file.is_file():
        raise FileNotFoundError(f"path {str(file)!r} is not an existing file")
    frame, available = _read(file, kind, list(dict.fromkeys([column, time_column])))
    if column not in frame.columns:
        raise ValueError(f"column {column!r} is not in {str(file)!r}; its columns are {available}")
    if fs is None:
        if time_column not in frame.columns:
            raise ValueError(
                f"fs is None, so the sampling frequency is inferred from time_column "
                f"{time_column!r}, which is not in {str(file)!r}; its columns are {available}. "
                "Pass fs or the right time_column"
            )
        t = _time_seconds(frame[time_column], time_column, kind)
        fs = _infer_fs(t, time_column, kind, time_rtol)
    elif time_column in frame.columns and len(frame) >= 2:
        # A given fs that contradicts the file's own clock is a unit or column mix-up; the
        # mean step is compared so that a jittery (non-uniform) clock is still accepted.
        t = _time_seconds(frame[time_column], time_column, kind)
        mean_step = float(t[-1] - t[0]) / (t.size - 1)
        if not (mean_step > 0.0 and abs(fs * mean_step - 1.0) <= time_rtol):
            file_fs = 1.0 / mean_step if mean_step > 0.0 else float("nan")
            raise ValueError(
                f"fs = {fs:g} Hz disagrees with time_column {time_column!r} of {str(file)!r}, "
                f"which is sampled at {file_fs:g} Hz (mean step {mean_step!r} s; allowed "
                f"relative difference {time_rtol:g}). The time column is in seconds; pass "
                "fs=None to use it, or fix fs"
            )
    values = _numeric(frame[column], column, kind, allow_nan=policy == "omit")
    report = validate_residual(values, fs, alpha=alpha, nan_policy=policy, name=column)
    assert isinstance(report, ResidualReport)
    return report
