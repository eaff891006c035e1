"""Normality: the test table against scipy/statsmodels, the Simes verdict, mean and sigma CIs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import scipy.stats
from statsmodels.stats.diagnostic import normal_ad

from validation import NormalityResult, ResidualReport, normality, simes_pvalue

TESTS = ["Anderson-Darling", "Shapiro-Wilk"]

RateCI = Callable[..., tuple[float, float]]
WhiteNoiseReports = Callable[[int, int, int], list[ResidualReport]]
#: one xdist unit with test_validation_size, whose N = 1000 white-noise draw the rate check
#: reads (tests/validation/conftest.py, white_noise_reports)
XDIST_GROUP = "white-noise reports"
#: (n, reps, seed) of test_validation_size's N = 1000 draw
SHARED_1000 = (1000, 2000, 1010)


def single(x: np.ndarray, **kwargs: object) -> NormalityResult:
    result = normality(x, **kwargs)  # type: ignore[arg-type]
    assert isinstance(result, NormalityResult)
    return result


def test_table_layout_and_shapiro_only_where_n_allows() -> None:
    rng = np.random.default_rng(1)
    small = single(rng.standard_normal(5000))
    large = single(rng.standard_normal(5001))
    assert small.table.index.tolist() == TESTS
    assert large.table.index.tolist() == TESTS[:-1]
    assert list(small.table.columns) == ["statistic", "pvalue"]
    assert small.table.index.name == "test"


def test_table_equals_the_libraries() -> None:
    rng = np.random.default_rng(2)
    x = rng.gamma(20.0, size=700)
    table = single(x).table
    expected = {
        "Anderson-Darling": normal_ad(x),
        "Shapiro-Wilk": tuple(scipy.stats.shapiro(x)),
    }
    # The tests run on the standardised series: equal to the libraries on x up to rounding.
    for test, (stat, p) in expected.items():
        assert table.loc[test, "statistic"] == pytest.approx(stat, rel=1e-9)
        assert table.loc[test, "pvalue"] == pytest.approx(p, rel=1e-9)


def test_verdict_is_simes_of_the_table() -> None:
    rng = np.random.default_rng(3)
    result = single(rng.standard_t(15, size=800))
    p = np.sort(result.table["pvalue"].to_numpy())
    k = p.size
    assert result.pvalue == pytest.approx(min(1.0, np.min(k * p / np.arange(1, k + 1))))
    assert result.is_normal == (result.pvalue > result.alpha)
    frame = result.to_frame()
    assert frame.loc["Simes combination", "pvalue"] == result.pvalue
    assert frame["reject"].tolist() == (frame["pvalue"] <= 0.05).tolist()


def test_simes_pvalue() -> None:
    assert simes_pvalue([0.3]) == 0.3
    assert simes_pvalue([0.04, 0.04, 0.04]) == pytest.approx(0.04)
    assert simes_pvalue([0.01, 0.5]) == pytest.approx(0.02)
    assert simes_pvalue([0.9, 0.03]) == pytest.approx(0.06)
    assert simes_pvalue([0.6, 0.7, 0.8]) == pytest.approx(0.8)
    with pytest.raises(ValueError, match="pvalues"):
        simes_pvalue([])
    with pytest.raises(ValueError, match="pvalues"):
        simes_pvalue([0.1, 1.5])


@pytest.mark.slow
@pytest.mark.parametrize(("n", "reps"), [(30, 1000), SHARED_1000[:2], (8000, 400)])
def test_gaussian_noise_accepted_at_nominal_rate(
    n: int, reps: int, rate_ci: RateCI, white_noise_reports: WhiteNoiseReports
) -> None:
    if (n, reps) == SHARED_1000[:2]:
        # the normality verdicts of the size test's draw (the same null, drawn once: 2000
        # series where this test drew 1000 of its own); a report's normality is
        # normality() of its series, and affine-invariant
        reports = white_noise_reports(*SHARED_1000)
        assert all(r.normality.n == n for r in reports)
        verdicts = [r.normality.is_normal for r in reports]
    else:
        rng = np.random.default_rng(300 + n)
        verdicts = [single(rng.normal(2.0, 0.1, n)).is_normal for _ in range(reps)]
    assert len(verdicts) == reps
    rejected = sum(not v for v in verdicts)
    lo, hi = rate_ci(rejected, reps)
    # Simes keeps the size at most alpha; "close" means not below alpha / 2.
    assert lo <= 0.05, (rejected, lo, hi)
    assert hi >= 0.025, (rejected, lo, hi)


def test_gaussian_noise_accepted_quick(rate_ci: RateCI) -> None:
    rng = np.random.default_rng(4)
    reps = 300
    rejected = sum(not single(rng.standard_normal(300)).is_normal for _ in range(reps))
    lo, hi = rate_ci(rejected, reps)
    assert lo <= 0.05 and hi >= 0.025, (rejected, lo, hi)


@pytest.mark.parametrize("family", ["uniform", "student_t3"])
def test_non_gaussian_noise_fails_normality(family: str) -> None:
    rng = np.random.default_rng(5)
    reps = 60
    rejected = 0
    for _ in range(reps):
        if family == "uniform":
            x = rng.uniform(-1.0, 1.0, 1000)
        else:
            x = rng.standard_t(3, 1000)
        rejected += not single(x).is_normal
    assert rejected >= reps - 1


def test_mean_and_sigma_estimates() -> None:
    rng = np.random.default_rng(6)
    x = rng.normal(1.5, 0.0963, 400)
    result = single(x, alpha=0.1)
    n = x.size
    s = x.std(ddof=1)
    half = scipy.stats.t.ppf(0.95, n - 1) * s / np.sqrt(n)
    assert result.mean.value == pytest.approx(x.mean())
    assert result.mean.low == pytest.approx(x.mean() - half)
    assert result.mean.high == pytest.approx(x.mean() + half)
    assert result.mean.confidence == pytest.approx(0.9)
    assert result.sigma.value == pytest.approx(s)
    assert result.sigma.low == pytest.approx(
        s * np.sqrt((n - 1) / scipy.stats.chi2.ppf(0.95, n - 1))
    )
    assert result.sigma.high == pytest.approx(
        s * np.sqrt((n - 1) / scipy.stats.chi2.ppf(0.05, n - 1))
    )
    assert result.mean_pvalue == pytest.approx(scipy.stats.ttest_1samp(x, 0.0).pvalue)
    assert "CI" in str(result.mean)


def test_confidence_intervals_cover_at_the_nominal_rate(rate_ci: RateCI) -> None:
    rng = np.random.default_rng(7)
    reps = 400
    cover_mean = cover_sigma = 0
    for _ in range(reps):
        result = single(rng.normal(-3.0, 2.0, 40))
        cover_mean += result.mean.low <= -3.0 <= result.mean.high
        cover_sigma += result.sigma.low <= 2.0 <= result.sigma.high
    for covered in (cover_mean, cover_sigma):
        lo, hi = rate_ci(covered, reps)
        assert lo <= 0.95 <= hi


def test_two_dimensional_input_is_column_wise() -> None:
    rng = np.random.default_rng(8)
    x = np.column_stack([rng.standard_normal(300), rng.uniform(size=300), rng.standard_normal(300)])
    results = normality(x)
    assert isinstance(results, tuple) and len(results) == 3
    for j, r in enumerate(results):
        assert r.pvalue == single(x[:, j]).pvalue
