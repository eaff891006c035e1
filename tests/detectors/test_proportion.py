"""detectors.clopper_pearson: scipy's exact interval, the binomial tails it inverts, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from detectors import clopper_pearson

_ALTERNATIVE = {"two-sided": "two-sided", "upper": "less", "lower": "greater"}


@st.composite
def _cases(draw: st.DrawFn) -> tuple[int, int, float, str]:
    n = draw(st.integers(1, 5000))
    k = draw(st.integers(0, n))
    c = draw(st.floats(0.5, 0.9999))
    side = draw(st.sampled_from(tuple(_ALTERNATIVE)))
    return k, n, c, side


@settings(max_examples=200, deadline=None)
@given(_cases())
def test_equals_scipy_exact_interval(case: tuple[int, int, float, str]) -> None:
    k, n, c, side = case
    ref = stats.binomtest(k, n, alternative=_ALTERNATIVE[side]).proportion_ci(c, method="exact")
    lo, hi = clopper_pearson(k, n, c, side=side)  # type: ignore[arg-type]
    # scipy finds the bounds by brentq (absolute tolerance 2e-12); ours are beta quantiles
    assert lo == pytest.approx(ref.low, rel=1e-8, abs=1e-11)
    assert hi == pytest.approx(ref.high, rel=1e-8, abs=1e-11)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


@settings(max_examples=100, deadline=None)
@given(_cases())
def test_bounds_invert_the_binomial_tails(case: tuple[int, int, float, str]) -> None:
    """At the upper bound P(X <= k) equals the tail, at the lower bound P(X >= k) does."""
    k, n, c, side = case
    tail = 0.5 * (1 - c) if side == "two-sided" else 1 - c
    lo, hi = clopper_pearson(k, n, c, side=side)  # type: ignore[arg-type]
    if side != "lower" and k < n:
        assert stats.binom.cdf(k, n, hi) == pytest.approx(tail, rel=1e-6)
    if side != "upper" and k > 0:
        assert stats.binom.sf(k - 1, n, lo) == pytest.approx(tail, rel=1e-6)


@pytest.mark.parametrize("n", [1, 2, 10, 1000])
def test_edges(n: int) -> None:
    alpha = 0.05
    lo, hi = clopper_pearson(0, n)
    assert lo == 0.0
    assert hi == pytest.approx(1 - (alpha / 2) ** (1 / n), rel=1e-12)  # (1 - p)^n = alpha / 2
    lo, hi = clopper_pearson(n, n)
    assert hi == 1.0
    assert lo == pytest.approx((alpha / 2) ** (1 / n), rel=1e-12)  # p^n = alpha / 2
    assert clopper_pearson(0, n, side="upper")[1] == pytest.approx(1 - alpha ** (1 / n))
    assert clopper_pearson(n, n, side="upper") == (0.0, 1.0)
    assert clopper_pearson(0, n, side="lower") == (0.0, 1.0)


def test_numpy_integers_and_one_sided_shapes() -> None:
    assert clopper_pearson(np.int64(3), np.int32(10)) == clopper_pearson(3, 10)  # type: ignore[arg-type]
    lo, hi = clopper_pearson(3, 10, 0.9, side="upper")
    assert lo == 0.0 and hi == clopper_pearson(3, 10, 0.8)[1]  # one 10 % tail either way
    lo, hi = clopper_pearson(3, 10, 0.9, side="lower")
    assert hi == 1.0 and lo == clopper_pearson(3, 10, 0.8)[0]


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((1, 0), {}, "n must be an integer >= 1"),
        ((-1, 5), {}, "k must be an integer >= 0"),
        ((6, 5), {}, r"k must be an integer in \[0, n\] = \[0, 5\]"),
        ((1.0, 5), {}, "k must be an integer"),
        ((1, 5.0), {}, "n must be an integer"),
        ((True, 5), {}, "k must be an integer"),
        ((1, 5, 0.0), {}, r"confidence must be a number in \(0, 1\)"),
        ((1, 5, 1.0), {}, r"confidence must be a number in \(0, 1\)"),
        ((1, 5, float("nan")), {}, r"confidence must be a number in \(0, 1\)"),
        ((1, 5, "0.9"), {}, r"confidence must be a number in \(0, 1\)"),
        ((1, 5), {"side": "less"}, "side must be one of 'two-sided', 'upper', 'lower'"),
    ],
)
def test_bad_input_is_named(args: tuple, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        clopper_pearson(*args, **kwargs)
