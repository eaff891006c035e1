"""The one reader of CSV and Parquet recordings: columns, flags and a checked time axis."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ._cells import Place, parse_flags, parse_numbers, parse_time
from ._input import check_fs, check_rtol
from ._source import Source, open_source, read_frame

__all__ = ["RecordingColumns", "read_column_names", "read_columns"]

Missing = Literal["raise", "nan"]


@dataclass(frozen=True, eq=False)
class RecordingColumns:
    """Columns read from a recording by :func:`read_columns`.

    Attributes
    ----------
    path : Path
        The file.
    data : dict of str to ndarray
        The requested number columns (float64, in the file's units), by name after renaming.
        NaN marks a missing cell only when read with ``missing="nan"``.
    flags : dict of str to ndarray
        The requested flag columns present in the file (bool).
    time : ndarray
        Sample times in seconds: the time column as written (datetimes: seconds since the
        first sample), or ``k / fs`` from 0 s without a time column.
    dt : float
        Sampling step in s: ``1 / fs`` when fs was given, else the mean step
        ``(t[-1] - t[0]) / (N - 1)`` of the time column.
    time_column : str or None
        The column the times came from; None when they were built from fs.
    start : pandas.Timestamp or None
        The first datetime of a datetime time column (tz-aware ones in UTC).
    step_deviation : float
        Largest relative deviation of a time step from ``dt`` (0 without a time column);
        at most ``time_rtol`` when fs was inferred.
    columns : tuple of str
        Every column name of the file, stripped and renamed.
    delimiter : str or None
        The CSV delimiter found (None for Parquet).
    n_missing : dict of str to int
        Missing or non-finite cells per number column.
    """

    path: Path
    data: dict[str, NDArray[np.float64]]
    flags: dict[str, NDArray[np.bool_]]
    time: NDArray[np.float64]
    dt: float
    time_column: str | None
    start: pd.Timestamp | None
    step_deviation: float
    columns: tuple[str, ...]
    delimiter: str | None
    n_missing: dict[str, int] = field(default_factory=dict)

    @property
    def fs(self) -> float:
        """Sampling frequency in Hz, ``1 / dt``."""
        return 1.0 / self.dt

    @property
    def n(self) -> int:
        """Number of rows (samples)."""
        return int(self.time.size)

    def __getitem__(self, name: str) -> NDArray[np.float64] | NDArray[np.bool_]:
        """A number or flag column by name; the time column's name gives :attr:`time`."""
        if name in self.data:
            return self.data[name]
        if name in self.flags:
            return self.flags[name]
        if name == self.time_column:
            return self.time
        raise KeyError(f"{name!r} was not read; read: {[*self.data, *self.flags]}")

    def to_frame(self) -> pd.DataFrame:
        """The columns read, indexed by time in seconds."""
        frame = pd.DataFrame({**self.data, **self.flags})
        frame.index = pd.Index(self.time, name="time_s")
        return frame

    def summary(self) -> str:
        """Return a plain-text description: file, rows, sampling, columns read."""
        clock = (
            f"time column {self.time_column!r}" if self.time_column else "no time column (fs given)"
        )
        start = f", starting {self.start.isoformat()}" if self.start is not None else ""
        missing = sum(self.n_missing.values())
        return (
            f"{self.path.name}: {self.n} rows at fs = {self.fs:g} Hz (dt = {self.dt:.6g} s, "
            f"largest step deviation {self.step_deviation:.2g}) from {clock}{start}; read "
            f"{[*self.data, *self.flags]} ({missing} missing value(s))"
        )


def read_column_names(
    path: str | os.PathLike[str], *, rename: Mapping[str, str] | None = None
) -> tuple[str, ...]:
    """The column names of a recording, as :func:`read_columns` matches them.

    Reads only the header (the Parquet schema). Names are stripped of surrounding
    whitespace, then renamed with ``rename`` ({name in the file: new name}).

    Raises
    ------
    FileNotFoundError, ValueError
        As :func:`read_columns` for the file itself.
    """
    return open_source(path, rename).names


def _unique(source: Source, wanted: Sequence[str]) -> None:
    for name in wanted:
        if source.names.count(name) > 1:
            raise source.error(
                f"{source.names.count(name)} columns are named {name!r} (after stripping "
                "spaces and renaming); rename one"
            )


def _shown(cell: object) -> str:
    """A cell as written: text quoted, numbers (a parsed NaN or inf) without numpy's repr."""
    return repr(float(cell)) if isinstance(cell, (float, np.floating)) else repr(cell)


def _finite(
    values: NDArray[np.float64],
    missing: NDArray[np.bool_],
    raw: pd.Series,
    column: str,
    place: Place,
) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise place.error(
            column,
            f"has {int(bad.sum())} missing or non-finite value(s), the first at "
            f"{place.row(row)} ({_shown(raw.iloc[row])}); clean the recording, or read them as NaN "
            "(read_columns: missing='nan'; validate_file: nan_policy='omit')",
        )


def _sampling(
    t: NDArray[np.float64], column: str, place: Place, rtol: float
) -> tuple[float, float]:
    """Mean step and largest relative step deviation of a checked, uniform time column."""
    if t.size < 2:
        raise place.time_error(column, f"has {t.size} row(s); 2 are needed to find the time step")
    steps = np.diff(t)
    back = ~(steps > 0.0)
    if back.any():
        row = int(np.flatnonzero(back)[0]) + 1
        raise place.time_error(
            column,
            f"must be strictly increasing, but {place.row(row)} has "
            f"t = {float(t[row])!r} s after t = {float(t[row - 1])!r} s",
        )
    # The median step is the reference: one gap or jump then shows at its own row.
    median = float(np.median(steps))
    off = np.abs(steps - median) > rtol * median
    if off.any():
        row = int(np.flatnonzero(off)[0]) + 1
        worst = float(np.max(np.abs(steps - median)) / median)
        raise place.time_error(
            column,
            f"must be uniformly sampled, but the step to "
            f"{place.row(row)} is {float(steps[row - 1])!r} s against a median step of "
            f"{median!r} s; {int(off.sum())} of {steps.size} steps deviate by more than "
            f"time_rtol = {rtol:g} (largest {worst:.3g}). Resample the recording, or raise "
            "time_rtol if the jitter is harmless",
        )
    # The mean step averages the rounding of single time stamps (k / 1000 s written to
    # text gives a median of 0.0010000000000000009 s but a mean of 0.001 s).
    dt = float((t[-1] - t[0]) / (t.size - 1))
    return dt, float(np.max(np.abs(steps - dt)) / dt)


def _time_axis(
    frame: pd.DataFrame,
    source: Source,
    place: Place,
    time_column: str | None,
    fs: float | None,
    rtol: float,
) -> tuple[NDArray[np.float64], float, str | None, pd.Timestamp | None, float]:
    n = len(frame)
    if time_column is None or time_column not in source.names:
        if fs is None:
            where = (
                "time_column is None"
                if time_column is None
                else f"time column {time_column!r} is not in the file (its columns are "
                f"{list(source.names)})"
            )
            raise source.error(
                f"the sampling frequency cannot be found: fs is None and {where}; pass fs or "
                "the right time_column"
            )
        return np.arange(n, dtype=np.float64) / fs, 1.0 / fs, None, None, 0.0
    t, start = parse_time(
        frame[time_column], time_column, place, decimal_comma=source.delimiter == ";"
    )
    dt, deviation = _sampling(t, time_column, place, rtol)
    if fs is not None:
        if abs(fs * dt - 1.0) > rtol:
            raise source.error(
                f"fs = {fs:g} Hz disagrees with time column {time_column!r}, which is sampled "
                f"at {1.0 / dt:g} Hz (mean step {dt!r} s; allowed relative difference "
                f"{rtol:g}). The time column is in seconds; pass fs=None to use it, "
                "time_column=None to ignore it, or fix fs"
            )
        dt, deviation = 1.0 / fs, float(np.max(np.abs(np.diff(t) * fs - 1.0)))
    return t, dt, time_column, start, deviation


def _missing_error(source: Source, missing: Sequence[str]) -> ValueError:
    return source.error(f"column(s) {list(missing)} missing; its columns are {list(source.names)}")


def read_columns(
    path: str | os.PathLike[str],
    columns: Sequence[str],
    *,
    optional: Sequence[str] = (),
    flags: Sequence[str] = (),
    rename: Mapping[str, str] | None = None,
    time_column: str | None = "time",
    fs: float | None = None,
    time_rtol: float = 1e-3,
    missing: Missing = "raise",
) -> RecordingColumns:
    """Read columns of a CSV or Parquet recording with one set of rules.

    The rules (booleans, missing values, time step, datetimes, delimiters, compression,
    names) are in docs/validation.md, "Reading recordings".

    Parameters
    ----------
    path : str or os.PathLike
        A regular file: ``.csv``, ``.tsv`` (each optionally ``.gz``, ``.bz2``, ``.xz``,
        ``.zst``) with a header row, or ``.parquet``/``.pq``. A ``.csv`` may be delimited by
        ``,``, ``;``, tab or ``|`` (found from the header); ``;`` files may use a decimal
        comma.
    columns : sequence of str
        Columns that must be present (names after stripping and renaming). Each is read as
        numbers, or as a flag when also listed in ``flags``. The time column may be listed:
        it is then returned in seconds.
    optional : sequence of str
        Columns read the same way when present, skipped otherwise.
    flags : sequence of str
        Which of ``columns`` and ``optional`` are 0/1 flags (booleans, true/false, 0/1).
    rename : mapping, optional
        ``{name in the file: new name}``, applied after stripping surrounding whitespace.
    time_column : str or None
        The column of sample times (seconds, datetimes or ISO 8601 text); None to ignore
        any time column (then ``fs`` is required). A time column is always checked:
        strictly increasing and uniform (every step within ``time_rtol`` of the median).
    fs : float, optional
        Sampling frequency in Hz. Without a time column the times are ``k / fs``; with one,
        ``fs`` must agree with its mean step to ``time_rtol`` and is then used as given.
    time_rtol : float
        Allowed relative deviation of a time step from the median step, and of ``fs`` from
        the time column's rate.
    missing : {"raise", "nan"}
        A missing or non-finite cell in a number column is a ValueError naming the first,
        or is read as NaN ("nan"; the caller decides). Flags and times are never missing.

    Returns
    -------
    RecordingColumns

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        An unknown suffix; a directory, FIFO or device; a file that cannot be read, has a
        line over 1 MiB or would need more than 4 GiB of memory (docs/validation.md); a
        missing or duplicated column; text, booleans or missing values in a number column;
        a bad flag; a time column that is missing values, not increasing or not uniform;
        ``fs`` disagreeing with it. Each message names the file, and the column and the
        first bad row (counted from 0, with the CSV line) where there is one.
    """
    if fs is not None:
        fs = check_fs(fs)
    rtol = check_rtol(time_rtol)
    if missing not in ("raise", "nan"):
        raise ValueError(f"missing must be 'raise' or 'nan', got {missing!r}")
    source = open_source(path, rename)
    absent = [c for c in columns if c not in source.names]
    if absent:
        raise _missing_error(source, absent)
    wanted = list(dict.fromkeys([*columns, *(c for c in optional if c in source.names)]))
    times = [time_column] if time_column is not None and time_column in source.names else []
    to_read = list(dict.fromkeys([*wanted, *times]))
    _unique(source, to_read)
    frame = read_frame(source, to_read) if to_read else pd.DataFrame(index=range(0))
    if to_read and len(frame) == 0:
        raise source.error("has a header but no data rows")
    place = Place(source.path, source.kind)
    t, dt, used, start, deviation = _time_axis(frame, source, place, time_column, fs, rtol)
    data: dict[str, NDArray[np.float64]] = {}
    flag_data: dict[str, NDArray[np.bool_]] = {}
    n_missing: dict[str, int] = {}
    for name in wanted:
        if name in flags:
            flag_data[name] = parse_flags(frame[name], name, place)
        elif name == used:
            data[name] = t.copy()
        else:
            values, cells = parse_numbers(
                frame[name], name, place, decimal_comma=source.delimiter == ";"
            )
            if missing == "raise":
                _finite(values, cells, frame[name], name, place)
            n_missing[name] = int(np.count_nonzero(~np.isfinite(values)))
            data[name] = values
    return RecordingColumns(
        path=source.path,
        data=data,
        flags=flag_data,
        time=t,
        dt=dt,
        time_column=used,
        start=start,
        step_deviation=deviation,
        columns=source.names,
        delimiter=source.delimiter,
        n_missing=n_missing,
    )
