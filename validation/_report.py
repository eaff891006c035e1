"""One report per residual: whiteness, normality, DC level, text summary, table and figure."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._arrays import as_columns
from ._combine import bonferroni_pvalue
from ._input import check_alpha, check_duration, check_fs
from ._normality import Estimate, NormalityResult, _normality_1d
from ._scale import standardise
from ._whiteness import WhitenessResult, _whiteness_1d

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["ResidualReport", "ResidualReports", "validate_residual"]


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
    def pvalue(self) -> float:
        """p-value of the joint hypothesis "white Gaussian noise".

        Bonferroni's ``min(1, 2 * min(p_white, p_normal))`` of the whiteness and normality
        p-values (each a Simes combination): valid whatever the dependence between the two
        families, and the families are close to independent under H0 (measured Spearman
        |rho| <= 0.02), so it costs at most about ``alpha**2 / 4`` of size.
        """
        return bonferroni_pvalue([self.whiteness.pvalue, self.normality.pvalue])

    @property
    def is_white_gaussian(self) -> bool:
        """The GLRT's white-Gaussian-noise assumption is not rejected: ``pvalue > alpha``.

        One test of size at most ``alpha`` (each family judged at ``alpha / 2``), not
        ``is_white and is_normal``: that "and" of two level-alpha verdicts rejects white
        Gaussian noise about ``2 * alpha`` of the time (measured 0.085-0.093 at alpha =
        0.05). So a series can be ``is_white`` False (p_white in (alpha/2, alpha]) and still
        ``is_white_gaussian`` True; docs/validation.md has the measured sizes and power.
        """
        return self.pvalue > self.alpha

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
        joint = pd.DataFrame(
            {
                "family": ["white Gaussian"],
                "statistic": [np.nan],
                "pvalue": [self.pvalue],
                "reject": [not self.is_white_gaussian],
            },
            index=pd.Index(["Bonferroni combination (white Gaussian)"], name="test"),
        )
        return pd.concat([*parts, joint])

    def summary(self) -> str:
        """Return a plain-text summary of the report."""
        from ._text import report_summary

        return report_summary(self)

    def plot(self, *, ax: Figure | Sequence[Axes] | NDArray[np.object_] | None = None) -> Figure:
        """Figure in the spirit of the paper's Figs. 3-5.

        Panels: time record, histogram with the fitted Gaussian PDF, normal Q-Q plot, Welch
        PSD with the white-noise level, normalised ACF with the white-noise bands, and the
        cumulative periodogram with its Kolmogorov-Smirnov band. Built with
        ``matplotlib.figure.Figure`` (no pyplot), so it works headless.

        Parameters
        ----------
        ax : None, matplotlib.figure.Figure or 6 Axes
            Where to draw the six panels: None makes a new figure; a Figure (for example a
            subfigure of a larger one) gets a 2 x 3 grid of new axes; six existing Axes (a
            sequence or an array of any shape) are drawn on in the order above. One Axes
            cannot hold six panels and is a ValueError.

        Returns
        -------
        matplotlib.figure.Figure
            The figure holding the panels (the parent figure when ``ax`` are given).
        """
        from ._plot import report_figure

        return report_figure(self, ax)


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

    @property
    def is_white_gaussian(self) -> NDArray[np.bool_]:
        """Joint verdict of each residual (see :attr:`ResidualReport.is_white_gaussian`)."""
        return np.array([r.is_white_gaussian for r in self.reports], dtype=bool)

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
                "pvalue": r.pvalue,
                "is_white_gaussian": r.is_white_gaussian,
            }
            for r in self.reports
        ]
        return pd.DataFrame(rows, index=pd.Index(self.names, name="residual"))

    def summary(self) -> str:
        """Return the text summaries of all residuals."""
        return "\n\n".join(r.summary() for r in self.reports)

    def plot(
        self,
        which: int | str = 0,
        *,
        ax: Figure | Sequence[Axes] | NDArray[np.object_] | None = None,
    ) -> Figure:
        """Return the figure of one residual, by position or name.

        ``ax`` as in :meth:`ResidualReport.plot`.
        """
        return self[which].plot(ax=ax)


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
        As :func:`validation.whiteness` and :func:`validation.normality`: text, booleans,
        complex numbers or datetimes in ``x``, non-finite samples (``nan_policy="raise"``),
        fewer than 20 samples, a constant series, invalid ``fs`` (not positive and finite,
        or so small that the record's duration ``N / fs`` overflows), ``alpha`` or ``lags``.

    Notes
    -----
    Every test is location- and scale-invariant and runs on the standardised series
    (scaled by an exact power of two, centred, divided by its standard deviation), so
    ``a * x + b`` gives the same verdicts and p-values as ``x`` for any finite ``a != 0``
    from 1e-300 to 1e300; mean, sigma and PSD stay in the units of ``x``.
    """
    alpha = check_alpha(alpha)
    fs = check_fs(fs)
    columns, omitted, names, is_2d = as_columns(x, nan_policy)
    if name is not None and not is_2d:
        names = [str(name)]
    for col in columns:
        check_duration(col.size, fs)
    reports = tuple(
        _report_1d(col, n_bad, label, fs, alpha, lags)
        for col, n_bad, label in zip(columns, omitted, names, strict=True)
    )
    return ResidualReports(reports) if is_2d else reports[0]


def _report_1d(
    col: NDArray[np.float64],
    n_omitted: int,
    name: str,
    fs: float,
    alpha: float,
    lags: int | Sequence[int] | None,
) -> ResidualReport:
    std = standardise(col)
    return ResidualReport(
        name=name,
        fs=fs,
        samples=col,
        n_omitted=n_omitted,
        whiteness=_whiteness_1d(col, fs, lags, alpha, name, std),
        normality=_normality_1d(col, alpha, name, std),
    )
