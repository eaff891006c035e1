"""What tests/conftest.py gives the suite's child processes: this checkout's code."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_children_import_this_checkout(tmp_path: Path) -> None:
    """A child started elsewhere (as the ``nhms`` console script is: its own directory comes
    first on ``sys.path``) imports the packages from this checkout, not from an installed
    copy: a stale install would be tested instead of the code, and numba would compile
    every kernel again for the other path."""
    code = "import _nhms_launcher, detectors, nhms_env, validation\n"
    code += "for m in (_nhms_launcher, detectors, nhms_env, validation): print(m.__file__)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
        timeout=120, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    files = [Path(f).resolve() for f in out.stdout.split()]
    assert len(files) == 4
    assert all(f.is_relative_to(ROOT) for f in files), files
