"""Normality of a residual: five goodness-of-fit tests, one verdict, mean and sigma with CIs."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import scipy.special
import scipy.stats
from numpy.typing import ArrayLike, NDArray
from statsmodels.stats.diagnostic import normal_ad

from ._arrays import as_columns
from ._combine import simes_pvalue
from ._input import check_alpha
from ._scale import Standardised, standardise

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Largest N for which Shapiro-Wilk runs: scipy's p-value approximation (Royston) is only
#: stated accurate up to 5000 samples and scipy warns beyond. Larger records are not
#: subsampled (that would add randomness and lose power); the other tests remain.
SHAPIRO_MAX_N = 5000

__all__ = ["Estimate", "NormalityResult", "normality"]


@dataclass(frozen=True)
class Estimate:
    """A point estimate with a two-sided confidence interval.

    Attributes
    ----------
    value : float
        Point estimate, in the units of the residual.
    low, high : float
        Confidence interval bounds, same units.
    confidence : float
        Confidence level of the interval, ``1 - alpha``.
    """

    value: float
    low: float
    high: float
    confidence: float

    def __str__(self) -> str:
        return (
            f"{self.value:.6g} [{self.low:.6g}, {self.high:.6g}] ({100 * self.confidence:g} % CI)"
        )


@dataclass(frozen=True, eq=False)
class NormalityResult:
    """Result of :func:`normality` for one residual.

    Attributes
    ----------
    name : str
        Residual name.
    n : int
        Number of samples tested.
    alpha : float
        Significance level of the verdict and confidence level ``1 - alpha`` of the CIs.
    table : pandas.DataFrame
        Indexed by test (Anderson-Darling and, for N <= 5000, Shapiro-Wilk), columns
        ``statistic`` and ``pvalue``. These are the tests whose p-values hold their level at
        every N and every level measured (docs/validation.md); Jarque-Bera,
        D'Agostino-Pearson and Lilliefors are not run: their p-values are liberal (measured
        there).
    pvalue : float
        Simes' combination of the p-values in ``table``.
    is_normal : bool
        ``pvalue > alpha``.
    mean : Estimate
        Sample mean with its Student-t interval.
    sigma : Estimate
        Sample standard deviation (ddof = 1) with its chi-square interval.
    mean_pvalue : float
        p-value of the one-sample t-test of a zero mean (the DC level).
    skewness : float
        Sample skewness (0 for a Gaussian).
    excess_kurtosis : float
        Sample excess kurtosis (0 for a Gaussian).
    samples : ndarray
        The samples tested, in the residual's units (for the figure).
    """

    name: str
    n: int
    alpha: float
    table: pd.DataFrame
    pvalue: float
    is_normal: bool
    mean: Estimate
    sigma: Estimate
    mean_pvalue: float
    skewness: float
    excess_kurtosis: float
    samples: NDArray[np.float64]

    def to_frame(self) -> pd.DataFrame:
        """Return :attr:`table` with a ``reject`` column and the Simes combination row."""
        frame = self.table.copy()
        frame.loc["Simes combination"] = (np.nan, self.pvalue)
        frame["reject"] = frame["pvalue"] <= self.alpha
        return frame

    def summary(self) -> str:
        """Return a plain-text summary: verdict, each test, mean, sigma, moments."""
        from ._text import normality_lines

        return "\n".join(normality_lines(self))

    def plot(self, *, ax: Figure | Sequence[Axes] | NDArray[np.object_] | None = None) -> Figure:
        """Plot the histogram with the fitted Gaussian PDF and the normal Q-Q plot.

        Parameters
        ----------
        ax : None, matplotlib.figure.Figure or sequence of 2 Axes
            None makes a new figure; a Figure (or subfigure) gets two new axes; two existing
            Axes are drawn on in the order histogram, Q-Q plot. One Axes cannot hold both
            panels and is a ValueError.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ._plot import normality_figure

        return normality_figure(self, ax)


def _estimates(std: Standardised, alpha: float) -> tuple[Estimate, Estimate, float]:
    """Mean and sigma with their intervals, in the series' units, and the zero-mean p-value.

    The quantiles are the special functions behind ``scipy.stats.t`` and ``chi2`` (their
    ``_ppf`` and ``_sf``), called directly: the same numbers bit for bit, without the ~0.1 ms
    of argument handling per call of the distribution objects (a Monte Carlo of thousands of
    reports pays it five times per report; tests/validation/test_validation_fast_path.py).
    """
    n = std.z.size
    df = n - 1
    # In the scaled units u (|u| < 1) nothing overflows; the results are scaled back exactly.
    s_u = std.sd_u * float(np.sqrt(n / (n - 1.0)))
    t = float(scipy.special.stdtrit(df, 1.0 - alpha / 2.0))
    half_u = t * s_u / np.sqrt(n)
    chi_lo = _chi2_ppf(alpha / 2.0, df)
    chi_hi = _chi2_ppf(1.0 - alpha / 2.0, df)
    sigma = Estimate(
        value=std.to_units(s_u),
        low=std.to_units(s_u * np.sqrt((n - 1) / chi_hi)),
        # chi_lo is 0 for alpha below ~1e-300: the interval then has no upper end
        high=std.to_units(s_u * np.sqrt((n - 1) / chi_lo)) if chi_lo > 0.0 else math.inf,
        confidence=1.0 - alpha,
    )
    mean = Estimate(
        value=std.mean,
        low=std.to_units(std.mean_u - half_u),
        high=std.to_units(std.mean_u + half_u),
        confidence=1.0 - alpha,
    )
    mean_p = float(2.0 * scipy.special.stdtr(df, -(abs(std.mean_u) / (s_u / np.sqrt(n)))))
    return mean, sigma, mean_p


def _chi2_ppf(p: float, df: int) -> float:
    """``scipy.stats.chi2.ppf(p, df)`` for p in [0, 1] (its ``_ppf``, and its ends)."""
    if p <= 0.0:
        return 0.0
    if p >= 1.0:
        return math.inf
    return float(2.0 * scipy.special.gammaincinv(df / 2.0, p))


def _moments(z: NDArray[np.float64]) -> tuple[float, float]:
    """Skewness and excess kurtosis of ``z``: ``scipy.stats.skew`` and ``kurtosis`` (biased,
    Fisher), by the same operations in the same order (the same floats), without their
    ~0.5 ms each of axis and NaN handling."""
    mean = float(np.mean(z))
    d = z - mean
    d2 = d**2
    m2 = float(np.mean(d2))
    m3 = float(np.mean(d2 * d))
    m4 = float(np.mean(d2**2))
    if m2 <= (np.finfo(np.float64).eps * mean) ** 2:
        return math.nan, math.nan
    return m3 / m2**1.5, m4 / m2**2.0 - 3.0


def _test_table(z: NDArray[np.float64]) -> pd.DataFrame:
    names = ["Anderson-Darling"]
    # statsmodels' normal_ad gives a continuous p-value (Stephens' case of estimated mean
    # and variance); scipy.stats.anderson only interpolates a table clipped at 0.15.
    ad_stat, ad_p = normal_ad(z)
    values = [(float(ad_stat), float(ad_p))]
    if z.size <= SHAPIRO_MAX_N:
        sw = scipy.stats.shapiro(z)
        names.append("Shapiro-Wilk")
        values.append((float(sw.statistic), float(sw.pvalue)))
    return pd.DataFrame(
        np.array(values, dtype=np.float64),
        index=pd.Index(names, name="test"),
        columns=["statistic", "pvalue"],
    )


def _normality_1d(
    col: NDArray[np.float64], alpha: float, name: str, std: Standardised | None = None
) -> NormalityResult:
    std = standardise(col) if std is None else std
    z = std.z
    table = _test_table(z)
    combined = simes_pvalue(table["pvalue"].to_list())
    mean, sigma, mean_p = _estimates(std, alpha)
    skewness, excess_kurtosis = _moments(z)
    return NormalityResult(
        name=name,
        n=int(z.size),
        alpha=alpha,
        table=table,
        pvalue=combined,
        is_normal=bool(combined > alpha),
        mean=mean,
        sigma=sigma,
        mean_pvalue=mean_p,
        skewness=skewness,
        excess_kurtosis=excess_kurtosis,
        samples=col,
    )


def normality(
    x: ArrayLike, *, alpha: float = 0.05, nan_policy: str = "raise"
) -> NormalityResult | tuple[NormalityResult, ...]:
    """Test whether a residual's samples are Gaussian.

    Parameters
    ----------
    x : array_like
        1-D series of at least 20 samples, or 2-D (samples, residuals) to test each column.
    alpha : float
        Significance level of the verdict; the confidence intervals are at ``1 - alpha``.
    nan_policy : {"raise", "omit"}
        What to do with NaN or inf samples: ValueError, or drop them.

    Returns
    -------
    NormalityResult or tuple of NormalityResult
        One result for 1-D input, one per column for 2-D input.

    Raises
    ------
    ValueError
        Non-finite samples (with ``nan_policy="raise"``), fewer than 20 samples, a constant
        series, a transposed 2-D array, or an invalid ``alpha`` or ``nan_policy``.

    Notes
    -----
    Tests: Anderson-Darling (``statsmodels.stats.diagnostic.normal_ad``, Stephens' case of
    estimated mean and variance) and Shapiro-Wilk (``scipy.stats.shapiro``) for N <= 5000;
    larger records are not subsampled. Both are location- and scale-invariant and run on the
    standardised series, so any finite scale gives the same p-values. Left out because
    their p-values are liberal on Gaussian white noise (measured, docs/validation.md):
    Jarque-Bera (asymptotic chi-square: 1.3-1.4 % rejections at a nominal 0.5 % for N = 50 to
    200), D'Agostino-Pearson (3.3-3.6 % at 2.5 % for N = 20 to 100) and Lilliefors
    (statsmodels' table approximation: 17 % of p-values <= 0.10 at N = 1e5).

    Verdict: the samples are judged normal when Simes' combination of the p-values exceeds
    ``alpha`` (for N > 5000 the Anderson-Darling p-value alone). Simes' rule is valid (size
    <= alpha) when the p-values are positively regression dependent (Sarkar 1998), which
    these two tests of the same samples are (both react to the same skewness and tails); its
    measured false-rejection rate is in docs/validation.md.

    The tests assume independent samples; on a correlated residual their p-values are too
    small, so read them together with :func:`whiteness`.
    """
    alpha = check_alpha(alpha)
    columns, _, names, is_2d = as_columns(x, nan_policy)
    results = tuple(
        _normality_1d(col, alpha, label) for col, label in zip(columns, names, strict=True)
    )
    return results if is_2d else results[0]
