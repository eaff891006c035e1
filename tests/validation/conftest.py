"""Shared helpers of the validation tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from detectors import clopper_pearson

RateCI = Callable[..., tuple[float, float]]


def _clopper_pearson(k: int, n: int, confidence: float = 0.999) -> tuple[float, float]:
    """Clopper-Pearson interval of a binomial proportion k/n."""
    return clopper_pearson(int(k), int(n), confidence)


@pytest.fixture(scope="session")
def rate_ci() -> RateCI:
    """``rate_ci(k, n, confidence=0.999)``: the exact binomial interval of a rate k/n."""
    return _clopper_pearson
