"""Which copy of the code the suite's processes compiled numba kernels for.

numba names a cache directory (under ``NUMBA_CACHE_DIR``) after the source file's directory
and the SHA-1 of that directory's path: ``envs_9042...`` for ``<checkout>/nhms_env/envs``.
A directory named after one of the checkout's packages but for another path was written by a
process that imported another copy (the site-packages one of the README's ``pip install .``):
that process tested the installed code instead of the checkout, and compiled every kernel it
used a second time (a test that replaced the suite's ``PYTHONPATH`` did, 2026-12-24: about 23
kernels, 7 s). tests/conftest.py fails the run if one appears.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGES = ("nhms_env", "detectors", "validation")


def _sha1(path: str) -> str:
    return hashlib.sha1(path.encode()).hexdigest()


def foreign_caches(cache_dir: Path, checkout: Path, since: float) -> list[str]:
    """Cache directories modified at or after ``since`` (a time stamp, s) whose name is one of
    ``checkout``'s (sub)packages' but whose hash is of no path to it (as given or resolved: a
    child may reach the checkout through either)."""
    ours: dict[str, set[str]] = {}
    for root in {Path(os.path.abspath(checkout)), checkout.resolve()}:
        for pkg in PACKAGES:
            for d in {root / pkg, *(p.parent for p in (root / pkg).rglob("__init__.py"))}:
                ours.setdefault(d.name, set()).add(_sha1(str(d)))
    if not cache_dir.is_dir():
        return []
    out = []
    for d in sorted(cache_dir.iterdir()):
        name, _, digest = d.name.rpartition("_")
        if name in ours and digest not in ours[name] and d.stat().st_mtime >= since:
            out.append(d.name)
    return out
