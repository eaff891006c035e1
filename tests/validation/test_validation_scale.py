"""Scale and location: the verdicts and p-values of a*x + b equal those of x from 1e-300 to 1e300.

Every test of the package is location- and scale-invariant, so the input is standardised
before any test runs; the reported mean, sigma and PSD stay in the input's units.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from validation import (
    ResidualReport,
    cumulative_periodogram_test,
    normality,
    validate_residual,
    whiteness,
)

ALPHA = 0.05


def report_of(x: object, **kwargs: object) -> ResidualReport:
    report = validate_residual(x, **kwargs)  # type: ignore[arg-type]
    assert isinstance(report, ResidualReport)
    return report


def _pvalues(r: ResidualReport) -> np.ndarray:
    return np.concatenate(
        [
            r.whiteness.ljung_box["lb_pvalue"].to_numpy(),
            [r.whiteness.cumulative_periodogram.pvalue, r.whiteness.pvalue],
            r.normality.table["pvalue"].to_numpy(),
            [r.normality.pvalue, r.pvalue],
        ]
    )


def _assert_same_tests(a: ResidualReport, b: ResidualReport, rtol: float = 1e-7) -> None:
    pa, pb = _pvalues(a), _pvalues(b)
    assert np.all(np.abs(pa - pb) <= rtol * np.abs(pa) + 1e-12), (pa, pb)
    np.testing.assert_allclose(a.whiteness.acf, b.whiteness.acf, rtol=1e-9, atol=1e-12)
    assert a.whiteness.psd.flatness == pytest.approx(b.whiteness.psd.flatness, rel=1e-9)
    assert (a.is_white, a.is_normal, a.is_white_gaussian) == (
        b.is_white,
        b.is_normal,
        b.is_white_gaussian,
    )


@pytest.mark.parametrize("scale", [1e300, -1e300, 1e-300, -1e-300, 2.0**-1000, 1e250, 1e-250])
def test_extreme_scales_give_the_same_report(scale: float) -> None:
    # Before standardising first: 1e300 * x gave "pvalues must be finite" (the ACF overflowed)
    # and 1e-300 * x "no power outside 0 Hz" (the periodogram underflowed).
    x = np.random.default_rng(0).standard_normal(1000)
    base = report_of(x, fs=1000.0)
    scaled = report_of(scale * x, fs=1000.0)
    _assert_same_tests(base, scaled)
    # Quantities with units are in the input's units, without overflow or underflow.
    assert scaled.sigma.value == pytest.approx(abs(scale) * base.sigma.value, rel=1e-12)
    assert scaled.sigma.low == pytest.approx(abs(scale) * base.sigma.low, rel=1e-12)
    assert scaled.mean.value == pytest.approx(scale * base.mean.value, rel=1e-9)
    assert scaled.whiteness.psd.dc_level == pytest.approx(scale * base.mean.value, rel=1e-9)


def test_offset_far_above_the_spread() -> None:
    x = np.random.default_rng(1).standard_normal(2000)
    base = report_of(x)
    shifted = report_of(1e-200 * (x + 1e4))
    # A shift of 1e4 spreads loses about four digits to cancellation, no more.
    _assert_same_tests(base, shifted, rtol=1e-3)


def test_plot_renders_at_extreme_scales() -> None:
    import io

    x = np.random.default_rng(2).standard_normal(500)
    for scale in (1e300, 1e-300):
        fig = report_of(scale * x).plot()
        fig.savefig(io.BytesIO(), format="png", dpi=30)


seeds = st.integers(min_value=0, max_value=2**32 - 1)
exponents = st.floats(min_value=-300.0, max_value=300.0)
signs = st.sampled_from([1.0, -1.0])
offsets = st.floats(min_value=-100.0, max_value=100.0)


@settings(max_examples=40, deadline=None)
@given(
    seed=seeds,
    n=st.integers(min_value=20, max_value=400),
    phi=st.floats(min_value=-0.5, max_value=0.5),
    e=exponents,
    sign=signs,
    c=offsets,
)
def test_invariant_under_affine_maps_over_600_decades(
    seed: int, n: int, phi: float, e: float, sign: float, c: float
) -> None:
    rng = np.random.default_rng(seed)
    eps = rng.standard_t(6, n)
    x = np.empty(n)
    x[0] = eps[0]
    for k in range(1, n):
        x[k] = phi * x[k - 1] + eps[k]
    a = sign * 10.0**e
    # The offset is measured in the series' own spread: an offset of 1e200 spreads would leave
    # no significant digit of x in a*x + b, whatever the implementation.
    y = a * (x + c * x.std())
    rx, ry = report_of(x), report_of(y)
    px, py = _pvalues(rx), _pvalues(ry)
    # Anderson-Darling under a sign flip sums ln(1 - Phi(z)) in statsmodels, which cancels in
    # heavy tails (seen: 0.8 % apart at p ~ 1e-6); elsewhere the agreement is to rounding.
    rtol = np.full(px.size, 1e-6)
    if sign < 0:
        rtol[:] = 2e-2
    assert np.all(np.abs(px - py) <= rtol * np.abs(px) + 1e-10), (px, py)
    for p in (rx.whiteness.pvalue, rx.normality.pvalue, rx.pvalue, rx.pvalue * 2):
        assume(abs(p - ALPHA) > 1e-3 * ALPHA)
    assert (rx.is_white, rx.is_normal, rx.is_white_gaussian) == (
        ry.is_white,
        ry.is_normal,
        ry.is_white_gaussian,
    )
    assert ry.sigma.value == pytest.approx(abs(a) * rx.sigma.value, rel=1e-9)


@pytest.mark.parametrize("func", [whiteness, normality, validate_residual])
def test_complex_input_is_refused(func: object) -> None:
    x = np.random.default_rng(3).standard_normal(100)
    # Before: a ComplexWarning and the imaginary part silently dropped.
    with pytest.raises(ValueError, match=r"x must hold real numbers.*complex.*x\.real"):
        func(x + 1j * x)  # type: ignore[operator]
    with pytest.raises(ValueError, match=r"complex"):
        func((x + 0j).tolist())  # type: ignore[operator]


def test_complex_input_to_the_periodogram_test_is_refused() -> None:
    x = np.random.default_rng(3).standard_normal(100)
    with pytest.raises(ValueError, match=r"x must hold real numbers.*complex"):
        cumulative_periodogram_test(x.astype(complex))


@pytest.mark.parametrize(
    "text",
    [
        lambda x: [str(v) for v in x],
        lambda x: x.astype(str),
        lambda x: pd.Series([str(v) for v in x], dtype=object),
        lambda x: [*x[:50].tolist(), "1.5", *x[51:].tolist()],
    ],
)
def test_text_input_is_refused(text: object) -> None:
    x = np.random.default_rng(4).standard_normal(100)
    # Before: the strings were converted to numbers without a word.
    with pytest.raises(ValueError, match=r"x must hold real numbers.*text"):
        validate_residual(text(x))  # type: ignore[operator]


def test_booleans_and_datetimes_are_refused() -> None:
    x = np.random.default_rng(5).standard_normal(100)
    with pytest.raises(ValueError, match=r"x must hold real numbers.*boolean"):
        validate_residual(x > 0)
    stamps = np.datetime64("2024-01-01") + np.arange(100).astype("timedelta64[s]")
    with pytest.raises(ValueError, match=r"x must hold real numbers.*datetime"):
        validate_residual(stamps)


def test_object_arrays_of_numbers_and_nullable_floats_are_accepted() -> None:
    x = np.random.default_rng(6).standard_normal(100)
    base = report_of(x)
    assert report_of(np.array(x.tolist(), dtype=object)).whiteness.pvalue == base.whiteness.pvalue
    nullable = pd.Series(x, dtype="Float64").mask(np.arange(x.size) == 10)  # NA at row 10
    omitted = report_of(nullable, nan_policy="omit")
    assert omitted.n == 99 and omitted.n_omitted == 1
    with pytest.raises(ValueError, match=r"1 non-finite sample.*index 10"):
        validate_residual(nullable)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"alpha": "0.05"}, "alpha"), ({"fs": "1000"}, "fs"), ({"fs": True}, "fs")],
)
def test_text_and_booleans_for_numeric_arguments(kwargs: dict[str, object], name: str) -> None:
    x = np.random.default_rng(7).standard_normal(100)
    with pytest.raises(ValueError, match=rf"{name} must be"):
        validate_residual(x, **kwargs)  # type: ignore[arg-type]
