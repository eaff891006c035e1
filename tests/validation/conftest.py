"""Shared helpers of the validation tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from detectors import clopper_pearson
from validation import ResidualReport, validate_residual

RateCI = Callable[..., tuple[float, float]]
WhiteNoiseReports = Callable[[int, int, int], list[ResidualReport]]


def _clopper_pearson(k: int, n: int, confidence: float = 0.999) -> tuple[float, float]:
    """Clopper-Pearson interval of a binomial proportion k/n."""
    return clopper_pearson(int(k), int(n), confidence)


@pytest.fixture(scope="session")
def rate_ci() -> RateCI:
    """``rate_ci(k, n, confidence=0.999)``: the exact binomial interval of a rate k/n."""
    return _clopper_pearson


def white_noise_draw(n: int, reps: int, seed: int) -> list[ResidualReport]:
    """``validate_residual`` of ``reps`` seeded Gaussian white-noise series of ``n`` samples
    (mean 3, sd 0.1: the verdicts and p-values are those of standard normal noise, since they
    are invariant under ``a * x + b``; validate_residual's docstring)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(reps):
        r = validate_residual(rng.normal(3.0, 0.1, n), 1000.0)
        assert isinstance(r, ResidualReport)
        out.append(r)
    return out


@pytest.fixture(scope="session")
def draw_white_noise() -> WhiteNoiseReports:
    """:func:`white_noise_draw` itself, for a draw no other test reads (not kept)."""
    return white_noise_draw


@pytest.fixture(scope="session")
def white_noise_reports() -> WhiteNoiseReports:
    """:func:`white_noise_draw`, each ``(n, reps, seed)`` drawn once per session: the size of
    every verdict (test_validation_size) and the whiteness verdict's rate
    (test_validation_whiteness) are checked on the same draw of the same null. The modules
    that read it set ``XDIST_GROUP = "white-noise reports"``, so that under xdist one worker
    runs them all and draws each null once (tests/conftest.py)."""
    cache: dict[tuple[int, int, int], list[ResidualReport]] = {}

    def get(n: int, reps: int, seed: int) -> list[ResidualReport]:
        if (n, reps, seed) not in cache:
            cache[(n, reps, seed)] = white_noise_draw(n, reps, seed)
        return cache[(n, reps, seed)]

    return get
