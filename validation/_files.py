"""Validating one column of a CSV or Parquet recording."""

from __future__ import annotations

import os

from ._input import check_alpha, check_fs, check_nan_policy, check_rtol
from ._recording import read_columns
from ._report import ResidualReport, validate_residual
from ._source import CSV_SUFFIXES, PARQUET_SUFFIXES

__all__ = ["validate_file"]

# The accepted suffixes, under the names other modules and tests import.
_CSV_SUFFIXES = CSV_SUFFIXES
_PARQUET_SUFFIXES = PARQUET_SUFFIXES


def validate_file(
    path: str | os.PathLike[str],
    column: str,
    *,
    fs: float | None = None,
    time_column: str | None = "time",
    alpha: float = 0.05,
    nan_policy: str = "raise",
    time_rtol: float = 1e-3,
) -> ResidualReport:
    """Validate one column of a CSV or Parquet recording as white Gaussian noise.

    The file is read by :func:`validation.read_columns`, with its rules (docs/validation.md,
    "Reading recordings").

    Parameters
    ----------
    path : str or os.PathLike
        A ``.csv``/``.tsv`` file (optionally compressed) with a header row, or a
        ``.parquet``/``.pq`` file.
    column : str
        Name of the residual column (surrounding spaces in the header are ignored).
    fs : float, optional
        Sampling frequency in Hz. When None it is inferred from ``time_column``. When given
        and the file has ``time_column``, the two must agree to ``time_rtol``.
    time_column : str or None
        Name of the time column: numbers in seconds, datetimes or ISO 8601 text, or
        timedeltas. It is always checked (strictly increasing, uniform); None ignores it.
    alpha : float
        Significance level of the verdicts.
    nan_policy : {"raise", "omit"}
        Missing or non-finite residual values raise a ValueError naming the first such row,
        or are dropped ("omit"; fs is still inferred from the complete time column).
    time_rtol : float
        Largest allowed relative deviation of a time step from the median step, and of
        ``fs`` from the time column's rate.

    Returns
    -------
    ResidualReport
        The report of :func:`validation.validate_residual`, named after ``column``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        As :func:`validation.read_columns` (each naming the file, column and first bad
        row), and the errors of :func:`validation.validate_residual`.
    """
    alpha = check_alpha(alpha)
    policy = check_nan_policy(nan_policy)
    if fs is not None:
        fs = check_fs(fs)
    rtol = check_rtol(time_rtol)
    recording = read_columns(
        path,
        [column],
        time_column=time_column,
        fs=fs,
        time_rtol=rtol,
        missing="nan" if policy == "omit" else "raise",
    )
    report = validate_residual(
        recording.data[column], recording.fs, alpha=alpha, nan_policy=policy, name=column
    )
    assert isinstance(report, ResidualReport)
    return report
