"""Finished chunks of a policy comparison kept for ``resume``, by the detector benchmark's rules.

As :mod:`nhms_env.experiments.montecarlo._checkpoint` (whose path and whole-checkpoint check
this module uses): when the workers or the cluster are lost the finished chunks go to
``OUT.checkpoint/`` beside the output directory (an nhms results directory with a manifest:
one ``.npz`` of plain arrays per chunk, no pickles, and ``checkpoint.json`` with the
configuration's fingerprint); ``resume`` checks it whole before any work, runs the missing
chunks and writes ``OUT``; the checkpoint is removed only once ``OUT`` is in place
(``output_dir(consumes=...)``), and is never read for another configuration.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..montecarlo._checkpoint import check, checkpoint_path
from ._chunk import EPISODE_ARRAYS
from ._config import ActiveConfig

__all__ = ["checkpoint_path", "fingerprint", "load", "save"]

FORMAT = "nhms-active-checkpoint"
INDEX = "checkpoint.json"


def _description(cfg: ActiveConfig) -> dict[str, Any]:
    from .._output import nhms_version

    return {"nhms": nhms_version(), **cfg.describe()}


def fingerprint(cfg: ActiveConfig) -> str:
    """SHA-256 of everything that determines the chunks' results."""
    return hashlib.sha256(json.dumps(_description(cfg), sort_keys=True).encode()).hexdigest()


def _name(c: dict[str, Any]) -> str:
    return f"chunk-p{c['policy']}-e{c['lo']}-{c['hi']}.npz"


def save(path: Path, cfg: ActiveConfig, chunks: list[dict[str, Any]], total: int) -> None:
    """Write the finished ``chunks`` to ``path`` (replacing an earlier checkpoint nhms wrote)."""
    from .._output import output_dir, write_json

    with output_dir(path, force=True, immediate=True) as tmp:
        files = []
        for c in sorted(chunks, key=lambda c: (c["policy"], c["lo"])):
            meta = np.array([c["policy"], c["lo"], c["hi"]], dtype=np.int64)
            np.savez(tmp / _name(c), meta=meta, **{k: c[k] for k in EPISODE_ARRAYS})
            files.append(_name(c))
        write_json(
            tmp / INDEX,
            {
                "format": FORMAT,
                "fingerprint": fingerprint(cfg),
                "finished_chunks": len(files),
                "total_chunks": total,
                "chunks": files,
                "config": _description(cfg),
            },
        )


def _bad(path: Path, what: str) -> ValueError:
    return ValueError(f"checkpoint {str(path)!r} {what}")


def load(path: Path, cfg: ActiveConfig, expected: set[tuple[int, int, int]]) -> list[dict]:
    """The finished chunks saved at ``path`` for ``cfg`` (``expected``: its (j, lo, hi)).

    Raises
    ------
    ValueError
        If there is no checkpoint, it is not one nhms wrote for this configuration, or a
        chunk does not fit it.
    """
    data, files = check(path, FORMAT)
    if data.get("fingerprint") != fingerprint(cfg):
        raise _bad(
            path,
            "was written for another comparison (policies, energy, episodes, plant, onset, "
            "magnitudes, seed, chunk size or nhms version differ): resume with the original "
            "arguments, or delete the checkpoint to start afresh",
        )
    out = []
    for name in files:
        try:
            with np.load(path / name, allow_pickle=False) as z:
                j, lo, hi = (int(v) for v in z["meta"])
                c: dict[str, Any] = {"policy": j, "lo": lo, "hi": hi}
                c.update({k: np.array(z[k]) for k in EPISODE_ARRAYS})
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise _bad(path, f"has an unreadable chunk {name!r} ({exc})") from None
        sizes_fit = all(len(c[k]) == hi - lo for k in EPISODE_ARRAYS)
        if (j, lo, hi) not in expected or name != _name(c) or not sizes_fit:
            raise _bad(path, f"has a chunk {name!r} that does not fit this configuration")
        out.append(c)
    return out
