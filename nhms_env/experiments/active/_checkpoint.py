"""A policy comparison's finished chunks, kept for ``resume`` in the checkpoint store
(:mod:`nhms_env.experiments._checkpoint`), by the detector benchmark's rules."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .._checkpoint import checkpoint_path, digest, read, write
from ._chunk import EPISODE_ARRAYS
from ._config import ActiveConfig

__all__ = ["checkpoint_path", "fingerprint", "load", "save"]

FORMAT = "nhms-active-checkpoint"


def fingerprint(cfg: ActiveConfig) -> str:
    """SHA-256 of everything that determines the chunks' results."""
    return digest(cfg.describe())


def save(path: Path, cfg: ActiveConfig, chunks: list[dict[str, Any]], total: int) -> None:
    """Write the finished ``chunks`` to ``path`` (replacing an earlier checkpoint nhms wrote)."""
    arrays = {(c["policy"], c["lo"], c["hi"]): {k: c[k] for k in EPISODE_ARRAYS} for c in chunks}
    index = {"fingerprint": fingerprint(cfg), "total_chunks": total, "config": cfg.describe()}
    write(path, FORMAT, arrays, **index)


def load(path: Path, cfg: ActiveConfig, expected: set[tuple[int, int, int]]) -> list[dict]:
    """The finished chunks saved at ``path`` for ``cfg`` (``expected``: its (j, lo, hi)); a
    ValueError naming the checkpoint if there is none, it is not one nhms wrote for this
    configuration, or a chunk does not fit it."""
    shapes = {(j, lo, hi): dict.fromkeys(EPISODE_ARRAYS, (hi - lo, ...)) for j, lo, hi in expected}
    why = "policies, energy, episodes, plant, onset, magnitudes, seed, chunk size or nhms version"
    found = read(path, FORMAT, fingerprint(cfg), f"another comparison ({why} differ)", shapes)
    return [{"policy": j, "lo": lo, "hi": hi, **a} for (j, lo, hi), a in found.items()]
