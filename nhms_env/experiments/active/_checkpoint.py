"""Finished chunks of a policy comparison kept for ``resume``, by the detector benchmark's rules.

As :mod:`nhms_env.experiments.montecarlo._checkpoint` (whose path and delete functions this
module uses): when the workers or the cluster are lost the finished chunks go to
``OUT.checkpoint/`` beside the output directory (an nhms results directory with a manifest:
one ``.npz`` of plain arrays per chunk, no pickles, and ``checkpoint.json`` with the
configuration's fingerprint); ``resume`` loads them, runs the missing chunks, writes ``OUT``
and deletes the checkpoint; a checkpoint is never read for another configuration.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..montecarlo._checkpoint import checkpoint_path, delete
from ._chunk import EPISODE_ARRAYS
from ._config import ActiveConfig

__all__ = ["checkpoint_path", "delete", "fingerprint", "load", "save"]

FORMAT = "nhms-active-checkpoint"
INDEX = "checkpoint.json"


def _description(cfg: ActiveConfig) -> dict[str, Any]:
    from importlib import metadata

    try:
        version = metadata.version("nhms")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        version = "unknown"
    return {"nhms": version, **cfg.describe()}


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
    index = path / INDEX
    if not path.is_dir() or not index.is_file():
        raise _bad(path, "does not exist: there is nothing to resume (run without --resume)")
    try:
        data = json.loads(index.read_text())
        files = data["chunks"]
        ok = data.get("format") == FORMAT and isinstance(files, list)
    except (OSError, ValueError, KeyError, TypeError):
        ok = False
    if not ok or not all(isinstance(f, str) and Path(f).name == f for f in files):
        raise _bad(path, f"has an unreadable {INDEX}; delete the checkpoint to start afresh")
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
        except (OSError, ValueError, KeyError) as exc:
            raise _bad(path, f"has an unreadable chunk {name!r} ({exc})") from None
        if (j, lo, hi) not in expected or any(len(c[k]) != hi - lo for k in EPISODE_ARRAYS):
            raise _bad(path, f"has a chunk {name!r} that does not fit this configuration")
        out.append(c)
    return out
