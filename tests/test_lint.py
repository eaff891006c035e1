"""The tree stays ruff- and mypy-clean: CI enforces what the style guide promises."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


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
    res = _run(sys.executable, "-m", "mypy", "nhms_env", "detectors", "validation", "benchmarks")
    assert res.returncode == 0, res.stdout + res.stderr
