"""A benchmark's finished chunks as plain arrays, kept for ``resume`` in the checkpoint store
(:mod:`nhms_env.experiments._checkpoint`, which checks them whole before they are used)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._checkpoint import check, checkpoint_path, digest, read, write
from ._config import BenchmarkConfig, tasks

__all__ = ["FORMAT", "check", "checkpoint_path", "fingerprint", "load", "save"]

FORMAT = "nhms-benchmark-checkpoint"
_KEYS, _SCALARS = ("before", "after", "nominal"), ("monitored_samples_pre", "fault_samples")


def _description(cfg: BenchmarkConfig) -> dict[str, Any]:
    state = cfg.__getstate__()  # every field, the plant uncertainty as plain dicts
    return {k: repr(v) for k, v in state.items()} | {"detectors": [d.describe() for d in cfg.specs]}


def fingerprint(cfg: BenchmarkConfig) -> str:
    """SHA-256 of everything that determines the chunks' results."""
    return digest(_description(cfg))


def save(path: Path, cfg: BenchmarkConfig, chunks: list[dict[str, Any]], given: Any = None) -> None:
    """Write the finished ``chunks`` of ``cfg`` to ``path`` (replacing an earlier checkpoint
    nhms wrote); ``given``: the configuration before calibration, checked before it."""
    arrays = {}
    for c in chunks:
        a = {k: np.asarray(c[k]) for k in (*_SCALARS, "plants")}
        a |= {f"d{i}_{k}": v for i, s in enumerate(cfg.specs) for k, v in c["det"][s.name].items()}
        arrays[c["scenario"], c["lo"], c["hi"]] = a
    fp, given_fp = fingerprint(cfg), fingerprint(cfg if given is None else given)
    index = {"fingerprint": fp, "given": given_fp, "config": _description(cfg)}
    write(path, FORMAT, arrays, total_chunks=len(tasks(cfg)), **index)


def load(path: Path, cfg: BenchmarkConfig) -> list[dict[str, Any]]:
    """The finished chunks saved at ``path`` for ``cfg``; a ValueError naming the checkpoint
    if it is not whole, is for another configuration, or a chunk misfits."""
    shapes = {}
    for _, j, lo, hi in tasks(cfg):
        want = {"plants": (hi - lo, len(cfg.plant_columns)), **dict.fromkeys(_SCALARS, ())}
        for i, s in enumerate(cfg.specs):
            for k in _KEYS:
                want[f"d{i}_{k}"] = (hi - lo, 3 if k == "nominal" else len(s.grid))
        shapes[j, lo, hi] = want
    why = "runs, seed, scenarios, detectors, plant uncertainty, chunk size or nhms version"
    other = f"another benchmark configuration ({why} differ)"
    out = []
    for (j, lo, hi), a in read(path, FORMAT, fingerprint(cfg), other, shapes).items():
        c = {"scenario": j, "lo": lo, "hi": hi, "plants": a["plants"]}
        c |= {k: int(a[k]) for k in _SCALARS}
        c["det"] = {s.name: {k: a[f"d{i}_{k}"] for k in _KEYS} for i, s in enumerate(cfg.specs)}
        out.append(c)
    return out
