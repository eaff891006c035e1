"""The built-in fault kinds simulate bit for bit as before faults became declarations."""

from __future__ import annotations

import numpy as np
import pytest

from ._fault_cases import FIXTURE, compute


@pytest.fixture(scope="module")
def now() -> dict[str, np.ndarray]:
    return compute()


def test_fixture_covers_every_loop(now: dict[str, np.ndarray]) -> None:
    with np.load(FIXTURE) as saved:
        assert sorted(saved.files) == sorted(now)
        prefixes = {k.split("/")[0] for k in saved.files}
    assert prefixes == {"simulate", "batch", "stepper", "env"}


def test_builtin_trajectories_unchanged(now: dict[str, np.ndarray]) -> None:
    with np.load(FIXTURE) as saved:
        for key in saved.files:
            np.testing.assert_array_equal(now[key], saved[key], err_msg=key, strict=True)
