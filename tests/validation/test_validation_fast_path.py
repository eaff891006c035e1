"""validate_residual's statistics equal, bit for bit, the scipy.stats calls they replace.

The report calls scipy's special functions and computes the KS distance and the moments
itself, instead of going through ``scipy.stats.kstest``, ``skew``, ``kurtosis`` and the
``t``/``chi2``/``norm`` objects (whose argument and NaN handling cost more than the tests of
a short series). These checks hold the two to exact equality on many series, so every
verdict, p-value and interval is what the scipy.stats calls give.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from validation import ResidualReport, simes_pvalue, validate_residual
from validation._scale import standardise


def _series(rng: np.random.Generator, kind: str, n: int) -> np.ndarray:
    if kind == "normal":
        return rng.normal(3.0, 0.1, n)
    if kind == "t5":
        return rng.standard_t(5, n) * 1e-7
    if kind == "uniform":
        return rng.uniform(-1e200, 1e200, n)
    if kind == "ar1":
        e = rng.normal(size=n)
        x = np.empty(n)
        x[0] = e[0]
        for i in range(1, n):
            x[i] = 0.6 * x[i - 1] + e[i]
        return x
    assert kind == "lumpy"  # few distinct values: ties in every statistic
    return rng.integers(0, 3, n).astype(np.float64)


def _reference(x: np.ndarray, alpha: float) -> dict[str, float]:
    """What validate_residual computed through scipy.stats before the fast path."""
    std = standardise(x)
    z = std.z
    n = z.size
    s_u = std.sd_u * float(np.sqrt(n / (n - 1.0)))
    t = float(scipy.stats.t.ppf(1.0 - alpha / 2.0, n - 1))
    half_u = t * s_u / np.sqrt(n)
    chi_lo = float(scipy.stats.chi2.ppf(alpha / 2.0, n - 1))
    chi_hi = float(scipy.stats.chi2.ppf(1.0 - alpha / 2.0, n - 1))
    return {
        "skewness": float(scipy.stats.skew(z)),
        "excess_kurtosis": float(scipy.stats.kurtosis(z)),
        "mean_low": std.to_units(std.mean_u - half_u),
        "mean_high": std.to_units(std.mean_u + half_u),
        "sigma_low": std.to_units(s_u * np.sqrt((n - 1) / chi_hi)),
        "sigma_high": (std.to_units(s_u * np.sqrt((n - 1) / chi_lo)) if chi_lo > 0.0 else math.inf),
        "mean_pvalue": float(2.0 * scipy.stats.t.sf(abs(std.mean_u) / (s_u / np.sqrt(n)), n - 1)),
        "band": float(scipy.stats.norm.ppf(1.0 - alpha / 2.0)) / np.sqrt(n),
    }


def _fast(r: ResidualReport) -> dict[str, float]:
    norm, white = r.normality, r.whiteness
    return {
        "skewness": norm.skewness,
        "excess_kurtosis": norm.excess_kurtosis,
        "mean_low": norm.mean.low,
        "mean_high": norm.mean.high,
        "sigma_low": norm.sigma.low,
        "sigma_high": norm.sigma.high,
        "mean_pvalue": norm.mean_pvalue,
        "band": white.band,
    }


def _check(x: np.ndarray, alpha: float) -> ResidualReport:
    r = validate_residual(x, 1000.0, alpha=alpha)
    assert isinstance(r, ResidualReport)
    assert _fast(r) == _reference(x, alpha)  # == on floats: bit for bit (inf == inf)
    cp = r.whiteness.cumulative_periodogram
    ks = scipy.stats.kstest(cp.cumulative[:-1], "uniform")
    assert (cp.statistic, cp.pvalue) == (float(ks.statistic), float(ks.pvalue))
    # the table as it was built before (a dict of rows), and the verdicts' combinations
    table = r.normality.table
    rows = {str(k): (float(v.statistic), float(v.pvalue)) for k, v in table.iterrows()}
    before = pd.DataFrame.from_dict(rows, orient="index", columns=["statistic", "pvalue"])
    before.index.name = "test"
    pd.testing.assert_frame_equal(table, before)
    white = r.whiteness
    assert white.pvalue == simes_pvalue([white.ljung_box_pvalue, cp.pvalue])
    assert r.normality.pvalue == simes_pvalue(table["pvalue"].to_list())
    return r


@pytest.mark.parametrize("kind", ["normal", "t5", "uniform", "ar1", "lumpy"])
def test_report_statistics_equal_scipy_stats_on_many_series(kind: str) -> None:
    rng = np.random.default_rng(sum(map(ord, kind)))
    verdicts = set()
    for n in (20, 21, 22, 23, 24, 25, 37, 50, 64, 99, 100, 257, 1000, 4999, 5001):
        for _ in range(8):
            r = _check(_series(rng, kind, n), 0.05)
            verdicts.add((r.is_white, r.is_normal, r.is_white_gaussian))
    if kind in ("ar1", "lumpy"):  # far from white Gaussian: the comparison saw rejections
        assert any(not v[2] for v in verdicts), verdicts


@pytest.mark.parametrize("alpha", [5e-324, 1e-300, 1e-12, 0.01, 0.5, 0.99, 1.0 - 2.0**-53])
def test_intervals_equal_scipy_stats_at_every_alpha(alpha: float) -> None:
    rng = np.random.default_rng(7)
    for n in (20, 200, 6000):
        _check(rng.normal(size=n), alpha)
