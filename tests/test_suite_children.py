"""What tests/conftest.py gives the suite's child processes: this checkout's code."""

from __future__ import annotations

import os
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


def test_a_cache_for_another_copy_of_the_code_is_found(tmp_path: Path) -> None:
    """The end-of-run check (tests/conftest.py): a cache directory this run wrote for another
    copy of a package is reported; the checkout's own, another project's, and one left by an
    earlier run (e.g. of the checkout before it moved) are not."""
    from _kernel_caches import _sha1, foreign_caches

    checkout, other, cache = tmp_path / "nhms", tmp_path / "site-packages", tmp_path / "cache"
    for root in (checkout, other):
        (root / "nhms_env" / "envs").mkdir(parents=True)
        (root / "nhms_env" / "envs" / "__init__.py").touch()
        (root / "nhms_env" / "envs" / "data").mkdir()
    cache.mkdir()
    names = {
        "own": f"envs_{_sha1(str(checkout / 'nhms_env' / 'envs'))}",
        "copy": f"envs_{_sha1(str(other / 'nhms_env' / 'envs'))}",
        "old copy": f"nhms_env_{_sha1(str(other / 'nhms_env'))}",
        "another project": f"twins_{_sha1(str(tmp_path))}",
        "a data folder of the same name": f"data_{_sha1(str(tmp_path / 'data'))}",
    }
    for name in names.values():
        (cache / name).mkdir()
    os.utime(cache / names["old copy"], (1e9, 1e9))
    assert foreign_caches(cache, checkout, since=1e9 + 1) == [names["copy"]]
    assert foreign_caches(cache, checkout, since=1e9) == sorted([names["copy"], names["old copy"]])
    assert foreign_caches(tmp_path / "none", checkout, since=0.0) == []
