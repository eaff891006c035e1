"""Reading a user's recording (CSV or Parquet) and computing its leakage residual with its
validity (the documented column names and ``--columns`` renames: :mod:`._recording_args`).

:mod:`.recordings` runs the ``validate`` and ``detect`` commands on what this returns.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..params import NHMSParameters
from ._recording_args import COLUMNS, parse_column_map

__all__ = [
    "COLUMNS",
    "RESIDUAL_INPUTS",
    "ComputedResidual",
    "LowValidityWarning",
    "Recording",
    "parse_column_map",
    "read_for_residual",
    "read_recording",
    "residual_of",
    "write_recording",
]


@dataclass(frozen=True)
class Recording:
    """A uniformly sampled recording. ``data`` holds float columns keyed by documented name."""

    path: Path
    data: dict[str, np.ndarray]
    dt: float
    fault_active: np.ndarray | None = None

    @property
    def t(self) -> np.ndarray:
        return self.data["time"]


def _kind(path: Path) -> str:
    # One definition of the accepted suffixes, shared with validation.validate_file; from the
    # reader's module, which needs only pandas: validation._files loads the statistics stack
    # (scipy.stats, statsmodels), a second of start-up for every `nhms simulate`.
    from validation._source import CSV_SUFFIXES as _CSV_SUFFIXES
    from validation._source import PARQUET_SUFFIXES as _PARQUET_SUFFIXES

    name = path.name.lower()
    if name.endswith(_CSV_SUFFIXES):
        return "csv"
    if name.endswith(_PARQUET_SUFFIXES):
        return "parquet"
    raise ValueError(
        f"FILE must be a CSV ({', '.join(_CSV_SUFFIXES)}) or Parquet "
        f"({', '.join(_PARQUET_SUFFIXES)}) recording, got {str(path)!r}"
    )


def read_recording(
    path: str | os.PathLike[str],
    *,
    columns: Mapping[str, str] | None = None,
    required: Sequence[str] = COLUMNS,
    fs: float | None = None,
    time_rtol: float = 1e-3,
) -> Recording:
    """Read and check a recording with :func:`validation.read_columns`' rules.

    Those rules (docs/validation.md, "Reading recordings") cover booleans, missing values,
    the time step, datetime and ISO 8601 time columns, delimiters, compression and column
    names with spaces; this function adds the documented names, the optional
    ``fault_active`` flag and the CLI's wording.

    Parameters
    ----------
    path : path
        CSV (header row; ``,``, ``;``, tab or ``|`` delimited, optionally compressed) or
        Parquet file.
    columns : mapping, optional
        Renames ``{name in the file: documented name}``.
    required : sequence of str
        Documented names that must be present (after renaming). ``time`` may be omitted when
        ``fs`` is given.
    fs : float, optional
        Sampling frequency, Hz. Without a time column it builds one starting at 0 s; with a
        time column (always checked: strictly increasing and uniform, in s or datetimes, and
        kept as is) it must agree with its step to ``time_rtol``.
    time_rtol : float
        Allowed relative deviation of a time step from the median step.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        Missing column, text or booleans in a numeric column, a missing value, a time column
        that is not increasing or not uniform (the message names the file, the column and the
        first bad row), a directory or FIFO, or ``fs`` disagreeing with the time column.
    """
    from validation import read_column_names, read_columns

    p = Path(path)
    if fs is not None and not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"--fs must be a positive sampling frequency in Hz, got {fs}")
    mapping = {str(k): v for k, v in (columns or {}).items()}
    names = read_column_names(p, rename=mapping)
    need = [c for c in required if not (c == "time" and fs is not None)]
    missing = [c for c in need if c not in names]
    if missing:
        raise ValueError(
            f"column(s) {missing} missing from {str(p)!r}; its columns are {list(names)}."
            " Rename with --columns old=new"
        )
    # A present time column is kept even with fs (replacing it would shift the user's
    # times) and checked against fs below, in the CLI's words.
    has_time = "time" in names
    rec = read_columns(
        p,
        [c for c in need if c != "time"],
        optional=("fault_active",),
        flags=("fault_active",),
        rename=mapping,
        fs=None if has_time else fs,
        time_rtol=time_rtol,
    )
    if rec.n < 4:
        raise ValueError(f"{str(p)!r} has {rec.n} rows; at least 4 are needed")
    if fs is not None and has_time and abs(fs * rec.dt - 1.0) > time_rtol:
        raise ValueError(
            f"--fs {fs:g} Hz disagrees with the time column, which is sampled at "
            f"{1.0 / rec.dt:g} Hz (step {rec.dt!r} s; allowed relative difference "
            f"{time_rtol:g}); drop --fs or fix the time column"
        )
    return Recording(p, {"time": rec.time, **rec.data}, rec.dt, rec.flags.get("fault_active"))


def write_recording(path: Path, data: Mapping[str, np.ndarray]) -> None:
    """Write columns as CSV or Parquet by the file suffix."""
    frame = pd.DataFrame(dict(data))
    if _kind(path) == "csv":
        frame.to_csv(path, index=False)
    else:
        frame.to_parquet(path, index=False)


#: Columns the leakage residual needs (the position is not used at rest).
RESIDUAL_INPUTS = ("time", "pressure", "valve", "supply")


def read_for_residual(
    path: Path, mapping: Mapping[str, str], fs: float | None, residual_column: str | None = None
) -> Recording:
    """Read a ``residual`` column if the file has one (or ``residual_column``), else the inputs."""
    m = dict(mapping)
    if residual_column is not None:
        # Read the user's column under its own name (renaming it to "residual" first hid the
        # name from the error message and made --column time lose the time axis); it is
        # listed first so that a missing one is what the error names.
        required = tuple(dict.fromkeys((residual_column, "time")))
        rec = read_recording(path, columns=m, required=required, fs=fs)
        data = {**rec.data, "residual": rec.data[residual_column]}
        return Recording(rec.path, data, rec.dt, rec.fault_active)
    from validation import read_column_names

    has_residual = "residual" in read_column_names(path, rename=m)
    required = ("time", "residual") if has_residual else RESIDUAL_INPUTS
    return read_recording(path, columns=m, required=required, fs=fs)


class LowValidityWarning(UserWarning):
    """Fewer than half of a leakage residual's samples are valid (docs/MODEL.md#validity-ratio)."""


@dataclass(frozen=True)
class ComputedResidual:
    """A residual and, when it was computed here, its per-sample validity."""

    values: np.ndarray
    valid: np.ndarray | None
    validity_ratio: np.ndarray | None

    def summary(self) -> dict[str, float | None]:
        if self.valid is None or self.validity_ratio is None:
            return {"valid_fraction": None, "median_validity_ratio": None}
        return {
            "valid_fraction": float(self.valid.mean()),
            "median_validity_ratio": float(np.median(self.validity_ratio)),
        }

    def text(self) -> str:
        s = self.summary()
        if s["valid_fraction"] is None:
            return "residual validity: not checked (values read from the file, not computed)"
        return (
            f"residual validity: {s['valid_fraction']:.1%} of samples valid, median validity "
            f"ratio sigma/(p - y2) = {s['median_validity_ratio']:.3g}"
        )

    def warn_if_low(self) -> None:
        # Warn, not refuse: the paper's own operating point has a low valid fraction
        # (docs/reproduction.md), so refusing would reject the reference case.
        s = self.summary()
        if s["valid_fraction"] is not None and s["valid_fraction"] < 0.5:
            warnings.warn(
                f"only {s['valid_fraction']:.1%} of the leakage residual's samples are valid "
                f"(median validity ratio {s['median_validity_ratio']:.3g}; the Euler "
                "approximation needs it << 1 and y2 < p, docs/MODEL.md#validity-ratio)",
                LowValidityWarning,
                stacklevel=3,
            )


def residual_of(rec: Recording, params: NHMSParameters, noise_std: float) -> ComputedResidual:
    if "residual" in rec.data:
        return ComputedResidual(rec.data["residual"], None, None)
    # imported here: it loads numba (~0.4 s), which a file refused while reading never needs
    from ..residuals import leakage_residual

    r = leakage_residual(
        rec.data["pressure"], rec.data["valve"], rec.data["supply"], params, noise_std=noise_std
    )
    return ComputedResidual(
        np.asarray(r.values), np.asarray(r.valid, bool), np.asarray(r.validity_ratio, float)
    )
