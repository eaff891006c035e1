"""Test-suite configuration.

Hypothesis is derandomised by default (profile ``deterministic``): every run, local or CI,
draws the same examples, so the result depends on the code, not on which examples a fresh
clone happens to draw. Exploring new examples is opt-in: ``HYPOTHESIS_PROFILE=explore`` or
``pytest --hypothesis-profile=explore`` (failures are kept in .hypothesis/ and replayed).
"""

import os

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, print_blob=True)
settings.register_profile("ci", parent=settings.get_profile("deterministic"))
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


import subprocess  # noqa: E402
import sys  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Protocol  # noqa: E402

import pytest  # noqa: E402


@dataclass(frozen=True)
class CLIRun:
    """One run of the real ``nhms`` console script."""

    returncode: int
    stdout: str
    stderr: str

    def assert_user_error(self, *needles: str) -> None:
        """Exit status 2, exactly one line on stderr naming ``needles``, no traceback."""
        lines = self.stderr.strip().splitlines()
        assert self.returncode == 2, (self.returncode, self.stderr)
        assert len(lines) == 1, self.stderr
        assert "Traceback" not in self.stderr
        for n in needles:
            assert n in lines[0], (n, lines[0])


def _nhms_command() -> list[str]:
    exe = Path(sys.executable).with_name("nhms")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "nhms_env.cli"]


class NhmsRunner(Protocol):
    """The type of the ``nhms`` fixture (for annotating tests that take it)."""

    def __call__(self, *args: str, cwd: Path | None = None, timeout: float = 300.0) -> CLIRun: ...


Snapshot = Callable[[Path], dict[str, bytes]]
"""The type of the ``snapshot`` fixture."""


@pytest.fixture
def nhms() -> NhmsRunner:
    """Run ``nhms ARGS`` in a subprocess (the installed entry point), headless."""

    def run(*args: str, cwd: Path | None = None, timeout: float = 300.0) -> CLIRun:
        import os

        env = dict(os.environ, MPLBACKEND="Agg")
        out = subprocess.run(
            [*_nhms_command(), *args],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            check=False,
        )
        return CLIRun(out.returncode, out.stdout, out.stderr)

    return run


def tree_snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> content), to show nothing else changed."""
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


@pytest.fixture
def snapshot() -> Snapshot:
    """:func:`tree_snapshot` as a fixture."""
    return tree_snapshot
