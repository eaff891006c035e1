"""Is a residual white Gaussian noise? Whiteness and normality tests, one report and figure.

Works on plain arrays (1-D, or 2-D shaped (samples, residuals)) and never imports
``nhms_env``. :func:`read_columns` is the one reader of CSV/Parquet recordings, used by
:func:`validate_file` and by ``nhms_env``'s recordings and CLI. See docs/validation.md for
the reading rules, the lag choice, the combination rules and their measured
false-rejection rates, and the handling of the DC level.
"""

from ._combine import simes_pvalue
from ._files import validate_file
from ._normality import Estimate, NormalityResult, normality
from ._periodogram import CumulativePeriodogramResult, cumulative_periodogram_test
from ._psd import WelchPSD
from ._recording import RecordingColumns, read_column_names, read_columns
from ._report import ResidualReport, ResidualReports, validate_residual
from ._whiteness import WhitenessResult, whiteness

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
