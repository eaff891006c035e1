"""Is a residual white Gaussian noise? Whiteness and normality tests, one report and figure.

Works on plain arrays (1-D, or 2-D shaped (samples, residuals)) and never imports
``nhms_env``. :func:`read_columns` is the one reader of CSV/Parquet recordings, used by
:func:`validate_file` and by ``nhms_env``'s recordings and CLI. See docs/validation.md for
the reading rules, the lag choice, the combination rules and their measured
false-rejection rates, and the handling of the DC level.

The public names are imported on first use, so that ``from validation import
read_columns`` does not load statsmodels and scipy.stats, which only the tests need.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._combine import simes_pvalue
    from ._files import validate_file
    from ._normality import Estimate, NormalityResult, normality
    from ._periodogram import CumulativePeriodogramResult, cumulative_periodogram_test
    from ._psd import WelchPSD
    from ._recording import RecordingColumns, read_column_names, read_columns
    from ._report import ResidualReport, ResidualReports, validate_residual
    from ._whiteness import WhitenessResult, whiteness

_WHERE = {
    "CumulativePeriodogramResult": "_periodogram",
    "Estimate": "_normality",
    "NormalityResult": "_normality",
    "RecordingColumns": "_recording",
    "ResidualReport": "_report",
    "ResidualReports": "_report",
    "WelchPSD": "_psd",
    "WhitenessResult": "_whiteness",
    "cumulative_periodogram_test": "_periodogram",
    "normality": "_normality",
    "read_column_names": "_recording",
    "read_columns": "_recording",
    "simes_pvalue": "_combine",
    "validate_file": "_files",
    "validate_residual": "_report",
    "whiteness": "_whiteness",
}

__all__ = [
    "CumulativePeriodogramResult",
    "Estimate",
    "NormalityResult",
    "RecordingColumns",
    "ResidualReport",
    "ResidualReports",
    "WelchPSD",
    "WhitenessResult",
    "cumulative_periodogram_test",
    "normality",
    "read_column_names",
    "read_columns",
    "simes_pvalue",
    "validate_file",
    "validate_residual",
    "whiteness",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'validation' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
