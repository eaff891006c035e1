"""Results directories that never lose a user's data and are never left half-written: written
into a hidden sibling of ``--out`` with a manifest (:data:`MARKER`: size and SHA-256 of every
file), renamed into place (inside :func:`staged_outputs`, at ``commit()``), and replaced or
deleted only if :func:`verify` finds exactly what the manifest lists (docs/safety.md)."""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import tempfile
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path, PurePosixPath
from typing import Any

from _nhms_launcher import deferred, raise_if_received

from ._json import read_json, write_json

__all__ = ["MARKER", "OutputExistsError", "StagedOutputs", "check_name", "check_output_dir"]
__all__ += ["nhms_version", "output_dir", "read_json", "staged_outputs", "swap", "verify"]
__all__ += ["write_json"]

#: Name of the manifest nhms writes into every results directory.
MARKER = ".nhms-output.json"
_FORMAT, _READ = "nhms-output", os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK  # no wait on a FIFO
_PathArg = str | os.PathLike[str]


class OutputExistsError(ValueError):
    """The output directory already holds results and ``force`` was not given."""


def _scan(root: Path) -> dict[str, Any]:
    """Each entry under ``root``: None for a directory, size and SHA-256 for a regular file
    (opened following no link), False for anything else."""
    found: dict[str, Any] = {}
    for base, dirnames, filenames in os.walk(root):
        for p in (Path(base, name) for name in dirnames + filenames):
            rel = p.relative_to(root).as_posix()
            found[rel] = None if p.is_dir() and not p.is_symlink() else False
            if found[rel] is False:
                with suppress(OSError), open(os.open(p, _READ), "rb") as f:
                    if stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                        sha = hashlib.file_digest(f, "sha256").hexdigest()
                        found[rel] = {"sha256": sha, "size": f.tell()}
    return found


def verify(path: Path, label: str) -> dict[str, Any]:
    """Each file under ``path`` (:func:`_scan`) if all are exactly what its manifest lists and
    every directory lets this user delete from it; else a ValueError naming ``label``."""
    data = {"format": _FORMAT, "files": {}}  # without a manifest, every entry is foreign
    if (path / MARKER).is_file():
        data = read_json(path / MARKER, label)
    listed = data.get("files") if isinstance(data, dict) and data.get("format") == _FORMAT else 0
    # each entry a plain relative path, so that none can name anything outside ``path``
    if not isinstance(listed, dict) or any(
        {"", ".", ".."} & set(rel.split("/")) or not isinstance(v, dict)
        for rel, v in listed.items()
    ):
        raise ValueError(f"{label} has an unreadable or foreign {MARKER}; nhms will not replace it")
    found = _scan(path)
    expected = {p.as_posix(): None for rel in listed for p in PurePosixPath(rel).parents}
    expected |= listed | {MARKER: found.get(MARKER)}
    if foreign := [rel for rel, v in found.items() if v is False or expected.get(rel, ...) != v]:
        raise ValueError(
            f"{label} holds entries that nhms did not write or that changed since: "
            f"{', '.join(foreign[:5])}{' ...' if len(foreign) > 5 else ''}; nhms only replaces "
            "results it wrote itself: move them away or choose another directory"
        )
    for d in [".", *(rel for rel, v in found.items() if v is None)]:  # now: all or nothing
        if not os.access(path / d, os.W_OK | os.X_OK):
            raise ValueError(
                f"{label} cannot be replaced: its directory {d!r} is not writable, so the old "
                "results could not be deleted; make it writable"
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
    out: _PathArg, force: bool = False, *, inputs: Iterable[_PathArg] = ()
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
    path = given.parent.resolve() / given.name  # the root too: its name is ""
    cwd, home = Path.cwd().resolve(), Path.home().resolve()
    for what, d in (("file-system root", Path(path.anchor)), ("current", cwd), ("home", home)):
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
    """Delete ``root`` if it is empty or :func:`verify` finds what nhms wrote; else, or if the
    deletion fails, warn."""
    try:
        if any(root.iterdir()):
            verify(root, repr(str(root)))
        shutil.rmtree(root)  # follows no link
    except (OSError, ValueError) as exc:
        warnings.warn(f"{str(root)!r} was left in place: {exc}", RuntimeWarning, stacklevel=3)


def swap(path: Path, new: Path | None = None) -> None:
    """Put ``new`` (None: nothing) in ``path``'s place, signals held back (:func:`deferred`):
    what was there goes aside whole, then ``new`` is renamed in (if that fails, the old is
    moved back), then the old is deleted (:func:`_delete`)."""
    with deferred():
        old = _sibling(path) if path.is_dir() and not path.is_symlink() else None
        try:
            if old is not None:  # results verified, or an empty directory
                os.rename(path, old)  # onto the empty directory just made
            if new is not None:
                os.rename(new, path)
        except BaseException:
            if old is not None and not path.exists():
                os.rename(old, path)
            elif old is not None:
                old.rmdir()
            raise
        if old is not None:
            _delete(old)


def nhms_version() -> str:
    """The installed nhms version, recorded in every manifest and checkpoint."""
    from importlib import metadata

    try:
        return metadata.version("nhms")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


class StagedOutputs(dict[Path, tuple[Path, bool, tuple[Any, ...], tuple[Path, ...]]]):
    """Finished results: temporary directory -> ``out``, ``force``, ``inputs`` and
    ``consumes`` of its :func:`output_dir` block; see :func:`staged_outputs`."""

    def commit(self) -> None:
        """Place every staged result: ``out`` checked again (a refusal leaves it as it was),
        :func:`swap`ped in, then what it supersedes removed; a recorded signal raises instead."""
        with deferred():
            raise_if_received()
            for tmp, (path, force, inputs, consumes) in list(self.items()):
                check_output_dir(path, force, inputs=inputs)
                swap(path, tmp)
                del self[tmp]  # placed: no longer this block's to clean up
                for p in consumes:  # the results are in place: say what is left, do not fail
                    try:
                        swap(p)
                    except OSError as exc:
                        msg = f"the results are in place, but {exc}"
                        warnings.warn(msg, RuntimeWarning, stacklevel=2)


_staging: StagedOutputs | None = None


@contextmanager
def output_dir(
    out: _PathArg,
    force: bool = False,
    *,
    inputs: Iterable[_PathArg] = (),
    immediate: bool = False,
    consumes: Iterable[Path] = (),
) -> Iterator[Path]:
    """Yield a hidden temporary directory that becomes ``out`` when the block succeeds.

    ``out``, ``force``, ``inputs``: as :func:`check_output_dir`, run before the block and
    again before the rename. Inside :func:`staged_outputs` the result waits for ``commit()``
    unless ``immediate`` (recovery data that must outlive the error ending the command).
    Once it is in place, the nhms directories ``consumes`` are removed (:func:`swap`). An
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
        write_json(tmp / MARKER, {"format": _FORMAT, "nhms": nhms_version(), "files": files})
        with deferred():  # commit() raises a signal recorded (or swallowed) by now, placing nothing
            staged = StagedOutputs() if _staging is None or immediate else _staging
            staged[tmp] = (path, force, inputs, tuple(consumes))
            if staged is not _staging:  # placed now, the temporary directory still its own
                staged.commit()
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
            for tmp in staged:
                shutil.rmtree(tmp, ignore_errors=True)
