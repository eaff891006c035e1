"""The checkpoint store: finished chunks kept so that a run whose workers were lost can resume.

``OUT.checkpoint/`` is an nhms results directory: one ``.npz`` of plain numeric arrays per
chunk and ``checkpoint.json`` with the fingerprint of what determines them. What a chunk holds
is the caller's (``montecarlo._checkpoint``, ``active._checkpoint``); this store writes it,
and reads it back only whole and only for the same fingerprint (docs/safety.md).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ._output import nhms_version, output_dir, read_json, verify, write_json

__all__ = ["INDEX", "check", "checkpoint_path", "digest", "read", "write"]

INDEX = "checkpoint.json"


def checkpoint_path(out: str | os.PathLike[str]) -> Path:
    """``OUT.checkpoint`` beside ``out``; for a name too long for that (255 bytes), its start
    and a hash of the whole, ``OUT-1234abcd.checkpoint``."""
    p = Path(os.path.abspath(Path(os.fspath(out)).expanduser()))
    name = os.fsencode(p.name)
    if len(name) > 255 - len(".checkpoint"):
        name = name[:200] + b"-" + hashlib.sha256(name).hexdigest()[:8].encode()
    return p.with_name(os.fsdecode(name) + ".checkpoint")


def digest(description: dict[str, Any]) -> str:
    """SHA-256 of a JSON-safe ``description`` and the nhms version."""
    text = json.dumps({"nhms": nhms_version(), **description}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _file(key: tuple[int, ...]) -> str:
    return f"chunk-{'-'.join(map(str, key))}.npz"


def write(path: Path, fmt: str, chunks: dict[Any, dict[str, Any]], **index: Any) -> None:
    """Write ``chunks`` (key such as (scenario, lo, hi): arrays) to ``path`` as a checkpoint
    of format ``fmt``, replacing one nhms wrote; ``index``: what ``checkpoint.json`` adds."""
    names = sorted(map(_file, chunks))
    index |= {"format": fmt, "chunks": names, "finished_chunks": len(names)}
    with output_dir(path, force=True, immediate=True) as tmp:
        for key, arrays in chunks.items():
            np.savez(tmp / _file(key), **arrays)
        write_json(tmp / INDEX, index)


def _bad(path: Path, what: str) -> ValueError:
    return ValueError(
        f"checkpoint {str(path)!r} {what}; resume with the original arguments, or delete the "
        "checkpoint to start afresh"
    )


def check(path: Path, fmt: str) -> tuple[dict[str, Any], list[str]]:
    """The index and chunk files of the checkpoint at ``path`` if all is what nhms wrote
    (:func:`verify`) and its index of format ``fmt`` lists exactly the chunks it holds."""
    label = f"checkpoint {str(path)!r}"
    if not (path / INDEX).is_file():
        raise ValueError(f"{label} does not exist: nothing to resume (run without --resume)")
    held = sorted(f for f, v in verify(path, label).items() if v and f.endswith(".npz"))
    data = read_json(path / INDEX, label)
    if not (isinstance(data, dict) and data.get("format") == fmt):
        raise _bad(path, f"has an unreadable {INDEX}")
    if data.get("chunks") != held or data.get("finished_chunks") != len(held):
        raise _bad(path, f"has an {INDEX} that does not list its {len(held)} chunks exactly")
    return data, held


def read(
    path: Path, fmt: str, fp: str, other: str, shapes: dict[Any, dict[str, tuple[Any, ...]]]
) -> dict[Any, dict[str, np.ndarray]]:
    """The chunks (key: arrays) at ``path`` if it is whole (:func:`check`), has the fingerprint
    ``fp`` (else it is one of ``other``), and each chunk holds numbers of exactly the arrays
    and shapes that ``shapes`` gives its key (``...`` ending a shape: any further dimensions)."""
    data, held = check(path, fmt)
    if data.get("fingerprint") != fp:
        raise _bad(path, f"was written for {other}")
    keys, out = {_file(key): key for key in shapes}, {}
    for name in held:
        try:
            with np.load(path / name, allow_pickle=False) as z:
                arrays = {k: np.array(z[k]) for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise _bad(path, f"has an unreadable chunk {name!r} ({exc})") from None
        want = shapes.get(keys.get(name), {None: ()})  # not this configuration's: fits nothing
        if arrays.keys() != want.keys() or not all(
            a.dtype.kind in "biuf" and _fits(a.shape, want[k]) for k, a in arrays.items()
        ):
            raise _bad(path, f"has a chunk {name!r} that does not fit this configuration")
        out[keys[name]] = arrays
    return out


def _fits(shape: tuple[int, ...], want: tuple[Any, ...]) -> bool:
    return shape == want or (want[-1:] == (...,) and shape[: len(want) - 1] == want[:-1])
