"""Reading the cells of one column: numbers, 0/1 flags, or times; errors name the row.

The rules (docs/validation.md, "Reading recordings"):

- numbers: int or float cells (Parquet) or their text (CSV, Parquet strings), surrounding
  whitespace ignored; in a semicolon-delimited file a decimal comma is read as a point.
- missing: an empty cell, a Parquet null, or one of :data:`MISSING` (any case).
- booleans are flags, not measurements: in a number column they are an error.
- flags: booleans, ``true``/``false`` (any case) or the numbers 0 and 1; never missing.
- times: numbers in seconds, datetimes (Parquet) or ISO 8601 text (CSV), or timedeltas.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

__all__ = ["MISSING", "Place", "parse_flags", "parse_numbers", "parse_time"]

#: Cell texts read as a missing value (compared after stripping, ignoring case).
MISSING = frozenset({"", "nan", "na", "n/a", "#n/a", "null", "none", "<na>", "nat"})
_BOOLEAN_TEXT = {"true": True, "false": False}
_UTC_OFFSET = re.compile(r"(Z|[+-]\d\d:?\d\d)$", re.IGNORECASE)


@dataclass(frozen=True)
class Place:
    """Where a column lives, for error messages: the file and whether rows have CSV lines."""

    path: Path
    kind: str

    def row(self, row: int) -> str:
        """Data rows are counted from 0; a CSV also gets its line (header = line 1)."""
        return f"row {row} (CSV line {row + 2})" if self.kind == "csv" else f"row {row}"

    def error(self, column: str, message: str) -> ValueError:
        """A ValueError naming the file and the column."""
        return ValueError(f"{str(self.path)!r}: column {column!r} {message}")

    def time_error(self, column: str, message: str) -> ValueError:
        """A ValueError naming the file and the time column."""
        return ValueError(f"{str(self.path)!r}: time column {column!r} {message}")


def _first(mask: NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def _text(series: pd.Series) -> pd.Series:
    # Parquet nulls in an object column become "None"/"nan" here, both in MISSING.
    return series.astype(str).str.strip()


def _kind_error(series: pd.Series, column: str, place: Place) -> ValueError | None:
    dtype = series.dtype
    if pd.api.types.is_bool_dtype(dtype):
        what = "booleans"
    elif pd.api.types.is_datetime64_any_dtype(dtype) or pd.api.types.is_timedelta64_dtype(dtype):
        what = "datetimes or timedeltas"
    elif pd.api.types.is_complex_dtype(dtype):
        what = "complex numbers"
    else:
        return None
    return place.error(
        column, f"holds {what}, not numbers (booleans are read only as 0/1 flag columns)"
    )


def parse_numbers(
    series: pd.Series, column: str, place: Place, *, decimal_comma: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The column as float64 (NaN where missing) and the mask of missing cells.

    Infinities (``inf``, ``-Infinity``) are read as such; the caller decides about them.
    """
    refused = _kind_error(series, column, place)
    if refused is not None:
        raise refused
    if pd.api.types.is_numeric_dtype(series.dtype):
        values = series.to_numpy(dtype=np.float64, na_value=np.nan)
        return values, np.isnan(values)
    text = _text(series)
    missing = text.str.lower().isin(MISSING).to_numpy()
    numeric = text.str.replace(",", ".", regex=False) if decimal_comma else text
    values = pd.to_numeric(numeric.where(~missing, "nan"), errors="coerce").to_numpy(
        dtype=np.float64
    )
    bad = np.isnan(values) & ~missing
    if bad.any():
        row = _first(bad)
        cell = str(text.iloc[row])
        why = "a boolean" if cell.lower() in _BOOLEAN_TEXT else "not a number"
        raise place.error(
            column, f"must hold numbers, but {place.row(row)} holds {series.iloc[row]!r} ({why})"
        )
    return values, missing


def parse_flags(series: pd.Series, column: str, place: Place) -> NDArray[np.bool_]:
    """The column as booleans: True/False, ``true``/``false`` or 0/1; no missing cell."""
    if pd.api.types.is_bool_dtype(series.dtype) and not series.isna().any():
        return series.to_numpy(dtype=bool)
    if pd.api.types.is_numeric_dtype(series.dtype):
        values = series.to_numpy(dtype=np.float64, na_value=np.nan)
    else:
        text = _text(series).str.lower()
        as_bool = text.map(_BOOLEAN_TEXT)
        numbers = pd.to_numeric(text.where(as_bool.isna(), "nan"), errors="coerce")
        values = np.where(as_bool.notna(), as_bool.astype(float), numbers).astype(np.float64)
    bad = ~np.isin(values, (0.0, 1.0))
    if bad.any():
        row = _first(bad)
        raise place.error(
            column,
            f"is a flag column and must hold 0/1 or true/false, but {place.row(row)} holds "
            f"{series.iloc[row]!r}",
        )
    return values == 1.0


def _datetime_seconds(
    stamps: pd.Series, column: str, place: Place, raw: pd.Series
) -> tuple[NDArray[np.float64], pd.Timestamp]:
    bad = stamps.isna().to_numpy()
    if bad.any():
        row = _first(bad)
        raise place.time_error(
            column,
            f"holds datetimes, but {place.row(row)} holds {raw.iloc[row]!r}, which is not an "
            "ISO 8601 datetime (e.g. 2024-05-01T12:00:00.125, optionally with Z or +01:00)",
        )
    start = pd.Timestamp(stamps.iloc[0])
    return (stamps - start).dt.total_seconds().to_numpy(dtype=np.float64), start


def _time_from_text(
    series: pd.Series, column: str, place: Place, decimal_comma: bool
) -> tuple[NDArray[np.float64], pd.Timestamp | None]:
    text = _text(series)
    first = str(text.iloc[0]) if len(text) else ""
    probe = first.replace(",", ".") if decimal_comma else first
    if len(text) == 0 or not np.isnan(pd.to_numeric(pd.Series([probe]), errors="coerce")[0]):
        return _time_numbers(series, column, place, decimal_comma), None
    if first.lower() in MISSING:
        raise place.time_error(column, f"is missing a value at {place.row(0)}")
    stamps = pd.to_datetime(
        text, format="ISO8601", errors="coerce", utc=bool(_UTC_OFFSET.search(first))
    )
    return _datetime_seconds(stamps, column, place, series)


def _time_numbers(
    series: pd.Series, column: str, place: Place, decimal_comma: bool
) -> NDArray[np.float64]:
    values, missing = parse_numbers(series, column, place, decimal_comma=decimal_comma)
    bad = ~np.isfinite(values)
    if bad.any():
        row = _first(bad)
        what = "missing a value" if missing[row] else f"non-finite ({values[row]!r})"
        raise place.time_error(column, f"is {what} at {place.row(row)}")
    return values


def parse_time(
    series: pd.Series, column: str, place: Place, *, decimal_comma: bool = False
) -> tuple[NDArray[np.float64], pd.Timestamp | None]:
    """Times in seconds and, for datetimes, the first one (seconds then count from it).

    Numbers are seconds as written; datetimes (tz-aware ones in UTC) become seconds since
    the first sample; timedeltas become seconds. No cell may be missing.
    """
    dtype = series.dtype
    if pd.api.types.is_datetime64_any_dtype(dtype):
        return _datetime_seconds(series, column, place, series)
    if pd.api.types.is_timedelta64_dtype(dtype):
        if series.isna().any():
            row = _first(series.isna().to_numpy())
            raise place.time_error(column, f"is missing a value at {place.row(row)}")
        return series.dt.total_seconds().to_numpy(dtype=np.float64), None
    if pd.api.types.is_numeric_dtype(dtype) or pd.api.types.is_bool_dtype(dtype):
        return _time_numbers(series, column, place, decimal_comma), None
    return _time_from_text(series, column, place, decimal_comma)
