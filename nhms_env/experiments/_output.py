"""Results directories that never lose a user's data and are never left half-written.

One mechanism (docs/safety.md): a command writes into a hidden sibling of ``--out``, adds a
manifest (:data:`MARKER`: size and SHA-256 of every file) and renames it into place. An
existing ``--out`` is replaced (``force``) only if :func:`verify` finds exactly what its
manifest lists, in directories this user may delete from; the swap is atomic, and the old
results are then deleted file by file from their manifest. Inside :func:`staged_outputs`
finished directories wait for ``commit()``, which places them and then removes what they
supersede (``consumes``: a benchmark's checkpoint), in one section no interrupt cuts. An error
or an interrupt removes only the hidden sibling.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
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
from ._json import write_json

__all__ = ["MARKER", "OutputExistsError", "StagedOutputs", "check_name", "check_output_dir"]
__all__ += ["nhms_version", "output_dir", "read_json", "remove", "staged_outputs", "verify"]
__all__ += ["write_json"]

#: Name of the manifest nhms writes into every results directory.
MARKER = ".nhms-output.json"
_FORMAT, _PARTIAL, _JSON_LIMIT = "nhms-output", ".nhms-partial-", 16 << 20  # bytes


class OutputExistsError(ValueError):
    """The output directory already holds results and ``force`` was not given."""


def read_json(path: Path, label: str) -> Any:
    """A JSON file nhms wrote; anything else (over 16 MiB, a key twice, NaN, nested beyond the
    recursion limit, not UTF-8, unreadable) is a ValueError naming ``label``."""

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
            raise ValueError("larger than 16 MiB")
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)
    except (OSError, ValueError, RecursionError) as exc:
        why = " ".join(str(exc).split())[:120]
        raise ValueError(f"{label} has an unreadable or foreign {path.name} ({why})") from None


def _entry(rel: Any, meta: Any) -> bool:
    parts = PurePosixPath(rel).parts if isinstance(rel, str) else ("..",)
    size, digest = (meta.get("size"), meta.get("sha256")) if isinstance(meta, dict) else (0, 0)
    return (
        bool(parts) and rel != MARKER and not rel.startswith("/") and ".." not in parts
        and type(size) is int and size >= 0
        and isinstance(digest, str) and re.fullmatch("[0-9a-f]{64}", digest) is not None
    )  # fmt: skip


def _manifest(path: Path, label: str) -> dict[str, dict[str, Any]]:
    if (path / MARKER).is_symlink() or not (path / MARKER).is_file():
        raise ValueError(
            f"{label} holds files that nhms did not write (it has no {MARKER}); nhms only "
            "replaces results it wrote itself: move them away or choose another directory"
        )
    data = read_json(path / MARKER, label)
    files = data.get("files") if isinstance(data, dict) else None
    if not (isinstance(files, dict) and data.get("format") == _FORMAT):
        raise ValueError(f"{label} has an unreadable or foreign {MARKER}; nhms will not replace it")
    if not all(_entry(k, v) for k, v in files.items()):
        raise ValueError(f"{label} has an unreadable or foreign {MARKER}; nhms will not replace it")
    return files


def _digest(name: str | Path, dir_fd: int | None = None) -> tuple[int, str] | None:
    """(size, SHA-256) of a regular file, following no final link; None for anything else."""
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


def _same(got: tuple[int, str] | None, meta: dict[str, Any] | None) -> bool:
    return meta is not None and got == (meta["size"], meta["sha256"])


def verify(path: Path, label: str) -> dict[str, dict[str, Any]]:
    """``path``'s manifest, if every entry under it is exactly what nhms wrote there and every
    directory lets this user delete from it; else a ValueError naming ``label``."""
    files = _manifest(path, label)
    dirs = {p.as_posix() for rel in files for p in PurePosixPath(rel).parents}
    foreign: list[str] = []
    for dirpath, dirnames, filenames in os.walk(path):
        base = Path(dirpath)
        if not os.access(base, os.W_OK | os.X_OK):  # checked now: a replacement is all or none
            raise ValueError(
                f"{label} cannot be replaced: its directory {str(base.relative_to(path))!r} is "
                "not writable, so the old results could not be deleted; make it writable"
            )
        for name in dirnames + filenames:
            p, rel = base / name, (base / name).relative_to(path).as_posix()
            if p.is_symlink():
                foreign.append(f"{rel} (a symbolic link)")
            elif p.is_dir():
                foreign += [] if rel in dirs else [f"{rel}/"]
            elif rel not in files and rel != MARKER:
                foreign.append(rel)
            elif rel != MARKER and not _same(_digest(p), files[rel]):
                foreign.append(f"{rel} (changed since nhms wrote it)")
    if foreign:
        raise ValueError(
            f"{label} holds entries that nhms did not write: {', '.join(foreign[:5])}"
            f"{' ...' if len(foreign) > 5 else ''}; nhms only replaces results it wrote "
            "itself: move them away or choose another directory"
        )
    return files


def _name_max(directory: Path) -> int:
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def check_name(path: Path, label: str) -> None:
    """Refuse a name longer than its file system allows (before any work, not after it)."""
    size, limit = len(os.fsencode(path.name)), _name_max(path.parent)
    if size > limit:
        raise ValueError(f"{label} has a {size}-byte name; its file system allows {limit}")


def check_output_dir(
    out: str | os.PathLike[str],
    force: bool = False,
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Check an output directory before any work; returns its absolute path.

    ``out`` must be absent or empty, or with ``force`` hold exactly what nhms wrote there
    (:func:`verify`). Refused whatever ``force`` says: an empty path, a symbolic link, the
    root, the current or home directory or an ancestor of them, a directory holding one of
    ``inputs``, a name too long, a missing or read-only parent. Raises
    :class:`OutputExistsError` (results there, no ``force``) or ValueError, naming ``--out``.
    """
    if not isinstance(out, str | os.PathLike) or not isinstance(os.fspath(out), str):
        raise ValueError(f"--out must be a directory path, got {type(out).__name__}")
    if not os.fspath(out).strip():
        raise ValueError("--out must name a directory, got an empty path")
    label, given = f"--out {os.fspath(out)!r}", Path(os.path.abspath(Path(out).expanduser()))
    check_name(given, label)
    if given.is_symlink():
        raise ValueError(
            f"{label} is a symbolic link (to {os.readlink(given)!r}); nhms writes only into a "
            "real directory: give the link's target or a new directory"
        )
    path = given.parent.resolve() / given.name if given.name else given.resolve()
    if path == Path(path.anchor):
        raise ValueError(f"{label} is the file-system root; choose a new directory")
    for what, d in (("current", Path.cwd().resolve()), ("home", Path.home().resolve())):
        if d.is_relative_to(path):
            rel = f"the {what} directory" if d == path else f"an ancestor of the {what} directory"
            raise ValueError(f"{label} is {rel}; choose a new directory for the results")
    for item in inputs:
        if Path(item).expanduser().resolve().is_relative_to(path):
            raise ValueError(f"{label} holds the input {str(item)!r}; choose another directory")
    if path.exists() and not path.is_dir():
        raise ValueError(f"{label} exists and is not a directory")
    if path.exists() and any(path.iterdir()):
        if not force:
            raise OutputExistsError(f"{label} already holds results; pass --force to replace them")
        verify(path, label)
    if not path.parent.is_dir() or not os.access(path.parent, os.W_OK | os.X_OK):
        why = "does not exist" if not path.parent.is_dir() else "is not writable"
        raise ValueError(f"{label} cannot be created: the parent {str(path.parent)!r} {why}")
    return path


def _sibling(path: Path) -> Path:
    """A new hidden directory beside ``path``, its name cut to fit the file system."""
    name, room = path.name, _name_max(path.parent) - len(_PARTIAL) - 9  # "." + 8 random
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
    if (err := ctypes.get_errno()) in (38, 22, 95):  # ENOSYS, EINVAL, ENOTSUP: unsupported
        return False
    raise OSError(err, os.strerror(err), str(b))


def _delete_by_manifest(root: Path) -> None:
    """Delete the files ``root``'s manifest lists, each only if still what nhms wrote (read
    through directory descriptors that follow no link), then the emptied directories;
    anything else stays, with a warning."""
    with contextlib.suppress(ValueError):
        files = _manifest(root, "")
        for dirpath, _, filenames, fd in os.fwalk(root, follow_symlinks=False):
            for name in filenames:
                rel = (PurePosixPath(Path(dirpath).relative_to(root).as_posix()) / name).as_posix()
                if _same(_digest(name, fd), files.get(rel)):
                    with contextlib.suppress(OSError):
                        os.unlink(name, dir_fd=fd)
    with contextlib.suppress(OSError):
        (root / MARKER).unlink()
    for dirpath, *_ in sorted(os.fwalk(root, follow_symlinks=False), key=lambda w: -len(w[0])):
        with contextlib.suppress(OSError):
            os.rmdir(dirpath)
    if root.exists():
        msg = f"{str(root)!r} was left in place: it holds entries nhms did not write"
        warnings.warn(msg, RuntimeWarning, stacklevel=3)


def remove(path: Path) -> None:
    """Remove a directory nhms wrote: renamed aside in one step (whole or gone at every
    moment), then deleted by its manifest; interrupts wait."""
    with deferred():
        if path.is_dir() and not path.is_symlink():
            aside = _sibling(path)
            os.rename(path, aside)  # onto the empty directory just made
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
        except OSError as exc:  # the results are in place: say what is left, do not fail
            warnings.warn(f"the results are in place, but {exc}", RuntimeWarning, stacklevel=2)


_staging: list[_Staged] | None = None


def _raise_if_interrupted() -> None:
    if (sig := received()) is not None:
        raise Interrupted(sig)


def nhms_version() -> str:
    """The installed nhms version, recorded in every manifest and checkpoint."""
    from importlib import metadata

    try:
        return metadata.version("nhms")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def _write_marker(tmp: Path) -> None:
    files = {}
    for p in sorted(tmp.rglob("*")):
        if p.is_symlink() or not (p.is_file() or p.is_dir()):  # pragma: no cover
            raise RuntimeError(f"nhms wrote {str(p)!r}, which is not a regular file")
        if p.is_file():
            size, digest = _digest(p) or (0, "")
            files[p.relative_to(tmp).as_posix()] = {"size": size, "sha256": digest}
    now = datetime.now(UTC).isoformat(timespec="seconds")
    data = {"format": _FORMAT, "nhms": nhms_version(), "written_utc": now, "files": files}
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

    ``out``, ``force``, ``inputs``: as :func:`check_output_dir`, run before the block and
    again before the swap. Inside :func:`staged_outputs` the result waits for ``commit()``
    unless ``immediate`` (recovery data that must outlive the error ending the command).
    Once it is in place, the nhms directories ``consumes`` are removed (:func:`remove`). An
    exception or interrupt removes the temporary directory and nothing else.
    """
    inputs = tuple(inputs)
    path = check_output_dir(out, force, inputs=inputs)
    tmp: Path | None = None
    try:
        with deferred():
            tmp = _sibling(path)
            os.umask(mask := os.umask(0))  # mkdtemp makes 0700; results follow the umask
            os.chmod(tmp, 0o777 & ~mask)
        _raise_if_interrupted()
        yield tmp
        _write_marker(tmp)
        _raise_if_interrupted()
        item = _Staged(tmp, path, force, inputs, tuple(consumes))
        with deferred():
            if _staging is not None and not immediate:
                _staging.append(item)
            else:
                item.place()
            tmp = None  # handed over
    finally:
        if tmp is not None:  # it holds only what this block wrote
            with deferred():
                shutil.rmtree(tmp, ignore_errors=True)


class StagedOutputs:
    """Finished results waiting to be moved into place; see :func:`staged_outputs`."""

    def __init__(self, items: list[_Staged]) -> None:
        self._items = items

    def commit(self) -> list[Path]:
        """Place every staged result; a signal the guard recorded raises instead."""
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
    staged, _staging = StagedOutputs(items), items
    try:
        yield staged
    finally:
        _staging = None
        staged.discard()
