"""A disk cache of the experiment-like case's threshold calibrations (``nhms reproduce``).

A calibration is a deterministic function of its inputs: the stretch of residual, the
detector's parameters, the target ARL0, the seed, the simulation design, and the code and
libraries that simulate (the detectors package's source, numpy's generator, scipy's
filter). The key is the SHA-256 of all of them, so a change to any one is a miss and a
stale result is never read. The second ``nhms reproduce`` of the same seed then reads the
six calibrations instead of simulating 7e6 samples again.

Entries are pickles written by nhms itself (``calibration-<key>.pkl``, atomically: a
temporary file in the same directory, then renamed); an entry that does not load is a miss
and is written again. Nothing else in the directory is read, replaced or deleted.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["CACHE_ENV", "cache_key", "default_cache_dir", "load", "store"]

#: Environment variable naming the cache directory (default: the user's cache directory).
CACHE_ENV = "NHMS_CACHE_DIR"
#: Bumped when the stored object or the key changes meaning.
_FORMAT = "nhms-calibration-cache-1"


def default_cache_dir() -> Path:
    """``$NHMS_CACHE_DIR``, else ``$XDG_CACHE_HOME/nhms``, else ``~/.cache/nhms``; the
    calibrations go to its ``calibrations`` subdirectory."""
    explicit = os.environ.get(CACHE_ENV)
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "nhms"


def _code_fingerprint() -> bytes:
    """SHA-256 of the detectors package's source and the simulating libraries' versions."""
    import numpy
    import scipy

    import detectors

    h = hashlib.sha256()
    root = Path(detectors.__file__).parent
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    h.update(f"numpy {numpy.__version__} scipy {scipy.__version__}".encode())
    return h.digest()


def cache_key(*parts: Any) -> str:
    """Hex SHA-256 of the format, the code fingerprint and ``parts`` (bytes are hashed as
    they are, anything else by its ``repr``, which must be deterministic)."""
    h = hashlib.sha256(_FORMAT.encode())
    h.update(_code_fingerprint())
    for p in parts:
        data = p if isinstance(p, bytes) else repr(p).encode()
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def _entry(directory: Path, key: str) -> Path:
    return Path(directory) / "calibrations" / f"calibration-{key}.pkl"


def load(directory: Path | None, key: str) -> Any | None:
    """The stored result of ``key``, or None (no directory, no entry, or one that does not
    load: written by another version, or cut short)."""
    if directory is None:
        return None
    try:
        with open(_entry(directory, key), "rb") as f:
            return pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError):
        return None


def store(directory: Path | None, key: str, value: Any) -> None:
    """Store ``value`` under ``key`` (atomically); a directory that cannot be created or
    written costs the cache, never the result."""
    if directory is None:
        return
    path = _entry(directory, key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".calibration-", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        pass
