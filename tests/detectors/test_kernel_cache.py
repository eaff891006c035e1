"""numba's cache of the kernels is keyed by all kernel modules, not by each file alone."""

import types
from pathlib import Path

import numba

from detectors import _kernels


def test_every_cached_kernel_carries_the_combined_stamp():
    files = _kernels.kernel_cache_files()
    n_dispatchers = sum(
        isinstance(obj, numba.core.registry.CPUDispatcher) and obj.__module__ == m.__name__
        for m in _kernels.KERNEL_MODULES
        for obj in vars(m).values()
    )
    # if a numba release moves its cache objects, this fails instead of silently
    # letting callers load stale code after a callee's file changed
    assert n_dispatchers > 30 and len(files) == n_dispatchers
    for f in files:
        assert isinstance(f._source_stamp, tuple) and f._source_stamp[1] == _kernels.KERNELS_DIGEST


def test_the_stamp_changes_with_any_kernel_source(tmp_path: Path):
    mods = []
    for name in ("a", "b"):
        p = tmp_path / f"{name}.py"
        p.write_text(f"# kernel module {name}\n")
        m = types.ModuleType(name)
        m.__file__ = str(p)

        class _CacheFile:
            _source_stamp = b"own-file-hash"

        disp = types.SimpleNamespace(__module__=name, _cache=types.SimpleNamespace())
        disp._cache._cache_file = _CacheFile()
        m.kernel = disp  # type: ignore[attr-defined]
        mods.append(m)
    before = _kernels.salt_cache_stamps(tuple(mods))
    assert mods[0].kernel._cache._cache_file._source_stamp == (b"own-file-hash", before)
    (tmp_path / "b.py").write_text("# kernel module b, edited\n")
    after = _kernels.salt_cache_stamps(tuple(mods))
    assert after != before
    assert mods[0].kernel._cache._cache_file._source_stamp[1] == after
