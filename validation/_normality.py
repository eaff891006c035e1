"""Normality of a residual: five goodness-of-fit tests, one verdict, mean and sigma with CIs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.stats
from numpy.typing import ArrayLike, NDArray
from statsmodels.stats.diagnostic import lilliefors, normal_ad

from ._combine import simes_pvalue
from ._input import as_columns, check_alpha

#: Largest N for which Shapiro-Wilk runs: scipy's p-value approximation (Royston) is only
#: stated accurate up to 5000 samples and scipy warns beyond. Larger records are not
#: subsampled (that would add randomness and lose power); the other four tests remain.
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
        Indexed by test (D'Agostino-Pearson, Jarque-Bera, Lilliefors, Anderson-Darling and,
        for N <= 5000, Shapiro-Wilk), columns ``statistic`` and ``pvalue``.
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

    def to_frame(self) -> pd.DataFrame:
        """Return :attr:`table` with a ``reject`` column and the Simes combination row."""
        frame = self.table.copy()
        frame.loc["Simes combination"] = (np.nan, self.pvalue)
        frame["reject"] = frame["pvalue"] <= self.alpha
        return frame


def _estimates(col: NDArray[np.float64], alpha: float) -> tuple[Estimate, Estimate, float]:
    n = col.size
    mean = float(col.mean())
    s = float(col.std(ddof=1))
    t = float(scipy.stats.t.ppf(1.0 - alpha / 2.0, n - 1))
    half = t * s / np.sqrt(n)
    chi_lo = float(scipy.stats.chi2.ppf(alpha / 2.0, n - 1))
    chi_hi = float(scipy.stats.chi2.ppf(1.0 - alpha / 2.0, n - 1))
    sigma = Estimate(
        value=s,
        low=float(s * np.sqrt((n - 1) / chi_hi)),
        high=float(s * np.sqrt((n - 1) / chi_lo)),
        confidence=1.0 - alpha,
    )
    mean_est = Estimate(value=mean, low=mean - half, high=mean + half, confidence=1.0 - alpha)
    mean_p = float(2.0 * scipy.stats.t.sf(abs(mean) / (s / np.sqrt(n)), n - 1))
    return mean_est, sigma, mean_p


def _normality_1d(col: NDArray[np.float64], alpha: float, name: str) -> NormalityResult:
    n = col.size
    rows: dict[str, tuple[float, float]] = {}
    dp = scipy.stats.normaltest(col)
    rows["D'Agostino-Pearson"] = (float(dp.statistic), float(dp.pvalue))
    jb = scipy.stats.jarque_bera(col)
    rows["Jarque-Bera"] = (float(jb.statistic), float(jb.pvalue))
    # "approx" (Dallal-Wilkinson) resolves small p-values; statsmodels falls back to its
    # simulated table above 0.1, where the approximation is not valid.
    lf_stat, lf_p = lilliefors(col, dist="norm", pvalmethod="approx")
    rows["Lilliefors"] = (float(lf_stat), float(lf_p))
    # statsmodels' normal_ad gives a continuous p-value (Stephens' case of estimated mean
    # and variance); scipy.stats.anderson only interpolates a table clipped at 0.15.
    ad_stat, ad_p = normal_ad(col)
    rows["Anderson-Darling"] = (float(ad_stat), float(ad_p))
    if n <= SHAPIRO_MAX_N:
        sw = scipy.stats.shapiro(col)
        rows["Shapiro-Wilk"] = (float(sw.statistic), float(sw.pvalue))
    table = pd.DataFrame.from_dict(rows, orient="index", columns=["statistic", "pvalue"])
    table.index.name = "test"
    combined = simes_pvalue(table["pvalue"].to_list())
    mean, sigma, mean_p = _estimates(col, alpha)
    return NormalityResult(
        name=name,
        n=n,
        alpha=alpha,
        table=table,
        pvalue=combined,
        is_normal=bool(combined > alpha),
        mean=mean,
        sigma=sigma,
        mean_pvalue=mean_p,
        skewness=float(scipy.stats.skew(col)),
        excess_kurtosis=float(scipy.stats.kurtosis(col)),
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
    Tests: D'Agostino-Pearson (``scipy.stats.normaltest``), Jarque-Bera
    (``scipy.stats.jarque_bera``, asymptotic chi-square, conservative for small N),
    Lilliefors (``statsmodels``, Dallal-Wilkinson/table p-values), Anderson-Darling
    (``statsmodels.stats.diagnostic.normal_ad``) and Shapiro-Wilk (``scipy.stats.shapiro``)
    only for N <= 5000; larger records are not subsampled.

    Verdict: the samples are judged normal when Simes' combination of the individual
    p-values exceeds ``alpha``. The tests are strongly positively dependent, so the
    combination keeps the size at most ``alpha`` (Bonferroni would fall to about alpha/2
    here); its measured false-rejection rate is in docs/validation.md.

    The tests assume independent samples; on a correlated residual their p-values are too
    small, so read them together with :func:`whiteness`.
    """
    alpha = check_alpha(alpha)
    columns, _, names, is_2d = as_columns(x, nan_policy)
    results = tuple(
        _normality_1d(col, alpha, label) for col, label in zip(columns, names, strict=True)
    )
    return results if is_2d else results[0]
