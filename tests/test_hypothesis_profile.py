"""The test command is deterministic by default; exploring new hypothesis examples is opt-in."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

HERE = Path(__file__).resolve()


def test_active_profile() -> None:
    """Derandomised unless the explore profile was asked for (printed for the test below)."""
    explore = os.environ.get("HYPOTHESIS_PROFILE") == "explore" or any(
        a.endswith("explore") for a in sys.argv if "hypothesis-profile" in a
    )
    current = settings.default
    assert current is not None
    print(f"derandomize={current.derandomize}")
    assert current.derandomize is not explore


@pytest.mark.parametrize(
    ("env", "args", "expected"),
    [
        ({}, [], "derandomize=True"),
        ({"HYPOTHESIS_PROFILE": "explore"}, [], "derandomize=False"),
        ({}, ["--hypothesis-profile=explore"], "derandomize=False"),
    ],
    ids=["default", "env-explore", "option-explore"],
)
def test_profile_without_ci(env: dict[str, str], args: list[str], expected: str) -> None:
    base = {k: v for k, v in os.environ.items() if k not in ("CI", "HYPOTHESIS_PROFILE")}
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", *args,
         f"{HERE}::test_active_profile"],
        capture_output=True, text=True, env={**base, **env}, cwd=HERE.parent.parent, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    assert expected in out.stdout, out.stdout
