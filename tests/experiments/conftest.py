"""Shared fixtures of the experiment tests."""

from __future__ import annotations

from typing import Any

import pytest


@pytest.fixture(scope="session")
def default_runs() -> list[Any]:
    """The default ``nhms reproduce``'s six headline rigs, simulated once per session."""
    from nhms_env.experiments import _shipped_calibrations as shipped

    return shipped.default_runs()


@pytest.fixture(scope="session")
def default_calibrations(default_runs: list[Any]) -> dict[str, Any]:
    """The six rigs' calibrations (cache key -> calibration), simulated once per session
    (7.8e6 samples through the windowed GLRT).

    test_reproduce_cache checks them bit for bit against the shipped file;
    test_reproduce's calibrated-rig checks read rigs 0 and 1 of them instead of simulating
    two of the same calibrations again. Both modules set ``XDIST_GROUP = "default reproduce
    calibrations"``, so that under xdist one worker simulates them, once (tests/conftest.py).
    """
    from nhms_env.experiments import _shipped_calibrations as shipped

    return shipped.compute(default_runs)
