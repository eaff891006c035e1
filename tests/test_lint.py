"""The tree stays ruff- and mypy-clean: CI enforces what the style guide promises."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# what mypy checks, here and in .pre-commit-config.yaml's hook: the tests too, since a test
# that calls the API wrongly is a wrong test
MYPY_TARGETS = ("nhms_env", "detectors", "validation", "benchmarks", "tests", "_nhms_launcher.py")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True, check=False)


def test_ruff_lint_and_format_clean() -> None:
    # run as modules of this interpreter: the pinned versions, not whatever is on PATH
    lint = _run(sys.executable, "-m", "ruff", "check", ".")
    assert lint.returncode == 0, lint.stdout + lint.stderr
    fmt = _run(sys.executable, "-m", "ruff", "format", "--check", ".")
    assert fmt.returncode == 0, fmt.stdout + fmt.stderr


@pytest.mark.slow
def test_mypy_clean() -> None:
    res = _run(sys.executable, "-m", "mypy", *MYPY_TARGETS)
    assert res.returncode == 0, res.stdout + res.stderr


def test_pre_commit_hook_checks_what_the_suite_checks() -> None:
    config = (ROOT / ".pre-commit-config.yaml").read_text()
    assert f"entry: python -m mypy {' '.join(MYPY_TARGETS)}\n" in config
