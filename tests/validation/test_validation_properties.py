"""Property tests: invariances of the tests and verdicts, agreement with statsmodels."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from statsmodels.stats.diagnostic import acorr_ljungbox

from validation import NormalityResult, WhitenessResult, normality, simes_pvalue, whiteness

ALPHA = 0.05

seeds = st.integers(min_value=0, max_value=2**32 - 1)
lengths = st.integers(min_value=20, max_value=600)
phis = st.floats(min_value=-0.6, max_value=0.6)
scales = st.floats(min_value=1e-4, max_value=1e4).flatmap(lambda a: st.sampled_from([a, -a]))
offsets = st.floats(min_value=-100.0, max_value=100.0)


def _series(seed: int, n: int, phi: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.standard_t(5, n)
    x = np.empty(n)
    x[0] = e[0]
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    return x


def _white(x: np.ndarray) -> WhitenessResult:
    r = whiteness(x)
    assert isinstance(r, WhitenessResult)
    return r


def _normal(x: np.ndarray) -> NormalityResult:
    r = normality(x)
    assert isinstance(r, NormalityResult)
    return r


def _not_borderline(p: float) -> bool:
    return abs(p - ALPHA) > 1e-6


@settings(max_examples=40, deadline=None)
@given(seed=seeds, n=lengths, phi=phis, a=scales, c=offsets)
@example(seed=176336376, n=184, phi=0.0, a=-1.0, c=0.0)  # the 0.8% AD case above
def test_verdicts_invariant_to_scale_and_shift(
    seed: int, n: int, phi: float, a: float, c: float
) -> None:
    x = _series(seed, n, phi)
    # Shift measured in units of the series' own spread so that rounding stays bounded.
    y = a * (x + c * x.std())
    wx, wy = _white(x), _white(y)
    np.testing.assert_allclose(wy.ljung_box.to_numpy(), wx.ljung_box.to_numpy(), rtol=1e-6)
    assert abs(wy.cumulative_periodogram.statistic - wx.cumulative_periodogram.statistic) < 1e-9
    assert abs(wy.pvalue - wx.pvalue) <= 1e-6 * max(wx.pvalue, 1e-300) + 1e-12
    assume(_not_borderline(wx.pvalue))
    assert wy.is_white == wx.is_white
    nx, ny = _normal(x), _normal(y)
    # A sign flip is not exact for statsmodels' Anderson-Darling: it sums ln(1 - Phi(z)), which
    # cancels for the large z of heavy-tailed samples. Seen: 1.416e-10 vs 1.405e-10, and
    # 1.2797e-6 vs 1.2899e-6 (0.8%, t(5) data, n = 184, a = -1). Positive scales are exact to
    # rounding; under a flip the AD p-value is held to 2% (a wrong sign would move it by orders).
    rtol = np.full(len(nx.table), 1e-6)
    if a < 0:
        rtol[list(nx.table.index).index("Anderson-Darling")] = 2e-2
    px, py = nx.table["pvalue"].to_numpy(), ny.table["pvalue"].to_numpy()
    assert np.all(np.abs(py - px) <= 1e-8 + rtol * np.abs(px)), (px, py)
    assume(_not_borderline(nx.pvalue))
    assert ny.is_normal == nx.is_normal
    assert np.isclose(ny.sigma.value, abs(a) * nx.sigma.value, rtol=1e-9)


@settings(max_examples=30, deadline=None)
@given(seed=seeds, n=lengths)
def test_normality_invariant_to_sample_order(seed: int, n: int) -> None:
    x = _series(seed, n, 0.0)
    shuffled = np.random.default_rng(seed + 1).permutation(x)
    a, b = _normal(x), _normal(shuffled)
    np.testing.assert_allclose(a.table["pvalue"], b.table["pvalue"], rtol=1e-9, atol=1e-14)
    assume(_not_borderline(a.pvalue))
    assert a.is_normal == b.is_normal


@settings(max_examples=30, deadline=None)
@given(seed=seeds, n=lengths, phi=phis)
def test_whiteness_invariant_to_time_reversal(seed: int, n: int, phi: float) -> None:
    x = _series(seed, n, phi)
    a, b = _white(x), _white(x[::-1].copy())
    np.testing.assert_allclose(a.acf, b.acf, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        a.cumulative_periodogram.cumulative, b.cumulative_periodogram.cumulative, atol=1e-12
    )


@settings(max_examples=30, deadline=None)
@given(seed=seeds, n=lengths, phi=phis, h=st.integers(min_value=1, max_value=120))
def test_ljung_box_equals_statsmodels(seed: int, n: int, phi: float, h: int) -> None:
    assume(h <= n // 5)
    x = _series(seed, n, phi)
    ours = whiteness(x, lags=h)
    assert isinstance(ours, WhitenessResult)
    theirs = acorr_ljungbox(x, lags=h)
    np.testing.assert_allclose(ours.ljung_box["lb_stat"], theirs["lb_stat"], rtol=1e-8)
    np.testing.assert_allclose(
        ours.ljung_box["lb_pvalue"], theirs["lb_pvalue"], rtol=1e-6, atol=1e-300
    )


@settings(max_examples=20, deadline=None)
@given(seed=seeds, n=lengths, k=st.integers(min_value=1, max_value=4))
def test_two_dimensional_equals_columns(seed: int, n: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, k))
    assume(n >= k)
    cols_w = whiteness(x)
    cols_n = normality(x)
    assert isinstance(cols_w, tuple) and isinstance(cols_n, tuple)
    for j in range(k):
        assert cols_w[j].pvalue == _white(x[:, j]).pvalue
        assert cols_n[j].pvalue == _normal(x[:, j]).pvalue


@given(st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=1, max_size=8), seeds)
def test_simes_bounds_and_symmetry(p: list[float], seed: int) -> None:
    combined = simes_pvalue(p)
    k = len(p)
    assert 0.0 <= combined <= 1.0
    assert min(p) <= combined + 1e-15
    assert combined <= min(1.0, k * min(p)) + 1e-15
    assert combined <= max(p) + 1e-15
    shuffled = list(np.random.default_rng(seed).permutation(p))
    assert simes_pvalue(shuffled) == combined
