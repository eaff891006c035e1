"""Whiteness: Ljung-Box against statsmodels, ACF bands, Welch PSD, cumulative periodogram."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import scipy.signal
import scipy.stats
from statsmodels.stats.diagnostic import acorr_ljungbox
from statsmodels.tsa.stattools import acf as sm_acf

import validation
from validation import ResidualReport, WhitenessResult, cumulative_periodogram_test, whiteness

RateCI = Callable[..., tuple[float, float]]
WhiteNoiseReports = Callable[[int, int, int], list[ResidualReport]]
#: one xdist unit with test_validation_size, whose white-noise draws the rate check reads
XDIST_GROUP = "white-noise reports"


def ar1(phi: float, n: int, rng: np.random.Generator) -> np.ndarray:
    e = rng.standard_normal(n + 200)
    return scipy.signal.lfilter([1.0], [1.0, -phi], e)[200:]


def single(x: np.ndarray, **kwargs: object) -> WhitenessResult:
    result = whiteness(x, **kwargs)  # type: ignore[arg-type]
    assert isinstance(result, WhitenessResult)
    return result


@pytest.mark.parametrize(
    ("n", "lags"),
    [(20, None), (100, None), (1000, None), (5000, 40), (5000, [1, 5, 12, 30]), (300, 60)],
)
@pytest.mark.parametrize("phi", [0.0, 0.3])
def test_ljung_box_equals_statsmodels(n: int, lags: object, phi: float) -> None:
    rng = np.random.default_rng(n + int(10 * phi))
    x = ar1(phi, n, rng) + 3.0
    ours = single(x, lags=lags).ljung_box
    expected_lags = lags if lags is not None else max(1, min(round(np.log(n)), 20, n // 5))
    theirs = acorr_ljungbox(x, lags=expected_lags)
    assert list(ours.columns) == ["lb_stat", "lb_pvalue"]
    assert ours.index.tolist() == theirs.index.tolist()
    np.testing.assert_allclose(ours["lb_stat"], theirs["lb_stat"], rtol=1e-9)
    np.testing.assert_allclose(ours["lb_pvalue"], theirs["lb_pvalue"], rtol=1e-7, atol=1e-300)


@pytest.mark.parametrize(("n", "h"), [(20, 3), (100, 5), (1000, 7), (10**6, 14)])
def test_default_lag_is_log_n(n: int, h: int) -> None:
    rng = np.random.default_rng(1)
    result = single(rng.standard_normal(n))
    assert result.ljung_box.index.tolist() == list(range(1, h + 1))
    assert result.ljung_box_lag == h


def test_acf_and_white_noise_bands() -> None:
    rng = np.random.default_rng(2)
    n = 2000
    x = ar1(0.5, n, rng)
    result = single(x, alpha=0.01)
    np.testing.assert_allclose(result.acf, sm_acf(x, nlags=result.acf.size - 1, fft=False))
    band = scipy.stats.norm.ppf(0.995) / np.sqrt(n)
    assert result.band == pytest.approx(band)
    # Constant bands: the white-noise hypothesis, not Bartlett's widening MA bands.
    assert result.confint.shape == (result.acf.size, 2)
    np.testing.assert_allclose(result.confint[:, 0], -band)
    np.testing.assert_allclose(result.confint[:, 1], band)
    outside = np.mean(np.abs(result.acf[1:]) > band)
    assert result.acf_fraction_outside == pytest.approx(outside)
    assert result.acf[0] == pytest.approx(1.0)
    assert result.acf[1] == pytest.approx(0.5, abs=0.06)


def test_acf_fraction_outside_is_about_alpha_for_white_noise(rate_ci: RateCI) -> None:
    rng = np.random.default_rng(3)
    counts = []
    for _ in range(40):
        result = single(rng.standard_normal(5000))
        counts.append(round(result.acf_fraction_outside * (result.acf.size - 1)))
    lo, hi = rate_ci(int(sum(counts)), 40 * 100)
    assert lo <= 0.05 <= hi


def test_psd_units_frequencies_and_parseval() -> None:
    rng = np.random.default_rng(4)
    fs = 1000.0
    sigma = 0.0963
    x = sigma * rng.standard_normal(100_000)
    psd = single(x, fs=fs).psd
    assert psd.frequencies[0] == 0.0
    assert psd.frequencies[-1] == pytest.approx(fs / 2)
    assert np.diff(psd.frequencies) == pytest.approx(fs / psd.nperseg)
    # One-sided density in units^2/Hz: its integral over 0..fs/2 is the variance.
    area = np.trapezoid(psd.power, psd.frequencies)
    assert area == pytest.approx(sigma**2, rel=0.03)
    assert psd.white_level == pytest.approx(2 * np.var(x) / fs)
    assert np.median(psd.power) == pytest.approx(psd.white_level, rel=0.05)
    assert psd.flatness > 0.97


def test_psd_dc_level_is_reported_not_hidden_in_segments() -> None:
    rng = np.random.default_rng(5)
    fs = 1000.0
    n = 50_000
    noise = rng.standard_normal(n)
    shifted = single(noise + 7.5, fs=fs).psd
    plain = single(noise, fs=fs).psd
    assert shifted.dc_level == pytest.approx(7.5 + noise.mean())
    np.testing.assert_allclose(shifted.power, plain.power, rtol=1e-8, atol=1e-14)
    # Wander slower than fs / nperseg: per-segment detrending (scipy's default) removes most
    # of it, our global demeaning keeps it visible in the lowest bins.
    t = np.arange(n) / fs
    slow = noise + 3.0 * np.sin(2 * np.pi * 0.5 * t)
    ours = single(slow, fs=fs).psd
    _, scipy_default = scipy.signal.welch(slow, fs=fs, nperseg=ours.nperseg)
    assert ours.power[0] > 10 * scipy_default[0]
    assert ours.power[0] > 100 * plain.white_level
    assert ours.flatness < plain.flatness


def test_flatness_drops_for_coloured_noise() -> None:
    rng = np.random.default_rng(6)
    white = single(rng.standard_normal(20_000)).psd.flatness
    coloured = single(ar1(0.8, 20_000, rng)).psd.flatness
    assert white > 0.95
    assert coloured < 0.7


def test_cumulative_periodogram_statistic_from_its_definition() -> None:
    rng = np.random.default_rng(7)
    for n in (20, 21, 64, 1001):
        x = ar1(0.2, n, rng)
        result = cumulative_periodogram_test(x, fs=50.0)
        m = (n - 1) // 2
        spec = np.abs(np.fft.fft(x)) ** 2
        c = np.cumsum(spec[1 : m + 1]) / spec[1 : m + 1].sum()
        pts = c[:-1]
        j = np.arange(1, m)
        d = max(np.max(j / (m - 1) - pts), np.max(pts - (j - 1) / (m - 1)))
        assert result.n_frequencies == m
        assert result.statistic == pytest.approx(d, rel=1e-12)
        np.testing.assert_allclose(result.cumulative, c, rtol=1e-12)
        np.testing.assert_allclose(result.frequencies, np.arange(1, m + 1) * 50.0 / n)
        assert result.critical_value == pytest.approx(scipy.stats.kstwo.ppf(0.95, m - 1))
        assert result.to_frame().index.name == "frequency_hz"


@pytest.mark.slow
@pytest.mark.parametrize("n", [256, 257, 2000])
def test_cumulative_periodogram_has_the_right_size(n: int, rate_ci: RateCI) -> None:
    rng = np.random.default_rng(100 + n)
    reps = 2000
    p = np.array([cumulative_periodogram_test(rng.standard_normal(n)).pvalue for _ in range(reps)])
    for alpha in (0.01, 0.05, 0.10):
        lo, hi = rate_ci(int(np.sum(p <= alpha)), reps)
        assert lo <= alpha <= hi, (alpha, lo, hi)
    # The whole null distribution of the p-value is uniform, not just its tail.
    assert scipy.stats.kstest(p, "uniform").pvalue > 0.001


def test_cumulative_periodogram_detects_a_weak_sinusoid() -> None:
    rng = np.random.default_rng(8)
    n = 4000
    t = np.arange(n)
    detected = 0
    for _ in range(50):
        x = rng.standard_normal(n) + 0.4 * np.sin(2 * np.pi * 0.05 * t)
        detected += cumulative_periodogram_test(x).pvalue <= 0.05
    assert detected >= 48


@pytest.mark.slow
@pytest.mark.parametrize(("n", "reps", "seed"), [(50, 3000, 9), (1000, 2000, 1010)])
def test_white_noise_accepted_at_nominal_rate(
    n: int, reps: int, seed: int, rate_ci: RateCI, white_noise_reports: WhiteNoiseReports
) -> None:
    # The whiteness verdicts of test_validation_size's white-noise draws at these N (the same
    # null, drawn once: 3000 and 2000 series where this test drew 1500 of its own); whiteness
    # is affine-invariant, so N(3, 0.1) series are standard normal noise to it.
    reports = white_noise_reports(n, reps, seed)
    assert len(reports) == reps and all(r.whiteness.n == n for r in reports)
    rejected = sum(not r.whiteness.is_white for r in reports)
    lo, hi = rate_ci(rejected, reps)
    # Simes keeps the size at most alpha; "close" means not below alpha / 2.
    assert lo <= 0.05, (rejected, lo, hi)
    assert hi >= 0.025, (rejected, lo, hi)


def test_white_noise_accepted_at_nominal_rate_quick(rate_ci: RateCI) -> None:
    rng = np.random.default_rng(9)
    reps = 400
    rejected = sum(not single(rng.standard_normal(200)).is_white for _ in range(reps))
    lo, hi = rate_ci(rejected, reps)
    assert lo <= 0.05 and hi >= 0.025, (rejected, lo, hi)


def test_ar1_phi_02_n5000_rejected_nearly_always() -> None:
    rng = np.random.default_rng(10)
    reps = 100
    results = [single(ar1(0.2, 5000, rng)) for _ in range(reps)]
    assert sum(not r.is_white for r in results) >= 99
    assert sum(r.ljung_box_pvalue <= 0.05 for r in results) >= 99
    assert sum(r.cumulative_periodogram.pvalue <= 0.05 for r in results) >= 95
    assert all(r.acf[1] > 0.1 for r in results)


def test_combination_is_simes_of_ljung_box_and_periodogram() -> None:
    rng = np.random.default_rng(11)
    result = single(ar1(0.03, 3000, rng))
    p1, p2 = sorted([result.ljung_box_pvalue, result.cumulative_periodogram.pvalue])
    assert result.pvalue == pytest.approx(min(1.0, 2 * p1, p2))
    assert result.is_white == (result.pvalue > 0.05)
    frame = result.to_frame()
    assert list(frame.columns) == ["statistic", "pvalue", "reject"]
    assert frame["pvalue"].iloc[-1] == result.pvalue


def test_two_dimensional_input_is_column_wise() -> None:
    rng = np.random.default_rng(12)
    x = np.column_stack([rng.standard_normal(500), ar1(0.5, 500, rng)])
    both = whiteness(x, fs=10.0)
    assert isinstance(both, tuple) and len(both) == 2
    for j in range(2):
        alone = single(x[:, j], fs=10.0)
        assert both[j].pvalue == alone.pvalue
        np.testing.assert_array_equal(both[j].acf, alone.acf)
    assert both[0].is_white and not both[1].is_white


def test_public_api() -> None:
    for name in validation.__all__:
        assert hasattr(validation, name)
    assert {"whiteness", "normality", "validate_residual", "validate_file"} <= set(
        validation.__all__
    )
