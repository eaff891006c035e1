"""Checkpoints of finished chunks, so that a benchmark whose workers were lost can resume.

Chunks are seeded by run (:func:`run_seed`), so a chunk computed later, elsewhere, equals
the one that was lost. When the workers or the cluster go away, the finished chunks are saved
beside the output directory, in ``OUT.checkpoint/`` (an nhms results directory with its own
manifest: one ``.npz`` of plain arrays per chunk and ``checkpoint.json`` naming the
configuration's fingerprint). ``--resume`` loads them, runs only the missing chunks, writes
``OUT`` and then deletes the checkpoint. A checkpoint is never read for another configuration
(the fingerprint covers every setting, the plant uncertainty, every detector and the nhms
version) and holds no pickles.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ._config import BenchmarkConfig, tasks

__all__ = ["check", "checkpoint_path", "fingerprint", "load", "save"]

FORMAT = "nhms-benchmark-checkpoint"
INDEX = "checkpoint.json"
_KEYS = ("before", "after", "nominal")


def checkpoint_path(out: str | os.PathLike[str]) -> Path:
    """``OUT.checkpoint`` beside the output directory ``out``; for a name too long for that
    (NAME_MAX, 255 bytes), its start and a hash of the whole: ``OUT-1234abcd.checkpoint``."""
    p = Path(os.path.abspath(Path(os.fspath(out)).expanduser()))
    name = p.name
    if len(os.fsencode(name + ".checkpoint")) > 255:
        digest = hashlib.sha256(os.fsencode(name)).hexdigest()[:8]
        while len(os.fsencode(name)) > 255 - 20:
            name = name[:-1]
        name += f"-{digest}"
    return p.with_name(name + ".checkpoint")


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("nhms")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def _uncertainty(cfg: BenchmarkConfig) -> dict[str, Any] | None:
    unc = cfg.uncertainty
    if unc is None:
        return None
    return {
        "std": {k: repr(v) for k, v in sorted(unc.std.items())},
        "offset": {k: repr(v) for k, v in sorted(unc.offset.items())},
    }


def _description(cfg: BenchmarkConfig) -> dict[str, Any]:
    return {
        "nhms": _version(),
        "runs": cfg.runs,
        "seed": cfg.seed,
        "chunk_size": cfg.chunk_size,
        "valve": repr(cfg.valve),
        "duration": repr(cfg.duration),
        "train": repr(cfg.train),
        "monitor_start": repr(cfg.monitor_start),
        "window": cfg.window,
        "scenarios": [repr(s) for s in cfg.scenarios],
        "detectors": [d.describe() for d in cfg.specs],
        "plant_uncertainty": _uncertainty(cfg),
        "in_control_from": cfg.in_control_from,
        "plant_columns": list(cfg.plant_columns),
    }


def fingerprint(cfg: BenchmarkConfig) -> str:
    """SHA-256 of everything that determines the chunks' results."""
    desc = _description(cfg)
    if cfg.arl0_s is not None:  # the calibrated thresholds are in the grids already
        desc.update(arl0_s=repr(cfg.arl0_s), arl0_max_samples=repr(cfg.arl0_max_samples))
    text = json.dumps(desc, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _chunk_file(c: dict[str, Any]) -> str:
    return f"chunk-s{c['scenario']}-r{c['lo']}-{c['hi']}.npz"


def save(path: Path, cfg: BenchmarkConfig, chunks: list[dict[str, Any]]) -> None:
    """Write the finished ``chunks`` to ``path`` (replacing an earlier checkpoint nhms wrote)."""
    from .._output import output_dir, write_json

    with output_dir(path, force=True, immediate=True) as tmp:
        files = []
        for c in sorted(chunks, key=lambda c: (c["scenario"], c["lo"])):
            arrays = {
                "meta": np.array(
                    [
                        c["scenario"],
                        c["lo"],
                        c["hi"],
                        c["monitored_samples_pre"],
                        c["fault_samples"],
                    ],
                    dtype=np.int64,
                ),
                "plants": np.asarray(c["plants"], dtype=float),
            }
            for i, spec in enumerate(cfg.specs):
                for k in _KEYS:
                    arrays[f"d{i}_{k}"] = c["det"][spec.name][k]
            name = _chunk_file(c)
            np.savez(tmp / name, **arrays)  # type: ignore[arg-type]
            files.append(name)
        write_json(
            tmp / INDEX,
            {
                "format": FORMAT,
                "fingerprint": fingerprint(cfg),
                "finished_chunks": len(files),
                "total_chunks": len(tasks(cfg)),
                "chunks": files,
                "config": _description(cfg),
            },
        )


def _bad(path: Path, what: str) -> ValueError:
    return ValueError(f"checkpoint {str(path)!r} {what}; resume with the original arguments, "
                      "or delete the checkpoint to start afresh")  # fmt: skip


def check(path: Path) -> tuple[dict[str, Any], list[str]]:
    """The index and chunk files of the checkpoint at ``path``, if it is whole: every entry
    exactly what nhms wrote (manifest), each chunk listed once and present. Else ValueError."""
    from .._output import read_json, verify

    label = f"checkpoint {str(path)!r}"
    if not (path / INDEX).is_file():
        raise ValueError(
            f"{label} does not exist: there is nothing to resume (run without --resume)"
        )
    written = verify(path, label)
    data = read_json(path / INDEX, label)
    files = data.get("chunks") if isinstance(data, dict) else None
    if not (
        isinstance(files, list)
        and data.get("format") == FORMAT
        and all(isinstance(f, str) and f in written and f != INDEX for f in files)
    ):
        raise _bad(path, f"has an unreadable {INDEX}, or one naming files it does not hold")
    if len(set(files)) < len(files) or data.get("finished_chunks") != len(files):
        raise _bad(
            path, f"lists a chunk twice, or {len(files)} chunks as {data.get('finished_chunks')!r}"
        )
    return data, files


def load(path: Path, cfg: BenchmarkConfig) -> list[dict[str, Any]]:
    """The finished chunks saved at ``path`` for ``cfg`` (see :func:`check`).

    Raises
    ------
    ValueError
        If there is no checkpoint, it is not whole or not what nhms wrote, it belongs to
        another configuration, or a chunk does not fit the configuration; each names it.
    """
    import zipfile

    data, files = check(path)
    if data.get("fingerprint") != fingerprint(cfg):
        raise _bad(
            path,
            "was written for another benchmark configuration (runs, seed, "
            "scenarios, detectors, plant uncertainty, chunk size or nhms version differ)",
        )
    expected = {(j, lo, hi) for _, j, lo, hi in tasks(cfg)}
    out = []
    for name in files:
        try:
            with np.load(path / name, allow_pickle=False) as z:
                meta = [int(v) for v in z["meta"]]
                plants = np.array(z["plants"])
                det = {
                    spec.name: {k: np.array(z[f"d{i}_{k}"]) for k in _KEYS}
                    for i, spec in enumerate(cfg.specs)
                }
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise _bad(path, f"has an unreadable chunk {name!r} ({exc})") from None
        j, lo, hi = meta[:3]
        good = len(meta) == 5 and (j, lo, hi) in expected and plants.shape == (
            hi - lo, len(cfg.plant_columns)) and all(
            det[s.name][k].shape == (hi - lo, len(s.grid) if k != "nominal" else 3)
            for s in cfg.specs for k in _KEYS)  # fmt: skip
        if not good or name != _chunk_file({"scenario": j, "lo": lo, "hi": hi}):
            raise _bad(path, f"has a chunk {name!r} that does not fit this configuration")
        out.append({"scenario": j, "lo": lo, "hi": hi, "det": det, "plants": plants,
                    "monitored_samples_pre": meta[3], "fault_samples": meta[4]})  # fmt: skip
    return out
