"""Checkpoints of finished chunks, so that a benchmark whose workers were lost can resume.

``OUT.checkpoint/`` is an nhms results directory (with its manifest): one ``.npz`` of plain
arrays per chunk (no pickles) and ``checkpoint.json`` with the fingerprint of everything that
determines the results. ``--resume`` checks it whole before any work and computes only the
missing chunks (seeded by run, so the results equal an uninterrupted run); the checkpoint is
removed only once ``OUT`` is in place (``output_dir(consumes=...)``).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ._config import BenchmarkConfig, tasks

__all__ = ["check", "checkpoint_path", "fingerprint", "load", "save"]

FORMAT = "nhms-benchmark-checkpoint"
INDEX = "checkpoint.json"
_KEYS = ("before", "after", "nominal")


def checkpoint_path(out: str | os.PathLike[str]) -> Path:
    """``OUT.checkpoint`` beside ``out``; for a name too long for that (255 bytes), its start
    and a hash of the whole, ``OUT-1234abcd.checkpoint``."""
    p = Path(os.path.abspath(Path(os.fspath(out)).expanduser()))
    name = p.name
    if len(os.fsencode(name + ".checkpoint")) > 255:
        digest = hashlib.sha256(os.fsencode(name)).hexdigest()[:8]
        while len(os.fsencode(name)) > 255 - 20:
            name = name[:-1]
        name += f"-{digest}"
    return p.with_name(name + ".checkpoint")


def _description(cfg: BenchmarkConfig) -> dict[str, Any]:
    from .._output import nhms_version

    unc = cfg.uncertainty
    spread = None if unc is None else {"std": unc.std, "offset": unc.offset}
    return {
        "nhms": nhms_version(),
        **{k: getattr(cfg, k) for k in ("runs", "seed", "chunk_size", "window")},
        **{k: repr(getattr(cfg, k)) for k in ("valve", "duration", "train", "monitor_start")},
        "scenarios": [repr(s) for s in cfg.scenarios],
        "detectors": [d.describe() for d in cfg.specs],
        "plant_uncertainty": spread
        and {part: {k: repr(v) for k, v in sorted(d.items())} for part, d in spread.items()},
        "in_control_from": cfg.in_control_from,
        "plant_columns": list(cfg.plant_columns),
    }


def fingerprint(cfg: BenchmarkConfig) -> str:
    """SHA-256 of everything that determines the chunks' results."""
    desc = _description(cfg)
    if cfg.arl0_s is not None:  # the calibrated thresholds are in the grids already
        desc.update(arl0_s=repr(cfg.arl0_s), arl0_max_samples=repr(cfg.arl0_max_samples))
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()


def _chunk_file(scenario: int, lo: int, hi: int) -> str:
    return f"chunk-s{scenario}-r{lo}-{hi}.npz"


def save(path: Path, cfg: BenchmarkConfig, chunks: list[dict[str, Any]], given: Any = None) -> None:
    """Write the finished ``chunks`` of ``cfg`` to ``path`` (replacing an earlier checkpoint
    nhms wrote); ``given``: the configuration before calibration, checked before it."""
    from .._output import output_dir, write_json

    with output_dir(path, force=True, immediate=True) as tmp:
        files = []
        for c in sorted(chunks, key=lambda c: (c["scenario"], c["lo"])):
            keys = ("scenario", "lo", "hi", "monitored_samples_pre", "fault_samples")
            arrays = {"meta": np.array([c[k] for k in keys], dtype=np.int64)}
            arrays["plants"] = np.asarray(c["plants"], dtype=float)
            for i, spec in enumerate(cfg.specs):
                arrays.update({f"d{i}_{k}": c["det"][spec.name][k] for k in _KEYS})
            files.append(_chunk_file(c["scenario"], c["lo"], c["hi"]))
            np.savez(tmp / files[-1], **arrays)  # type: ignore[arg-type]
        index = {"format": FORMAT, "fingerprint": fingerprint(cfg), "finished_chunks": len(files)}
        index |= {"total_chunks": len(tasks(cfg)), "chunks": files, "config": _description(cfg)}
        index["given"] = fingerprint(cfg if given is None else given)
        write_json(tmp / INDEX, index)


def _bad(path: Path, what: str) -> ValueError:
    return ValueError(
        f"checkpoint {str(path)!r} {what}; resume with the original arguments, or delete the "
        "checkpoint to start afresh"
    )


def check(path: Path, fmt: str = FORMAT) -> tuple[dict[str, Any], list[str]]:
    """The index and chunk files of the checkpoint at ``path`` if it is whole: every entry
    what nhms wrote (its manifest), its index of format ``fmt``, each chunk listed once and
    present; else ValueError naming the checkpoint. Every job's checkpoint is checked here."""
    from .._output import read_json, verify

    label = f"checkpoint {str(path)!r}"
    if not (path / INDEX).is_file():
        raise ValueError(
            f"{label} does not exist: there is nothing to resume (run without --resume)"
        )
    written = verify(path, label)
    data = read_json(path / INDEX, label)
    files = data.get("chunks") if isinstance(data, dict) else None
    if not (isinstance(files, list) and data.get("format") == fmt):
        raise _bad(path, f"has an unreadable {INDEX}")
    if not all(isinstance(f, str) and f in written and f.endswith(".npz") for f in files):
        raise _bad(path, f"has an {INDEX} naming files it does not hold")
    if len(set(files)) < len(files) or data.get("finished_chunks") != len(files):
        n = data.get("finished_chunks")
        raise _bad(path, f"lists a chunk twice, or {len(files)} chunks as {n!r}")
    return data, files


def load(path: Path, cfg: BenchmarkConfig) -> list[dict[str, Any]]:
    """The finished chunks saved at ``path`` for ``cfg``; a ValueError naming the checkpoint
    if it is not whole (:func:`check`), is for another configuration, or a chunk misfits."""
    data, files = check(path)
    if data.get("fingerprint") != fingerprint(cfg):
        why = "runs, seed, scenarios, detectors, plant uncertainty, chunk size or nhms version"
        raise _bad(path, f"was written for another benchmark configuration ({why} differ)")
    expected = {(j, lo, hi) for _, j, lo, hi in tasks(cfg)}
    out = []
    for name in files:
        try:
            with np.load(path / name, allow_pickle=False) as z:
                if z["meta"].shape != (5,) or z["meta"].dtype != np.int64:
                    raise ValueError("no scenario and run range")
                j, lo, hi, pre, fault = (int(v) for v in z["meta"])
                plants = np.array(z["plants"])
                det = {s.name: {k: np.array(z[f"d{i}_{k}"]) for k in _KEYS}
                       for i, s in enumerate(cfg.specs)}  # fmt: skip
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise _bad(path, f"has an unreadable chunk {name!r} ({exc})") from None
        shapes = [plants.shape] + [det[s.name][k].shape for s in cfg.specs for k in _KEYS]
        want = [(hi - lo, len(cfg.plant_columns))]
        want += [(hi - lo, 3 if k == "nominal" else len(s.grid)) for s in cfg.specs for k in _KEYS]
        if (j, lo, hi) not in expected or shapes != want or name != _chunk_file(j, lo, hi):
            raise _bad(path, f"has a chunk {name!r} that does not fit this configuration")
        out.append({"scenario": j, "lo": lo, "hi": hi, "det": det, "plants": plants,
                    "monitored_samples_pre": pre, "fault_samples": fault})  # fmt: skip
    return out
