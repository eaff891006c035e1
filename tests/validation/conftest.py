"""Shared helpers of the validation tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import scipy.stats

RateCI = Callable[..., tuple[float, float]]


def _clopper_pearson(k: int, n: int, confidence: float = 0.999) -> tuple[float, float]:
    """Clopper-Pearson interval of a binomial proportion k/n."""
    ci = scipy.stats.binomtest(int(k), int(n)).proportion_ci(
        confidence_level=confidence, method="exact"
    )
    return float(ci.low), float(ci.high)


@pytest.fixture(scope="session")
def rate_ci() -> RateCI:
    """``rate_ci(k, n, confidence=0.999)``: the exact binomial interval of a rate k/n."""
    return _clopper_pearson
