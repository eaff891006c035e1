"""Results directories that never lose a user's data and are never left half-written.

A command writes into a hidden sibling of ``--out``, adds a manifest (:data:`MARKER`: size and
SHA-256 of every file) and renames it into place, or with :func:`staged_outputs` waits for
``commit()``. A directory is replaced or deleted only if :func:`verify` finds exactly what its
manifest lists (docs/safety.md).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from .._interrupts import deferred, raise_if_received
from ._json import write_json

__all__ = ["MARKER", "OutputExistsError", "StagedOutputs", "check_name", "check_output_dir"]
__all__ += ["nhms_version", "output_dir", "read_json", "remove", "staged_outputs", "verify"]
__all__ += ["write_json"]

#: Name of the manifest nhms writes into every results directory.
MARKER = ".nhms-output.json"
_FORMAT, _JSON_LIMIT = "nhms-output", 16 << 20  # bytes


class OutputExistsError(ValueError):
    """The output directory already holds results and ``force`` was not given."""


def read_json(path: Path, label: str) -> Any:
    """A JSON file nhms wrote; anything else (over 16 MiB, a key twice, NaN, nested beyond the
    recursion limit, not UTF-8, unreadable) is a ValueError naming ``label``."""

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        if len(d := dict(items)) < len(items):
            raise ValueError("a key appears twice")
        return d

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


def _digest(path: Path) -> dict[str, Any] | bool:
    """Size and SHA-256 of a regular file, following no link; False for anything else."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)  # no wait on a FIFO
    except OSError:
        return False
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return False
        return {"sha256": hashlib.file_digest(f, "sha256").hexdigest(), "size": f.tell()}


def _scan(root: Path) -> dict[str, Any]:
    """Each entry under ``root``: :func:`_digest` of a file, None for a directory."""
    found = {}
    for base, dirnames, filenames in os.walk(root):
        for p in (Path(base, name) for name in dirnames + filenames):
            real_dir = p.is_dir() and not p.is_symlink()
            found[p.relative_to(root).as_posix()] = None if real_dir else _digest(p)
    return found


def verify(path: Path, label: str) -> dict[str, Any]:
    """Each file under ``path`` (:func:`_scan`) if all are exactly what its manifest lists and
    every directory lets this user delete from it; else a ValueError naming ``label``."""
    if not (path / MARKER).is_file():
        raise ValueError(
            f"{label} holds files that nhms did not write (it has no {MARKER}); nhms only "
            "replaces results it wrote itself: move them away or choose another directory"
        )
    data = read_json(path / MARKER, label)
    listed = data.get("files") if isinstance(data, dict) and data.get("format") == _FORMAT else 0
    # each entry a plain relative path, so that none can name anything outside ``path``
    if not isinstance(listed, dict) or any(
        {"", ".", ".."} & set(rel.split("/")) or not isinstance(v, dict)
        for rel, v in listed.items()
    ):
        raise ValueError(f"{label} has an unreadable or foreign {MARKER}; nhms will not replace it")
    found = _scan(path)
    for d in [".", *(rel for rel, v in found.items() if v is None)]:  # now: all or nothing
        if not os.access(path / d, os.W_OK | os.X_OK):
            raise ValueError(
                f"{label} cannot be replaced: its directory {d!r} is not writable, so the old "
                "results could not be deleted; make it writable"
            )
    expected = {p.as_posix(): None for rel in listed for p in PurePosixPath(rel).parents}
    expected |= listed | {MARKER: found.get(MARKER)}
    if foreign := [rel for rel, v in found.items() if v is False or expected.get(rel, ...) != v]:
        raise ValueError(
            f"{label} holds entries that nhms did not write or that changed since: "
            f"{', '.join(foreign[:5])}{' ...' if len(foreign) > 5 else ''}; nhms only replaces "
            "results it wrote itself: move them away or choose another directory"
        )
    return found


def check_name(path: Path, label: str) -> None:
    """Refuse a name longer than its file system allows (before any work, not after it)."""
    try:
        limit = os.pathconf(path.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    if (size := len(os.fsencode(path.name))) > limit:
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
    """A new empty hidden directory beside ``path`` (its name short: it always fits)."""
    return Path(tempfile.mkdtemp(prefix=".nhms-partial-", dir=path.parent))


def _delete(root: Path) -> None:
    """Delete ``root`` if it is empty or :func:`verify` finds what nhms wrote; else warn."""
    try:
        if any(root.iterdir()):
            verify(root, repr(str(root)))
            shutil.rmtree(root)  # follows no link
        else:
            root.rmdir()
    except ValueError as exc:
        warnings.warn(f"{str(root)!r} was left in place: {exc}", RuntimeWarning, stacklevel=3)


def remove(path: Path) -> None:
    """Remove a directory nhms wrote: renamed aside in one step (whole or gone at every
    moment), then deleted (:func:`_delete`); interrupts wait."""
    with deferred():
        if path.is_dir() and not path.is_symlink():
            aside = _sibling(path)
            os.rename(path, aside)  # onto the empty directory just made
            _delete(aside)


@dataclass(frozen=True)
class _Staged:
    tmp: Path
    path: Path
    force: bool
    inputs: tuple[Any, ...]
    consumes: tuple[Path, ...]

    def place(self) -> None:
        """Rename ``tmp`` to ``path`` (raising only before that, ``path`` as it was), then
        delete the results it replaced and remove the directories it supersedes."""
        check_output_dir(self.path, self.force, inputs=self.inputs)
        old, there = _sibling(self.path), self.path.exists()
        try:
            if there:  # the results just verified, or an empty directory: set aside whole
                os.rename(self.path, old)
            os.rename(self.tmp, self.path)
        except BaseException:
            if there and not self.path.exists():
                os.rename(old, self.path)
            else:
                old.rmdir()
            raise
        try:
            _delete(old)
            for p in self.consumes:
                remove(p)
        except OSError as exc:  # the results are in place: say what is left, do not fail
            warnings.warn(f"the results are in place, but {exc}", RuntimeWarning, stacklevel=2)


def nhms_version() -> str:
    """The installed nhms version, recorded in every manifest and checkpoint."""
    from importlib import metadata

    try:
        return metadata.version("nhms")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


class StagedOutputs(list[_Staged]):
    """Finished results waiting to be moved into place; see :func:`staged_outputs`."""

    def commit(self) -> None:
        """Place every staged result; a signal the guard recorded raises instead."""
        with deferred():
            raise_if_received()
            while self:
                self[0].place()
                del self[0]


_staging: StagedOutputs | None = None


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
    again before the rename. Inside :func:`staged_outputs` the result waits for ``commit()``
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
        raise_if_received()
        yield tmp
        files = {rel: v for rel, v in _scan(tmp).items() if v}  # the regular files
        manifest = {"format": _FORMAT, "nhms": nhms_version(), "files": files}
        (tmp / MARKER).write_text(json.dumps(manifest, indent=1) + "\n")
        raise_if_received()
        with deferred():
            item = _Staged(tmp, path, force, inputs, tuple(consumes))
            if _staging is None or immediate:
                item.place()
            else:
                _staging.append(item)
            tmp = None  # handed over
    finally:
        if tmp is not None:  # it holds only what this block wrote
            with deferred():
                shutil.rmtree(tmp, ignore_errors=True)


@contextmanager
def staged_outputs() -> Iterator[StagedOutputs]:
    """Hold the results of every :func:`output_dir` block inside until ``commit()``; an
    exception out of the block discards them (``--out`` as it was)."""
    global _staging
    if _staging is not None:
        raise RuntimeError("staged_outputs() blocks do not nest")
    staged = _staging = StagedOutputs()
    try:
        yield staged
    finally:
        _staging = None
        with deferred():
            for item in staged:
                shutil.rmtree(item.tmp, ignore_errors=True)
