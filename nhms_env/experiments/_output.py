"""Results directories that never lose a user's data and are never left half-written.

One mechanism (docs/safety.md): a command writes into a hidden sibling of ``--out``, adds a
manifest of what it wrote (:data:`MARKER`: size and SHA-256 of every file) and renames the
sibling into place. An existing ``--out`` is replaced (``force``) only if :func:`verify` finds
exactly the files its manifest lists, unchanged, in directories nhms may delete from; the
swap is atomic and the old results are then deleted file by file from their manifest. Inside
:func:`staged_outputs` every finished directory waits until ``commit()``, which places them
and then removes what they supersede (``consumes``: a benchmark's checkpoint), all in one
section an interrupt cannot cut. Anything else (an error, an interrupt) removes only the
hidden sibling: ``--out`` and the superseded directories stay as they were.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import math
import os
import re
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path, PurePosixPath
from typing import Any

from .._interrupts import Interrupted, deferred, received

__all__ = ["MARKER", "OutputExistsError", "StagedOutputs", "check_name", "check_output_dir"]
__all__ += ["output_dir", "read_json", "remove", "staged_outputs", "verify", "write_json"]

#: Name of the manifest nhms writes into every results directory.
MARKER = ".nhms-output.json"
_FORMAT = "nhms-output"
_PARTIAL = ".nhms-partial-"
_JSON_LIMIT = 16 << 20  # bytes; nhms's manifests and indexes are a few KiB
_SHA256 = re.compile(r"[0-9a-f]{64}")


class OutputExistsError(ValueError):
    """The output directory already holds results and ``force`` was not given."""


def read_json(path: Path, label: str) -> Any:
    """A JSON file nhms wrote; anything else (too large, a key twice, NaN, nested beyond
    Python's recursion limit, not UTF-8) is a ValueError naming ``label``."""

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        if len({k for k, _ in items}) < len(items):
            raise ValueError("a key appears twice")
        return dict(items)

    def constant(name: str) -> Any:
        raise ValueError(f"{name} is not JSON")

    try:
        with open(path, "rb") as f:
            text = f.read(_JSON_LIMIT + 1)
        if len(text) > _JSON_LIMIT:
            raise ValueError(f"larger than {_JSON_LIMIT >> 20} MiB")
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)
    except (OSError, ValueError, RecursionError) as exc:
        why = " ".join(str(exc).split())[:120]
        raise ValueError(f"{label} has an unreadable or foreign {path.name} ({why})") from None


def _entry(rel: Any, meta: Any) -> bool:
    parts = PurePosixPath(rel).parts if isinstance(rel, str) else ("..",)
    return (
        bool(parts)
        and rel != MARKER
        and not rel.startswith("/")
        and ".." not in parts
        and isinstance(meta, dict)
        and type(meta.get("size")) is int
        and meta["size"] >= 0
        and isinstance(meta.get("sha256"), str)
        and _SHA256.fullmatch(meta["sha256"]) is not None
    )


def _manifest(path: Path, label: str) -> dict[str, dict[str, Any]]:
    marker = path / MARKER
    if marker.is_symlink() or not marker.is_file():
        raise ValueError(
            f"{label} holds files that nhms did not write (it has no {MARKER}); nhms only "
            "replaces results it wrote itself: move them away or choose another directory"
        )
    data = read_json(marker, label)
    files = data.get("files") if isinstance(data, dict) else None
    if not (
        isinstance(files, dict)
        and data.get("format") == _FORMAT
        and all(_entry(k, v) for k, v in files.items())
    ):
        raise ValueError(f"{label} has an unreadable or foreign {MARKER}; nhms will not replace it")
    return files


def _digest(name: str | Path, dir_fd: int | None = None) -> tuple[int, str] | None:
    """(size, SHA-256) of a regular file, without following a link; None for anything else."""
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK, dir_fd=dir_fd)
    except OSError:
        return None
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        h = hashlib.sha256()
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
        return f.tell(), h.hexdigest()


def verify(path: Path, label: str, deletable: bool = True) -> dict[str, dict[str, Any]]:
    """``path``'s manifest, if every entry under it is exactly what nhms wrote there.

    With ``deletable``, every directory must also let this user delete its files (checked
    before any work, so that a replacement is all or nothing). Else a ValueError naming
    ``label`` and the first offending entries.
    """
    files = _manifest(path, label)
    dirs = {p.as_posix() for rel in files for p in PurePosixPath(rel).parents}
    foreign: list[str] = []
    for dirpath, dirnames, filenames in os.walk(path):
        base = Path(dirpath)
        if deletable and not os.access(base, os.W_OK | os.X_OK):
            rel = base.relative_to(path).as_posix()
            raise ValueError(
                f"{label} cannot be replaced: its directory {rel!r} is not writable, so the old "
                "results could not be deleted; make it writable or choose another directory"
            )
        for name in dirnames + filenames:
            p = base / name
            rel = p.relative_to(path).as_posix()
            if p.is_symlink():
                foreign.append(f"{rel} (a symbolic link)")
            elif p.is_dir():
                foreign += [] if rel in dirs else [f"{rel}/"]
            elif rel != MARKER and rel not in files:
                foreign.append(rel)
            elif rel != MARKER and _digest(p) != (files[rel]["size"], files[rel]["sha256"]):
                foreign.append(f"{rel} (changed since nhms wrote it)")
    if foreign:
        shown = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5 else "")
        raise ValueError(
            f"{label} holds entries that nhms did not write: {shown}; nhms only replaces "
            "results it wrote itself: move them away or choose another directory"
        )
    return files


def _name_max(directory: Path) -> int:
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def check_name(path: Path, label: str) -> None:
    """Refuse a name longer than its file system allows (before any work, not after)."""
    size, limit = len(os.fsencode(path.name)), _name_max(path.parent)
    if size > limit:
        raise ValueError(f"{label} has a {size}-byte name; its file system allows {limit}")


def _refuse_special(label: str, path: Path, inputs: Iterable[Any]) -> None:
    """Directories that are never replaced, whatever ``force`` says."""
    if path == Path(path.anchor):
        raise ValueError(f"{label} is the file-system root; choose a new directory")
    for what, d in (("current", Path.cwd()), ("home", Path.home())):
        d = d.resolve()
        if d.is_relative_to(path):
            rel = f"the {what} directory" if d == path else f"an ancestor of the {what} directory"
            raise ValueError(f"{label} is {rel}; choose a new directory for the results")
    for item in inputs:
        if Path(item).expanduser().resolve().is_relative_to(path):
            raise ValueError(f"{label} holds the input {str(item)!r}; choose another directory")


def check_output_dir(
    out: str | os.PathLike[str],
    force: bool = False,
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Check an output directory before any work; returns its absolute path.

    ``out`` must be absent or empty, or (with ``force``) hold exactly the results nhms wrote
    there (:func:`verify`). Refused whatever ``force`` says: an empty path, a symbolic link,
    the file-system root, the current or home directory or an ancestor of them, a directory
    holding one of ``inputs``, a name too long for the file system, a missing or read-only
    parent. Raises :class:`OutputExistsError` (existing results without ``force``) or
    ValueError, each naming ``--out``.
    """
    if not isinstance(out, str | os.PathLike):
        raise ValueError(f"--out must be a directory path, got {type(out).__name__}")
    text = os.fspath(out)
    if not isinstance(text, str) or not text.strip():
        raise ValueError("--out must name a directory, got an empty path")
    label = f"--out {text!r}"
    given = Path(os.path.abspath(Path(text).expanduser()))
    check_name(given, label)
    if given.is_symlink():
        raise ValueError(
            f"{label} is a symbolic link (to {os.readlink(given)!r}); nhms writes only into a "
            "real directory: give the link's target or a new directory"
        )
    path = given.parent.resolve() / given.name if given.name else given.resolve()
    _refuse_special(label, path, inputs)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{label} exists and is not a directory")
    if path.exists() and any(path.iterdir()):
        if not force:
            raise OutputExistsError(f"{label} already holds results; pass --force to replace them")
        verify(path, label)
    parent = path.parent
    if not parent.is_dir():
        raise ValueError(f"{label} cannot be created: the parent {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{label} cannot be created: the parent {str(parent)!r} is not writable")
    return path


def _sibling(path: Path) -> Path:
    """A new hidden directory beside ``path``, its name cut to fit the file system."""
    name, room = path.name, _name_max(path.parent) - len(_PARTIAL) - 9  # 8 random + "."
    while len(os.fsencode(name)) > room:
        name = name[:-1]
    return Path(tempfile.mkdtemp(prefix=f".{name}{_PARTIAL}", dir=path.parent))


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two directory entries (Linux renameat2); False if unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(-100, os.fsencode(a), -100, os.fsencode(b), 2) == 0:  # AT_FDCWD, RENAME_EXCHANGE
        return True
    err = ctypes.get_errno()
    if err in (38, 22, 95):  # ENOSYS, EINVAL, ENOTSUP: not on this kernel or file system
        return False
    raise OSError(err, os.strerror(err), str(b))


def _delete_by_manifest(root: Path) -> None:
    """Delete the files ``root``'s manifest lists, each only if it is still what nhms wrote
    (checked through directory descriptors that follow no link), then the emptied
    directories; anything else stays, with a warning."""
    try:
        files = _manifest(root, "")
    except ValueError:
        files = {}
    for dirpath, _, filenames, fd in os.fwalk(root, follow_symlinks=False):
        rel_dir = PurePosixPath(Path(dirpath).relative_to(root).as_posix())
        for name in filenames:
            meta = files.get((rel_dir / name).as_posix())
            if meta is not None and _digest(name, fd) == (meta["size"], meta["sha256"]):
                with contextlib.suppress(OSError):
                    os.unlink(name, dir_fd=fd)
    with contextlib.suppress(OSError):
        (root / MARKER).unlink()
    for dirpath, *_ in sorted(os.fwalk(root, follow_symlinks=False), key=lambda w: -len(w[0])):
        with contextlib.suppress(OSError):
            os.rmdir(dirpath)
    if root.exists():
        warnings.warn(f"{str(root)!r} was left in place: it holds entries nhms did not write",
                      RuntimeWarning, stacklevel=3)  # fmt: skip


def remove(path: Path) -> None:
    """Remove a results directory nhms wrote: first renamed aside in one step (so it is
    whole or gone at every moment), then deleted by its manifest. Interrupts wait."""
    with deferred():
        if path.is_dir() and not path.is_symlink():
            aside = _sibling(path)
            os.rename(path, aside)  # replaces the empty directory just made
            _delete_by_manifest(aside)


@dataclass(frozen=True)
class _Staged:
    tmp: Path
    path: Path
    force: bool
    inputs: tuple[Any, ...]
    consumes: tuple[Path, ...]

    def place(self) -> None:
        """Move ``tmp`` to ``path`` atomically (raising only before that), then delete the
        results it replaced and remove the directories it supersedes."""
        check_output_dir(self.path, self.force, inputs=self.inputs)
        old = None
        if not (self.path.exists() and any(self.path.iterdir())):
            os.rename(self.tmp, self.path)  # absent or empty: one step
        elif _exchange(self.tmp, self.path):
            old = self.tmp  # it holds the old results now
        else:  # no atomic exchange here: two renames, the first undone if the second fails
            old = _sibling(self.path)
            os.rmdir(old)
            self.path.rename(old)
            try:
                self.tmp.rename(self.path)
            except BaseException:
                old.rename(self.path)
                raise
        try:
            if old is not None:
                _delete_by_manifest(old)
            for p in self.consumes:
                remove(p)
        except OSError as exc:  # the results are in place: report what is left, not fail
            warnings.warn(f"the results are in place, but {exc}", RuntimeWarning, stacklevel=2)


_staging: list[_Staged] | None = None


def _raise_if_interrupted() -> None:
    if received() is not None:
        raise Interrupted(received() or 2)


def _write_marker(tmp: Path) -> None:
    from importlib import metadata

    files = {}
    for p in sorted(tmp.rglob("*")):
        if p.is_symlink() or (not p.is_file() and not p.is_dir()):
            raise RuntimeError(f"nhms wrote {str(p)!r}, which is not a regular file")
        if p.is_file():
            size, digest = _digest(p) or (0, "")
            files[p.relative_to(tmp).as_posix()] = {"size": size, "sha256": digest}
    try:
        version = metadata.version("nhms")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        version = "unknown"
    now = datetime.now(UTC).isoformat(timespec="seconds")
    data = {"format": _FORMAT, "nhms": version, "written_utc": now, "files": files}
    (tmp / MARKER).write_text(json.dumps(data, indent=1) + "\n")


@contextmanager
def output_dir(
    out: str | os.PathLike[str],
    force: bool = False,
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    immediate: bool = False,
    consumes: Iterable[Path] = (),
) -> Iterator[Path]:
    """Yield a hidden temporary directory that becomes ``out`` when the block succeeds.

    ``out``, ``force`` and ``inputs`` are checked by :func:`check_output_dir` before the block
    and again just before the swap. Inside :func:`staged_outputs` the finished directory waits
    for ``commit()`` unless ``immediate`` (recovery data that must outlive the error ending
    the command). Once it is in place, the nhms directories ``consumes`` are removed
    (:func:`remove`). An exception or interrupt removes the temporary directory only.
    """
    inputs = tuple(inputs)
    path = check_output_dir(out, force, inputs=inputs)
    tmp: Path | None = None
    try:
        with deferred():
            tmp = _sibling(path)
            mask = os.umask(0)  # mkdtemp creates 0700; results follow the user's umask
            os.umask(mask)
            os.chmod(tmp, 0o777 & ~mask)
        _raise_if_interrupted()
        yield tmp
        _write_marker(tmp)
        _raise_if_interrupted()
        item = _Staged(tmp, path, force, inputs, tuple(consumes))
        if _staging is not None and not immediate:
            _staging.append(item)
            tmp = None
            return
        with deferred():
            item.place()
            tmp = None
    finally:
        if tmp is not None:  # not handed over: it holds only what this block wrote
            with deferred():
                shutil.rmtree(tmp, ignore_errors=True)


class StagedOutputs:
    """Finished results waiting to be moved into place; see :func:`staged_outputs`."""

    def __init__(self, items: list[_Staged]) -> None:
        self._items = items

    def __len__(self) -> int:
        return len(self._items)

    def commit(self) -> list[Path]:
        """Place every staged result (the guard's recorded signal raises instead)."""
        with deferred():
            try:
                _raise_if_interrupted()
                placed = []
                while self._items:
                    self._items[0].place()
                    placed.append(self._items.pop(0).path)
                return placed
            finally:
                self.discard()

    def discard(self) -> None:
        """Remove every staged result not yet placed; ``--out`` stays as it was."""
        with deferred():
            while self._items:
                shutil.rmtree(self._items.pop().tmp, ignore_errors=True)


@contextmanager
def staged_outputs() -> Iterator[StagedOutputs]:
    """Hold the results of every :func:`output_dir` block inside until ``commit()``; an
    exception out of the block discards them (``--out`` as it was)."""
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
    if hasattr(v, "tolist") and not isinstance(v, str | bytes):  # numpy scalars and arrays
        return _json_safe(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON: NaN as ``null``, infinities as ``"inf"``/``"-inf"``."""
    path.write_text(json.dumps(_json_safe(data), indent=2, allow_nan=False) + "\n")
