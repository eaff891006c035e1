"""Output directories that never lose a user's data and are never left half-written.

Results are written into a hidden temporary sibling of the requested directory. Only when
everything has been written does nhms add its marker file, a manifest of every file it wrote
(name, size and SHA-256), and move the directory into place:

* an absent or empty ``--out`` is simply replaced by the finished directory;
* an existing non-empty ``--out`` is replaced only with ``force=True``, and only if it is
  exactly what nhms wrote there: its marker is present and every entry is a file the manifest
  lists, unchanged, or a directory holding them. Anything else (a file a user added or edited,
  a symbolic link, a directory nhms did not write) makes the call fail before any work starts;
* the swap is atomic on Linux (``renameat2(RENAME_EXCHANGE)``), so the new results are complete
  before the old ones go; the old ones are then deleted file by file from their manifest,
  never with a recursive delete of whatever is there;
* the current directory, the home directory, ``/``, any of their ancestors, an empty path, a
  symbolic link, and any directory that holds one of the command's input files are refused
  whatever ``force`` says.

An exception or an interrupt inside the block removes the temporary directory and leaves
``--out`` as it was. Creating the temporary directory, moving the results into place and
removing a temporary directory are short sections an interrupt cannot cut in half
(:func:`nhms_env._interrupts.deferred`): a signal that arrives during one of them takes effect
when it ends. The command line also wraps each command in :func:`staged_outputs`, so that the
results are placed only after the command has finished and only if no interrupt arrived.

Non-finite numbers have no JSON literal: :func:`write_json` writes NaN as ``null`` and an
infinity as the string ``"inf"`` or ``"-inf"``.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import math
import os
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .._interrupts import Interrupted, deferred, received

__all__ = [
    "MARKER",
    "OutputExistsError",
    "StagedOutputs",
    "check_output_dir",
    "output_dir",
    "staged_outputs",
    "write_json",
]

#: Name of the manifest nhms writes into every results directory.
MARKER = ".nhms-output.json"
_FORMAT = "nhms-output"
_PARTIAL = ".nhms-partial-"


class OutputExistsError(ValueError):
    """The output directory already holds results and ``force`` was not given."""


def _fail(out: Any, what: str) -> ValueError:
    return ValueError(f"--out {str(out)!r} {what}")


def _is_within(child: Path, parent: Path) -> bool:
    return child == parent or child.is_relative_to(parent)


def _hash_stream(f: Any) -> str:
    h = hashlib.sha256()
    for block in iter(lambda: f.read(1 << 20), b""):
        h.update(block)
    return h.hexdigest()


def _sha256(path: Path) -> str:
    with path.open("rb") as f:
        return _hash_stream(f)


def _manifest_of(root: Path) -> dict[str, dict[str, Any]]:
    """Every regular file under ``root`` (the marker excepted): relative path -> size, hash."""
    files: dict[str, dict[str, Any]] = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        base = Path(dirpath)
        for name in sorted(filenames):
            p = base / name
            rel = p.relative_to(root).as_posix()
            if rel == MARKER:
                continue
            if p.is_symlink() or not p.is_file():
                raise RuntimeError(f"nhms wrote a non-regular file {rel!r}")  # pragma: no cover
            files[rel] = {"size": p.stat().st_size, "sha256": _sha256(p)}
        for name in dirnames:
            if (base / name).is_symlink():  # pragma: no cover - nhms writes no links
                raise RuntimeError(f"nhms wrote a symbolic link {name!r}")
    return files


def _read_manifest(path: Path, out: Any) -> dict[str, dict[str, Any]]:
    marker = path / MARKER
    if marker.is_symlink() or not marker.is_file():
        raise _fail(
            out,
            f"holds files that nhms did not write (it has no {MARKER}); --force only replaces "
            "results nhms wrote itself: move them away or choose another --out",
        )
    try:
        data = json.loads(marker.read_text())
        files = data["files"]
        if data.get("format") != _FORMAT or not isinstance(files, dict):
            raise ValueError
        for rel, meta in files.items():
            if not isinstance(rel, str) or not isinstance(meta, dict):
                raise ValueError
            if Path(rel).is_absolute() or ".." in Path(rel).parts:
                raise ValueError
            int(meta["size"]), str(meta["sha256"])
    except (OSError, ValueError, KeyError, TypeError):
        raise _fail(
            out, f"has an unreadable or foreign {MARKER}; --force will not replace it"
        ) from None
    return files


def _foreign_entries(path: Path, files: dict[str, dict[str, Any]]) -> list[str]:
    """Entries under ``path`` that are not exactly what the manifest lists."""
    wanted_dirs = {Path(rel).parent.as_posix() for rel in files}
    # every ancestor directory of a listed file is expected too
    for d in list(wanted_dirs):
        q = Path(d)
        while q.as_posix() not in (".", ""):
            wanted_dirs.add(q.as_posix())
            q = q.parent
    foreign: list[str] = []
    for dirpath, dirnames, filenames in os.walk(path, followlinks=False):
        base = Path(dirpath)
        for name in [*dirnames, *filenames]:
            p = base / name
            rel = p.relative_to(path).as_posix()
            if rel == MARKER:
                continue
            if p.is_symlink():
                foreign.append(f"{rel} (a symbolic link)")
            elif p.is_dir():
                if rel not in wanted_dirs:
                    foreign.append(f"{rel}/")
            elif rel not in files:
                foreign.append(rel)
            else:
                meta = files[rel]
                if not p.is_file() or p.stat().st_size != int(meta["size"]):
                    foreign.append(f"{rel} (changed since nhms wrote it)")
                elif _sha256(p) != meta["sha256"]:
                    foreign.append(f"{rel} (changed since nhms wrote it)")
        # do not descend into links (os.walk does not follow them anyway)
    return foreign


def _refuse_special(out: Any, path: Path, inputs: Iterable[Any]) -> None:
    """Refuse directories that must never be replaced, whatever ``force`` says."""
    cwd = Path.cwd().resolve()
    home = Path.home().resolve()
    if path == Path(path.anchor):
        raise _fail(out, "is the file-system root; choose a new directory for the results")
    if _is_within(cwd, path):
        what = "the current directory" if path == cwd else "an ancestor of the current directory"
        raise _fail(out, f"is {what}; choose a new directory for the results")
    if _is_within(home, path):
        what = "the home directory" if path == home else "an ancestor of the home directory"
        raise _fail(out, f"is {what}; choose a new directory for the results")
    for item in inputs:
        src = Path(item).expanduser().resolve()
        if _is_within(src, path):
            raise _fail(out, f"holds the input {str(item)!r}; choose another directory")


def check_output_dir(
    out: str | os.PathLike[str],
    force: bool = False,
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Validate an output directory before any work is done.

    Parameters
    ----------
    out : path
        Directory to create (or, with ``force``, to replace).
    force : bool
        Allow replacing an existing non-empty directory, if it holds exactly the results nhms
        wrote there (see the module docstring).
    inputs : iterable of paths
        Files the command reads; ``out`` must not be one of them or hold one.

    Returns
    -------
    pathlib.Path
        The absolute directory path (symbolic links in its parents resolved).

    Raises
    ------
    OutputExistsError
        If ``out`` exists, is not empty and ``force`` is False.
    ValueError
        If ``out`` is empty, a symbolic link, a protected directory (current, home, root or
        an ancestor of them), holds an input, is not a directory, holds anything nhms did
        not write (with ``force``), or its parent is missing or not writable.
    """
    if not isinstance(out, str | os.PathLike):
        raise ValueError(f"--out must be a directory path, got {type(out).__name__}")
    text = os.fspath(out)
    if not isinstance(text, str) or not text.strip():
        raise ValueError("--out must name a directory, got an empty path")
    given = Path(os.path.abspath(Path(text).expanduser()))
    if given.is_symlink():
        raise _fail(
            out,
            f"is a symbolic link (to {os.readlink(given)!r}); nhms writes only into a real "
            "directory: give the link's target or a new directory",
        )
    path = given.parent.resolve() / given.name if given.name else given.resolve()
    _refuse_special(out, path, inputs)
    if path.exists():
        if not path.is_dir():
            raise _fail(out, "exists and is not a directory")
        if any(path.iterdir()):
            if not force:
                raise OutputExistsError(
                    f"--out {str(out)!r} already holds results; pass --force to replace them"
                )
            files = _read_manifest(path, out)
            foreign = _foreign_entries(path, files)
            if foreign:
                shown = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
                raise _fail(
                    out,
                    f"holds entries that nhms did not write: {shown}; --force only replaces "
                    "results nhms wrote itself: move them away or choose another --out",
                )
    parent = path.parent
    if not parent.is_dir():
        raise _fail(out, f"cannot be created: the parent directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _fail(out, f"cannot be created: the parent directory {str(parent)!r} is not writable")
    return path


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two directory entries (Linux renameat2); False if unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _unlink_if_listed(name: str, dir_fd: int, meta: dict[str, Any]) -> None:
    """Unlink ``name`` in the open directory ``dir_fd`` if it is still the file nhms wrote."""
    try:
        st = os.stat(name, dir_fd=dir_fd, follow_symlinks=False)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(st.st_mode) or st.st_size != int(meta["size"]):
        return
    fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW, dir_fd=dir_fd)
    with os.fdopen(fd, "rb") as f:
        digest = _hash_stream(f)
    if digest == meta["sha256"]:
        os.unlink(name, dir_fd=dir_fd)


def _delete_by_manifest(root: Path) -> None:
    """Delete the files nhms listed in ``root``'s manifest, then the emptied directories.

    The tree is walked through open directory descriptors without following links, and each
    file is checked against its size and hash just before it is unlinked, so a directory
    swapped for a link, or a file edited since the check, is never deleted: anything that is
    not exactly what nhms wrote stays where it is (and the directory with it).
    """
    try:
        files = json.loads((root / MARKER).read_text())["files"]
        if not isinstance(files, dict):
            files = {}
    except (OSError, ValueError, KeyError, TypeError):
        files = {}
    by_dir: dict[str, dict[str, dict[str, Any]]] = {}
    for rel, meta in files.items():
        parent, _, name = str(rel).rpartition("/")
        by_dir.setdefault(parent or ".", {})[name] = meta
    # fwalk yields every directory (top-down) with an fd opened without following links
    for dirpath, _dirnames, _filenames, dir_fd in os.fwalk(root, follow_symlinks=False):
        rel_dir = Path(dirpath).relative_to(root).as_posix()
        for name, meta in by_dir.get(rel_dir, {}).items():
            with contextlib.suppress(OSError, KeyError, ValueError, TypeError):
                _unlink_if_listed(name, dir_fd, meta)
    with contextlib.suppress(FileNotFoundError):
        (root / MARKER).unlink()
    for dirpath, _, _, _ in sorted(os.fwalk(root, follow_symlinks=False), key=lambda w: -len(w[0])):
        with contextlib.suppress(OSError):
            os.rmdir(dirpath)
    if root.exists():
        warnings.warn(
            f"{str(root)!r} was left in place: it holds entries nhms did not write",
            RuntimeWarning,
            stacklevel=3,
        )


def _write_marker(tmp: Path) -> None:
    from importlib import metadata

    try:
        version = metadata.version("nhms")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        version = "unknown"
    data = {
        "format": _FORMAT,
        "nhms": version,
        "written_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "files": _manifest_of(tmp),
    }
    (tmp / MARKER).write_text(json.dumps(data, indent=1) + "\n")


@contextmanager
def output_dir(
    out: str | os.PathLike[str],
    force: bool = False,
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    immediate: bool = False,
) -> Iterator[Path]:
    """Yield a temporary directory that becomes ``out`` when the block succeeds.

    Parameters are those of :func:`check_output_dir`, which runs before the block and again
    just before the swap. On an exception (``KeyboardInterrupt`` and ``SystemExit``
    included) the temporary directory is removed and ``out`` is left untouched. Inside
    :func:`staged_outputs` the finished directory waits there until ``commit()`` instead of
    being moved into place when the block ends, unless ``immediate`` is True (recovery data
    such as a benchmark's checkpoint, which must survive the error that ends the command).
    """
    inputs = tuple(inputs)
    path = check_output_dir(out, force, inputs=inputs)
    tmp: Path | None = None
    handed_over = False
    try:
        with deferred():
            tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}{_PARTIAL}", dir=path.parent))
            # mkdtemp creates 0700; results are ordinary files that follow the user's umask
            os.chmod(tmp, 0o777 & ~_current_umask())
        _raise_if_interrupted()
        yield tmp
        _write_marker(tmp)
        _raise_if_interrupted()
        if _staging is not None and not immediate:
            _staging.append(_Staged(tmp, path, force, inputs))
            handed_over = True
            return
        with deferred():
            _place(tmp, path, force, inputs)
            handed_over = True
    finally:
        # Until it is handed over, tmp holds only what this block wrote.
        if not handed_over and tmp is not None:
            _remove_partial(tmp)


def _raise_if_interrupted() -> None:
    sig = received()
    if sig is not None:
        raise Interrupted(sig)


def _remove_partial(tmp: Path) -> None:
    with deferred():
        shutil.rmtree(tmp, ignore_errors=True)


def _place(tmp: Path, path: Path, force: bool, inputs: tuple[Any, ...]) -> None:
    """Move the finished ``tmp`` to ``path`` (atomically), then delete the results it replaced."""
    check_output_dir(path, force, inputs=inputs)
    if not (path.exists() and any(path.iterdir())):
        # absent, or an empty directory: rename replaces it in one step
        tmp.rename(path)
        return
    if _exchange(tmp, path):
        # tmp now holds the old results: delete them by their manifest, never recursively
        _delete_by_manifest(tmp)
        return
    # no atomic exchange here (e.g. not Linux, or a file system without it): two renames,
    # undoing the first if the second fails so that --out is never left missing
    old = Path(tempfile.mkdtemp(prefix=f".{path.name}.nhms-old-", dir=path.parent))
    os.rmdir(old)
    path.rename(old)
    try:
        tmp.rename(path)
    except BaseException:
        old.rename(path)
        raise
    _delete_by_manifest(old)


@dataclass(frozen=True)
class _Staged:
    tmp: Path
    path: Path
    force: bool
    inputs: tuple[Any, ...]


_staging: list[_Staged] | None = None


class StagedOutputs:
    """Finished results waiting to be moved into place; see :func:`staged_outputs`."""

    def __init__(self, items: list[_Staged]) -> None:
        self._items = items

    def __len__(self) -> int:
        return len(self._items)

    def commit(self) -> list[Path]:
        """Move every staged result into place; returns their paths.

        Raises :class:`~nhms_env._interrupts.Interrupted` instead, and removes them all, if the
        command line's interrupt guard has recorded a signal (even one a library swallowed).
        """
        placed: list[Path] = []
        with deferred():
            try:
                _raise_if_interrupted()
                while self._items:
                    item = self._items[0]
                    _place(item.tmp, item.path, item.force, item.inputs)
                    self._items.pop(0)
                    placed.append(item.path)
            finally:
                self.discard()
        return placed

    def discard(self) -> None:
        """Remove every staged result that has not been placed; ``--out`` stays as it was."""
        with deferred():
            while self._items:
                _remove_partial(self._items.pop().tmp)


@contextmanager
def staged_outputs() -> Iterator[StagedOutputs]:
    """Hold the results of every :func:`output_dir` block finished inside until ``commit()``.

    The command line runs each command inside this block so that nothing reaches ``--out``
    before the command has printed its last line and no interrupt has been received: the
    results are then placed as the very last step. If the block ends with an exception (an
    interrupt or an error), every staged result is removed, so a command that fails leaves
    ``--out`` as it was.
    """
    global _staging
    if _staging is not None:
        raise RuntimeError("staged_outputs() blocks do not nest")
    items: list[_Staged] = []
    staged = StagedOutputs(items)
    _staging = items
    try:
        yield staged
    finally:
        _staging = None
        staged.discard()


def _json_safe(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if hasattr(v, "tolist") and not isinstance(v, str | bytes):
        # numpy scalars and arrays (an array's .item() fails for more than one element)
        return _json_safe(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented, standard JSON.

    Non-finite numbers have no JSON literal: NaN is written as ``null`` and an infinity as
    the string ``"inf"`` or ``"-inf"``; every other value is written as is.
    """
    path.write_text(json.dumps(_json_safe(data), indent=2, allow_nan=False) + "\n")
