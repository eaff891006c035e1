"""Bad input: every error is a ValueError that says what was wrong and what is allowed."""

from __future__ import annotations

import numpy as np
import pytest

from validation import WhitenessResult, normality, validate_residual, whiteness


@pytest.fixture
def x() -> np.ndarray:
    return np.random.default_rng(0).standard_normal(500)


@pytest.mark.parametrize("func", [whiteness, normality, validate_residual])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples_raise_by_default(func: object, bad: float, x: np.ndarray) -> None:
    x = x.copy()
    x[37] = bad
    x[90] = bad
    with pytest.raises(ValueError, match=r"2 non-finite sample.*index 37.*nan_policy='omit'"):
        func(x)  # type: ignore[operator]


def test_nan_policy_omit_drops_them(x: np.ndarray) -> None:
    dirty = x.copy()
    dirty[[3, 200, 201]] = [np.nan, np.inf, np.nan]
    report = validate_residual(dirty, nan_policy="omit")
    clean = validate_residual(np.delete(x, [3, 200, 201]))
    assert report.n_omitted == 3 and report.n == 497  # type: ignore[union-attr]
    assert report.whiteness.pvalue == clean.whiteness.pvalue  # type: ignore[union-attr]
    assert report.normality.pvalue == clean.normality.pvalue  # type: ignore[union-attr]


def test_unknown_nan_policy(x: np.ndarray) -> None:
    with pytest.raises(ValueError, match="nan_policy must be 'raise' or 'omit', got 'drop'"):
        validate_residual(x, nan_policy="drop")


@pytest.mark.parametrize("func", [whiteness, normality, validate_residual])
def test_too_short(func: object) -> None:
    with pytest.raises(ValueError, match=r"19 finite sample.*at least 20"):
        func(np.arange(19.0))  # type: ignore[operator]


def test_too_short_after_omitting() -> None:
    x = np.random.default_rng(1).standard_normal(25)
    x[:10] = np.nan
    with pytest.raises(ValueError, match="15 finite sample"):
        validate_residual(x, nan_policy="omit")


def test_too_short_for_the_requested_lags(x: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"500 samples, too short for lags=101.*n // 5 = 100"):
        whiteness(x, lags=101)
    with pytest.raises(ValueError, match="too short"):
        whiteness(x, lags=[5, 150])
    whiteness(x, lags=100)


@pytest.mark.parametrize("lags", [0, -3, [0, 4], [], 2.5, "10", True])
def test_invalid_lags(lags: object, x: np.ndarray) -> None:
    with pytest.raises(ValueError, match="lags"):
        whiteness(x, lags=lags)  # type: ignore[arg-type]


@pytest.mark.parametrize("func", [whiteness, normality, validate_residual])
def test_constant_series(func: object) -> None:
    with pytest.raises(ValueError, match=r"constant \(every sample equals 2.5\)"):
        func(np.full(100, 2.5))  # type: ignore[operator]


def test_constant_column_of_2d_is_named(x: np.ndarray) -> None:
    data = np.column_stack([x, np.zeros_like(x)])
    with pytest.raises(ValueError, match=r"x\[:, 1\] is constant"):
        validate_residual(data)


@pytest.mark.parametrize("func", [whiteness, normality, validate_residual])
def test_transposed_2d(func: object, x: np.ndarray) -> None:
    data = np.vstack([x, x[::-1]])
    with pytest.raises(ValueError, match=r"\(samples, residuals\).*shape \(2, 500\).*pass x.T"):
        func(data)  # type: ignore[operator]


def test_wrong_dimensions() -> None:
    with pytest.raises(ValueError, match=r"1-D .* or 2-D .* got 3-D"):
        validate_residual(np.zeros((30, 2, 2)))
    with pytest.raises(ValueError, match="got 0-D"):
        validate_residual(1.0)


def test_non_numeric() -> None:
    with pytest.raises(ValueError, match=r"must hold real numbers.*text"):
        validate_residual(["a"] * 30)


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1, np.nan, "x"])
def test_invalid_alpha(alpha: object, x: np.ndarray) -> None:
    with pytest.raises(ValueError, match="alpha must be a significance level"):
        validate_residual(x, alpha=alpha)  # type: ignore[arg-type]


@pytest.mark.parametrize("fs", [0.0, -1000.0, np.inf, np.nan, "fast"])
def test_invalid_fs(fs: object, x: np.ndarray) -> None:
    with pytest.raises(ValueError, match="fs must be a positive finite sampling frequency in Hz"):
        whiteness(x, fs=fs)  # type: ignore[arg-type]


@pytest.mark.parametrize("func", [validate_residual, whiteness])
def test_fs_whose_time_axis_overflows_is_refused(func: object, x: np.ndarray) -> None:
    # 500 samples at 1e-308 Hz last n / fs = inf s
    with pytest.raises(ValueError, match=r"fs must give the 500-sample record a finite duration"):
        func(x, fs=1e-308)  # type: ignore[operator]


def test_extreme_fs_scales_only_the_frequency_axis(x: np.ndarray) -> None:
    # scipy's density scaling overflowed at fs = 1e308 and gave a PSD of zeros
    one = whiteness(x, fs=1.0)
    assert isinstance(one, WhitenessResult)
    ref = one.psd
    for fs in (1e308, 1e-300):
        res = whiteness(x, fs=fs)
        assert isinstance(res, WhitenessResult)
        psd = res.psd
        np.testing.assert_allclose(psd.relative_power, ref.relative_power, rtol=1e-12)
        np.testing.assert_allclose(psd.frequencies, ref.frequencies * fs, rtol=1e-12)
        np.testing.assert_allclose(psd.power, ref.power / fs, rtol=1e-12)
        assert psd.flatness == pytest.approx(ref.flatness, rel=1e-12)
        assert np.isfinite(psd.relative_power).all()
