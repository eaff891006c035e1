"""Shared fixtures of the experiment tests."""

from __future__ import annotations

import os
import shlex
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

ShellLine = Callable[[str], list[str]]
"""The type of the ``shell_line`` fixture."""


@pytest.fixture
def shell_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ShellLine:
    """Split a README shell line into its words after applying its leading ``VAR=value``
    assignments (``.`` is ``tmp_path``), each in front of the variable's current value: the
    suite's ``PYTHONPATH`` holds the checkout (tests/conftest.py), and a test that replaced
    it had its ``nhms`` child import the site-packages copy and compile its kernels again."""

    def split(line: str) -> list[str]:
        words = shlex.split(line)
        while "=" in words[0]:
            name, _, value = words.pop(0).partition("=")
            value = str(tmp_path.resolve()) if value == "." else value
            monkeypatch.setenv(name, os.pathsep.join([value, os.environ.get(name, "")]))
        return words

    return split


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
