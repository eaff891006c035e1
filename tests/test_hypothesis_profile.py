"""The test command is deterministic by default; exploring new hypothesis examples is opt-in."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

HERE = Path(__file__).resolve()


def test_active_profile(pytestconfig: pytest.Config) -> None:
    """Derandomised unless the explore profile was asked for (printed for the test below).

    The option is read from pytest's config, not from ``sys.argv``: an xdist worker's
    command line is not the user's.
    """
    explore = (
        os.environ.get("HYPOTHESIS_PROFILE") == "explore"
        or pytestconfig.getoption("--hypothesis-profile", None) == "explore"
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
        # pytest-xdist (the README's test command): every worker loads the derandomised
        # profile; the test itself fails in a worker that does not (its output is not shown).
        ({}, ["-n", "2"], None),
        ({"HYPOTHESIS_PROFILE": "explore"}, ["-n", "2"], None),
    ],
    ids=["default", "env-explore", "option-explore", "xdist", "xdist-env-explore"],
)
def test_profile_without_ci(env: dict[str, str], args: list[str], expected: str | None) -> None:
    base = {k: v for k, v in os.environ.items() if k not in ("CI", "HYPOTHESIS_PROFILE")}
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", *args,
         f"{HERE}::test_active_profile"],
        capture_output=True, text=True, env={**base, **env}, cwd=HERE.parent.parent, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    if expected is None:
        assert "1 passed" in out.stdout, out.stdout
    else:
        assert expected in out.stdout, out.stdout
