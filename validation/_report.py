"""One report per residual: whiteness, normality, DC level, text summary, table and figure."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._input import as_columns, check_alpha, check_fs
from ._normality import Estimate, NormalityResult, _normality_1d
from ._whiteness import WhitenessResult, _whiteness_1d

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ResidualReport", "ResidualReports", "validate_residual"]


def _verdict(ok: bool, yes: str, no: str) -> str:
    return yes if ok else no


@dataclass(frozen=True, eq=False)
class ResidualReport:
    """Validation of one residual as white Gaussian noise (paper Sec. V).

    Attributes
    ----------
    name : str
        Residual name.
    fs : float
        Sampling frequency in Hz.
    samples : ndarray
        The finite samples that were tested, in the residual's units.
    n_omitted : int
        Non-finite samples dropped (``nan_policy="omit"``), 0 otherwise.
    whiteness : WhitenessResult
        See :func:`validation.whiteness`.
    normality : NormalityResult
        See :func:`validation.normality`.
    """

    name: str
    fs: float
    samples: NDArray[np.float64]
    n_omitted: int
    whiteness: WhitenessResult
    normality: NormalityResult

    @property
    def n(self) -> int:
        """Number of samples tested."""
        return int(self.samples.size)

    @property
    def alpha(self) -> float:
        """Significance level of both verdicts."""
        return self.whiteness.alpha

    @property
    def mean(self) -> Estimate:
        """Mean (DC level) with its ``1 - alpha`` confidence interval, residual units."""
        return self.normality.mean

    @property
    def sigma(self) -> Estimate:
        """Standard deviation with its ``1 - alpha`` confidence interval, residual units."""
        return self.normality.sigma

    @property
    def is_white(self) -> bool:
        """Whiteness verdict (see :func:`validation.whiteness`)."""
        return self.whiteness.is_white

    @property
    def is_normal(self) -> bool:
        """Normality verdict (see :func:`validation.normality`)."""
        return self.normality.is_normal

    @property
    def is_white_gaussian(self) -> bool:
        """Both verdicts: the GLRT's white-Gaussian-noise assumption is not rejected."""
        return self.is_white and self.is_normal

    def to_frame(self) -> pd.DataFrame:
        """Return every test of the report in one table.

        Returns
        -------
        pandas.DataFrame
            Indexed by test, columns ``family`` ("whiteness" or "normality"),
            ``statistic``, ``pvalue`` and ``reject`` (at ``alpha``).
        """
        parts = []
        for family, frame in (
            ("whiteness", self.whiteness.to_frame()),
            ("normality", self.normality.to_frame()),
        ):
            frame.insert(0, "family", family)
            # Both families end with a "Simes combination" row: keep the index unique.
            frame.index = pd.Index(
                [f"{i} ({family})" if i == "Simes combination" else str(i) for i in frame.index],
                name="test",
            )
            parts.append(frame)
        return pd.concat(parts)

    def summary(self) -> str:
        """Return a plain-text summary of the report."""
        w, z = self.whiteness, self.normality
        a = self.alpha
        duration = self.n / self.fs
        lines = [
            f"Residual {self.name!r}: N = {self.n} samples at fs = {self.fs:g} Hz "
            f"({duration:g} s); {self.n_omitted} non-finite sample(s) omitted",
            f"  mean  = {self.mean}; zero-mean t-test p = {z.mean_pvalue:.3g}",
            f"  sigma = {self.sigma}",
            f"Whiteness: {_verdict(w.is_white, 'WHITE', 'NOT WHITE')} "
            f"(Simes p = {w.pvalue:.3g}, alpha = {a:g})",
        ]
        lb = w.ljung_box.loc[w.ljung_box_lag]
        cp = w.cumulative_periodogram
        lines += [
            f"  {'Ljung-Box, lags 1..' + str(w.ljung_box_lag):<28}Q = {lb['lb_stat']:<12.5g}"
            f"p = {lb['lb_pvalue']:.3g}",
            f"  {'Cumulative periodogram KS':<28}D = {cp.statistic:<12.5g}p = {cp.pvalue:.3g}",
            f"  ACF: {100 * w.acf_fraction_outside:.1f} % of lags 1..{w.acf.size - 1} outside "
            f"+/-{w.band:.3g} (expected {100 * a:g} %)",
            f"  Spectral flatness (Welch, {w.psd.nperseg}-sample Hann segments): "
            f"{w.psd.flatness:.3f}",
            f"Normality: {_verdict(z.is_normal, 'NORMAL', 'NOT NORMAL')} "
            f"(Simes p = {z.pvalue:.3g}, alpha = {a:g})",
        ]
        for test, row in z.table.iterrows():
            lines.append(f"  {test!s:<28}T = {row['statistic']:<12.5g}p = {row['pvalue']:.3g}")
        lines.append(f"  skewness = {z.skewness:.3g}, excess kurtosis = {z.excess_kurtosis:.3g}")
        return "\n".join(lines)

    def plot(self) -> Figure:
        """Figure in the spirit of the paper's Figs. 3-5.

        Panels: time record, histogram with the fitted Gaussian PDF, normal Q-Q plot, Welch
        PSD with the white-noise level, normalised ACF with the white-noise bands, and the
        cumulative periodogram with its Kolmogorov-Smirnov band. Built with
        ``matplotlib.figure.Figure`` (no pyplot), so it works headless.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ._plot import report_figure

        return report_figure(self)


@dataclass(frozen=True, eq=False)
class ResidualReports:
    """Reports of several residuals, the columns of a 2-D input.

    No multiplicity correction is made across residuals: each verdict has size ``alpha``.

    Attributes
    ----------
    reports : tuple of ResidualReport
        One report per column, in column order.
    """

    reports: tuple[ResidualReport, ...]

    def __len__(self) -> int:
        return len(self.reports)

    def __iter__(self) -> Iterator[ResidualReport]:
        return iter(self.reports)

    def __getitem__(self, key: int | str) -> ResidualReport:
        """Return a report by position or by residual name."""
        if isinstance(key, str):
            for report in self.reports:
                if report.name == key:
                    return report
            names = [r.name for r in self.reports]
            raise KeyError(f"no residual named {key!r}; names are {names}")
        return self.reports[key]

    @property
    def names(self) -> list[str]:
        """Residual names."""
        return [r.name for r in self.reports]

    @property
    def is_white(self) -> NDArray[np.bool_]:
        """Whiteness verdict of each residual."""
        return np.array([r.is_white for r in self.reports], dtype=bool)

    @property
    def is_normal(self) -> NDArray[np.bool_]:
        """Normality verdict of each residual."""
        return np.array([r.is_normal for r in self.reports], dtype=bool)

    def to_frame(self) -> pd.DataFrame:
        """One row per residual: N, mean, sigma, combined p-values and verdicts."""
        rows = [
            {
                "n": r.n,
                "mean": r.mean.value,
                "sigma": r.sigma.value,
                "whiteness_pvalue": r.whiteness.pvalue,
                "is_white": r.is_white,
                "normality_pvalue": r.normality.pvalue,
                "is_normal": r.is_normal,
            }
            for r in self.reports
        ]
        return pd.DataFrame(rows, index=pd.Index(self.names, name="residual"))

    def summary(self) -> str:
        """Return the text summaries of all residuals."""
        return "\n\n".join(r.summary() for r in self.reports)

    def plot(self, which: int | str = 0) -> Figure:
        """Return the figure of one residual (see :meth:`ResidualReport.plot`)."""
        return self[which].plot()


def validate_residual(
    x: ArrayLike,
    fs: float = 1.0,
    *,
    alpha: float = 0.05,
    nan_policy: str = "raise",
    lags: int | Sequence[int] | None = None,
    name: str | None = None,
) -> ResidualReport | ResidualReports:
    """Validate a residual as white Gaussian noise: whiteness, normality and DC level.

    Parameters
    ----------
    x : array_like
        1-D series of at least 20 samples, or 2-D (samples, residuals); a pandas Series or
        DataFrame is accepted and its name(s) label the report(s).
    fs : float
        Sampling frequency in Hz.
    alpha : float
        Significance level of both verdicts; confidence level ``1 - alpha`` of the CIs.
    nan_policy : {"raise", "omit"}
        NaN or inf samples raise a ValueError, or are dropped ("omit").
    lags : int or sequence of int, optional
        Ljung-Box lags, see :func:`validation.whiteness`.
    name : str, optional
        Name of a 1-D residual in the report (default: the Series name or "x").

    Returns
    -------
    ResidualReport or ResidualReports
        One report for 1-D input, a collection of reports for 2-D input.

    Raises
    ------
    ValueError
        As :func:`validation.whiteness` and :func:`validation.normality`.
    """
    alpha = check_alpha(alpha)
    fs = check_fs(fs)
    columns, omitted, names, is_2d = as_columns(x, nan_policy)
    if name is not None and not is_2d:
        names = [str(name)]
    reports = tuple(
        ResidualReport(
            name=label,
            fs=fs,
            samples=col,
            n_omitted=n_bad,
            whiteness=_whiteness_1d(col, fs, lags, alpha, label),
            normality=_normality_1d(col, alpha, label),
        )
        for col, n_bad, label in zip(columns, omitted, names, strict=True)
    )
    return ResidualReports(reports) if is_2d else reports[0]
