"""Keeps numba's on-disk cache of the detectors' kernels coherent across modules (private).

numba keys a cached function by the hash of its own source file only, yet a cached caller
holds the machine code of the callees it calls in other files: after a callee's file
changes, its callers would load stale code from the cache. Imported before any kernel
runs, this module extends every kernel's cache stamp with one hash of all kernel modules'
sources, so a change to any of them recompiles all of them (once, a few seconds).
:func:`salt_module` does the same for one module and the modules it depends on (nhms_env's
integrator and env kernels use it).

It relies on numba's cache objects (``dispatcher._cache._cache_file._source_stamp``);
``tests/detectors/test_kernel_cache.py`` fails if a numba release moves them.
"""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

#: Every module of this package that defines cached kernels.
KERNEL_MODULES: tuple[ModuleType, ...] = tuple(
    importlib.import_module(f".{name}", __package__)
    for name in (
        "_adaptive_kernels",
        "_cusum_kernels",
        "_glr_hull",
        "_glrt_kernels",
        "_window_blocks",
        "_window_eval",
        "_window_stream",
    )
)


def _digest(modules: tuple[ModuleType, ...]) -> str:
    h = hashlib.sha256()
    for m in modules:
        h.update(Path(str(m.__file__)).read_bytes())
    return h.hexdigest()


def kernel_cache_files(modules: tuple[ModuleType, ...] = KERNEL_MODULES) -> list[Any]:
    """The numba cache-file objects of every cached dispatcher defined in ``modules``."""
    out = []
    for m in modules:
        for obj in vars(m).values():
            if getattr(obj, "__module__", None) != m.__name__:
                continue
            cache_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
            if cache_file is not None and hasattr(cache_file, "_source_stamp"):
                out.append(cache_file)
    return out


def salt_cache_stamps(
    modules: tuple[ModuleType, ...] = KERNEL_MODULES,
    sources: tuple[ModuleType, ...] | None = None,
) -> str:
    """Extend each kernel's cache stamp in ``modules`` with the hash of ``sources`` (default:
    ``modules`` themselves); return the hash.

    ``sources`` must list every module whose kernels or compile-time constants the kernels of
    ``modules`` use, directly or through other modules.
    """
    digest = _digest(modules if sources is None else sources)
    for cache_file in kernel_cache_files(modules):
        base = getattr(cache_file, "_nhms_own_stamp", None)
        if base is None:
            base = cache_file._source_stamp
            cache_file._nhms_own_stamp = base
        cache_file._source_stamp = (base, digest)
    return digest


def salt_module(module: ModuleType, *dependencies: ModuleType) -> str:
    """Key ``module``'s cached kernels by its source and its ``dependencies``' sources.

    Call it at the end of a kernel module, before any of its kernels runs; used by
    ``nhms_env``'s kernel modules too.
    """
    return salt_cache_stamps((module,), (module, *dependencies))


KERNELS_DIGEST = salt_cache_stamps()
