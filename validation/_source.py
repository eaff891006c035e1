"""Opening a CSV or Parquet recording: file checks, suffixes, compression, delimiter, header.

Nothing here judges a cell; it finds the file's columns and reads the requested ones.
"""

from __future__ import annotations

import bz2
import contextlib
import csv
import gzip
import importlib.util
import lzma
import os
import stat
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Literal

import pandas as pd

from ._cells import MISSING

__all__ = ["CSV_SUFFIXES", "DELIMITERS", "PARQUET_SUFFIXES", "Source", "open_source", "read_frame"]

CSV_SUFFIXES = (
    ".csv",
    ".csv.gz",
    ".csv.bz2",
    ".csv.xz",
    ".csv.zst",
    ".tsv",
    ".tsv.gz",
    ".tsv.bz2",
    ".tsv.xz",
    ".tsv.zst",
)
PARQUET_SUFFIXES = (".parquet", ".pq")
#: Delimiters a ``.csv`` header is searched for, most frequent wins (ties: this order).
DELIMITERS = (",", ";", "\t", "|")
_COMPRESSIONS = {".gz": "gzip", ".bz2": "bz2", ".xz": "xz", ".zst": "zstd"}
#: The spellings of MISSING (validation._cells) handed to pandas' parser.
_NA_TOKENS = sorted(
    {v for t in MISSING for v in (t, t.upper(), t.capitalize())} | {"NaN", "NaT", "<NA>", "#N/A"}
)
#: Longest header line read (bytes): a "CSV" without a newline in its first MiB is not one.
_HEADER_LIMIT = 1 << 20


@dataclass(frozen=True)
class Source:
    """A recording file whose header has been read.

    Attributes
    ----------
    path : Path
    kind : {"csv", "parquet"}
    compression : str or None
        "gzip", "bz2", "xz", "zstd" (from the suffix) or None.
    delimiter : str or None
        The CSV delimiter (None for Parquet).
    raw_names : tuple of str
        Column names as written in the file.
    names : tuple of str
        The same names stripped of surrounding whitespace and renamed.
    """

    path: Path
    kind: Literal["csv", "parquet"]
    compression: str | None
    delimiter: str | None
    raw_names: tuple[str, ...]
    names: tuple[str, ...]

    def error(self, message: str) -> ValueError:
        """A ValueError naming the file."""
        return ValueError(f"{str(self.path)!r}: {message}")


def _kind(path: Path) -> tuple[Literal["csv", "parquet"], str | None]:
    name = path.name.lower()
    if name.endswith(PARQUET_SUFFIXES):
        return "parquet", None
    if name.endswith(CSV_SUFFIXES):
        return "csv", _COMPRESSIONS.get(Path(name).suffix)
    allowed = ", ".join(CSV_SUFFIXES + PARQUET_SUFFIXES)
    raise ValueError(
        f"FILE must be a CSV or Parquet recording ({allowed}), got {str(path)!r}; the type "
        "is read from the suffix"
    )


@contextlib.contextmanager
def _opened(path: Path) -> Iterator[IO[bytes]]:
    """Open a regular file for reading; a directory, FIFO or device is a ValueError.

    ``O_NONBLOCK`` makes opening a FIFO return at once instead of waiting for a writer, and
    the type is checked on the opened descriptor, so nothing can swap the file in between.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise FileNotFoundError(f"recording {str(path)!r} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"{str(path)!r} is a directory, not a recording file") from None
    except PermissionError:
        raise ValueError(f"{str(path)!r} cannot be read: permission denied") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        what = "a directory" if stat.S_ISDIR(mode) else _special(mode)
        raise ValueError(
            f"{str(path)!r} is {what}, not a regular file; recordings are read from regular "
            "files only (a pipe or device cannot be read twice, and may never end)"
        )
    os.set_blocking(fd, True)
    with os.fdopen(fd, "rb") as handle:
        yield handle


def _special(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def _decompressed(handle: IO[bytes], compression: str | None) -> Any:
    if compression == "gzip":
        return gzip.GzipFile(fileobj=handle)
    if compression == "bz2":
        return bz2.BZ2File(handle)
    if compression == "xz":
        return lzma.LZMAFile(handle)
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().stream_reader(handle)
    return handle


def _read_errors() -> tuple[type[BaseException], ...]:
    """What the decompressors and readers raise on a corrupt or truncated file."""
    errors: list[type[BaseException]] = [OSError, EOFError, ValueError, zlib.error, lzma.LZMAError]
    import pyarrow

    errors.append(pyarrow.ArrowException)
    if importlib.util.find_spec("zstandard") is not None:
        import zstandard

        errors.append(zstandard.ZstdError)
    return tuple(errors)


def _header_line(handle: IO[bytes], compression: str | None, path: Path) -> str:
    stream = _decompressed(handle, compression)
    head = b""
    while b"\n" not in head and len(head) < _HEADER_LIMIT:
        chunk = stream.read(65536)
        if not chunk:
            break
        head += chunk
    line = head.split(b"\n", 1)[0].rstrip(b"\r")
    try:
        return line.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{str(path)!r}: the header is not UTF-8 text ({exc})") from None


def _delimiter(path: Path, line: str) -> str:
    if ".tsv" in path.name.lower():
        return "\t"
    # Count outside double quotes, so that a quoted name "a,b" does not vote for ",".
    outside = "".join(part for i, part in enumerate(line.split('"')) if i % 2 == 0)
    counts = [outside.count(d) for d in DELIMITERS]
    best = max(range(len(DELIMITERS)), key=lambda i: (counts[i], -i))
    return DELIMITERS[best] if counts[best] else ","


def _csv_header(handle: IO[bytes], path: Path, compression: str | None) -> tuple[str, list[str]]:
    line = _header_line(handle, compression, path)
    if not line.strip():
        raise ValueError(f"{str(path)!r} is empty or its first line is blank; a header is needed")
    sep = _delimiter(path, line)
    return sep, next(csv.reader([line], delimiter=sep))


def _renamed(raw: Sequence[str], rename: Mapping[str, str] | None) -> tuple[str, ...]:
    mapping = {str(k).strip(): str(v).strip() for k, v in (rename or {}).items()}
    return tuple(mapping.get(name.strip(), name.strip()) for name in raw)


def open_source(path: str | os.PathLike[str], rename: Mapping[str, str] | None = None) -> Source:
    """Check the file and read its header (the column names)."""
    file = Path(path)
    kind, compression = _kind(file)
    if compression == "zstd" and importlib.util.find_spec("zstandard") is None:
        raise ValueError(
            f"{str(file)!r} could not be read: a .zst file needs the optional package "
            "'zstandard' (pip install zstandard)"
        )
    with _opened(file) as handle:
        try:
            if kind == "csv":
                sep, raw = _csv_header(handle, file, compression)
            else:
                import pyarrow.parquet as pq

                sep, raw = None, [str(n) for n in pq.ParquetFile(handle).schema_arrow.names]
        except _read_errors() as exc:
            raise ValueError(f"{str(file)!r} could not be read as {kind}: {exc}") from exc
    return Source(file, kind, compression, sep, tuple(raw), _renamed(raw, rename))


def read_frame(source: Source, wanted: Sequence[str]) -> pd.DataFrame:
    """Read the columns ``wanted`` (names as in ``source.names``), named by those names.

    Parquet columns keep their stored types; CSV columns are floats when every cell is a
    number or a missing-value spelling, else text.
    """
    positions = sorted(source.names.index(name) for name in wanted)
    with _opened(source.path) as handle:
        try:
            frame = _read(handle, source, positions)
        except _read_errors() as exc:
            raise source.error(f"could not be read as {source.kind}: {exc}") from exc
    frame.columns = pd.Index([source.names[i] for i in positions])
    return frame


def _read(handle: IO[bytes], source: Source, positions: list[int]) -> pd.DataFrame:
    if source.kind == "parquet":
        import pyarrow.parquet as pq

        table = pq.ParquetFile(handle).read(columns=[source.raw_names[i] for i in positions])
        return table.to_pandas()
    # pandas' C parser turns all-number columns into floats (7x faster than reading text);
    # a column with any other cell stays text, and _cells applies the same rules to it cell
    # by cell, quoting a bad cell as written. The missing-value spellings are given in the
    # usual cases; another casing leaves the column as text, where _cells reads it as missing.
    options: dict[str, Any] = {"compression": source.compression}
    return pd.read_csv(
        handle,
        sep=source.delimiter,
        usecols=positions,
        keep_default_na=False,
        na_values=_NA_TOKENS,
        decimal="," if source.delimiter == ";" else ".",
        low_memory=False,
        encoding="utf-8",
        **options,
    )
