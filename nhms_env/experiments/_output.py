"""Output directories that are never overwritten by accident and never left half-written.

Results are written into a temporary sibling directory; only when everything has been written
is it renamed to the requested name. An existing non-empty directory is replaced only with
``force=True``, and the check happens before any computation starts.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["OutputExistsError", "check_output_dir", "output_dir", "write_json"]


class OutputExistsError(ValueError):
    """The output directory already holds results and ``force`` was not given."""


def check_output_dir(out: str | os.PathLike[str], force: bool = False) -> Path:
    """Validate an output directory before any work is done.

    Parameters
    ----------
    out : path
        Directory to create (or, with ``force``, to replace).
    force : bool
        Allow replacing an existing non-empty directory.

    Returns
    -------
    pathlib.Path
        The resolved directory path.

    Raises
    ------
    OutputExistsError
        If ``out`` exists, is not empty and ``force`` is False.
    ValueError
        If ``out`` exists and is not a directory, or its parent cannot be written.
    """
    path = Path(out).expanduser().resolve()
    if path.exists():
        if not path.is_dir():
            raise ValueError(f"--out {str(out)!r} exists and is not a directory")
        if any(path.iterdir()) and not force:
            raise OutputExistsError(
                f"--out {str(out)!r} already holds results; pass --force to replace them"
            )
    parent = path.parent
    if not parent.exists():
        raise ValueError(f"--out {str(out)!r}: the parent directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(
            f"--out {str(out)!r}: the parent directory {str(parent)!r} is not writable"
        )
    return path


@contextmanager
def output_dir(out: str | os.PathLike[str], force: bool = False) -> Iterator[Path]:
    """Yield a temporary directory that becomes ``out`` when the block succeeds.

    On an exception the temporary directory is removed and ``out`` is left untouched.
    """
    path = check_output_dir(out, force)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.partial-", dir=path.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    # Re-check: another process may have written results meanwhile.
    try:
        check_output_dir(path, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
        os.rmdir(old)
        path.rename(old)
    tmp.rename(path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON (NaN written as null)."""

    def clean(v: Any) -> Any:
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        if isinstance(v, float) and v != v:
            return None
        if hasattr(v, "item") and not isinstance(v, str):
            return clean(v.item())
        return v

    path.write_text(json.dumps(clean(data), indent=2, allow_nan=False) + "\n")
