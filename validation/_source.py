"""Opening a CSV or Parquet recording: file checks, suffixes, compression, delimiter, header.

Nothing here judges a cell; it finds the file's columns and reads the requested ones.
"""

from __future__ import annotations

import bz2
import contextlib
import csv
import gzip
import importlib.util
import io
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

__all__ = ["CSV_SUFFIXES", "DELIMITERS", "LINE_LIMIT", "MEMORY_BUDGET", "PARQUET_SUFFIXES"]
__all__ += ["Source", "open_source", "read_frame"]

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
#: Longest line of a CSV recording (bytes, after decompression), the header included.
LINE_LIMIT = 1 << 20
#: Largest estimated memory a recording may need while it is read (bytes): a CSV's text plus
#: :data:`_CELL_BYTES` per cell of every column; a Parquet file's uncompressed columns read.
MEMORY_BUDGET = 4 << 30
_CELL_BYTES = 48  # per cell: tokens, offsets, float64 or text values (measured 25-60)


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


def _limit(size: int) -> str:
    return f"{size >> 30} GiB" if size >= 1 << 30 else f"{size >> 20} MiB"


class _Bounded(io.RawIOBase):
    """A CSV's decompressed bytes, read at most a line limit at a time; a line longer than
    :data:`LINE_LIMIT`, or more text and cells than :data:`MEMORY_BUDGET` allows, raises a
    ValueError as soon as it is read (the whole file is never needed to know)."""

    def __init__(self, stream: Any, path: Path, columns: int) -> None:
        self.stream, self.path, self.columns = stream, path, max(columns, 1)
        self.line = self.size = self.lines = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        data = self.stream.read(min(len(buffer), LINE_LIMIT))
        first, last = data.find(b"\n"), data.rfind(b"\n")
        # a line inside one read is shorter than the read: check the ones crossing reads
        if self.line + (len(data) if first < 0 else first) > LINE_LIMIT:
            raise ValueError(
                f"line {self.lines + 1} is longer than {_limit(LINE_LIMIT)}, the limit for a "
                "line of a recording"
            )
        self.line = self.line + len(data) if last < 0 else len(data) - last - 1
        self.size += len(data)
        self.lines += data.count(b"\n")
        if self.size + self.lines * self.columns * _CELL_BYTES > MEMORY_BUDGET:
            raise ValueError(
                f"reading it would need more than {_limit(MEMORY_BUDGET)} of memory (the limit; "
                f"{self.lines} lines of {self.columns} column(s) read so far): split the recording"
            )
        buffer[: len(data)] = data
        return len(data)


def _header_line(handle: IO[bytes], compression: str | None, path: Path) -> str:
    stream = _Bounded(_decompressed(handle, compression), path, 1)
    head = b""
    while b"\n" not in head:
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
    try:
        return sep, next(csv.reader([line], delimiter=sep))
    except csv.Error as exc:  # e.g. a name beyond the csv module's field limit (131072)
        raise ValueError(f"its header cannot be read as CSV ({exc})") from None  # file named above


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

        file = pq.ParquetFile(handle)
        names = [source.raw_names[i] for i in positions]
        meta = file.metadata
        need = (
            sum(
                meta.row_group(g).column(c).total_uncompressed_size
                for g in range(meta.num_row_groups)
                for c in range(meta.num_columns)
                if meta.row_group(g).column(c).path_in_schema in names
            )
            + 2 * meta.num_rows * len(names) * _CELL_BYTES
        )
        if need > MEMORY_BUDGET:
            raise ValueError(
                f"reading it would need more than {_limit(MEMORY_BUDGET)} of memory (the limit; "
                f"{meta.num_rows} rows of {len(names)} column(s)): split the recording"
            )
        return file.read(columns=names).to_pandas()
    # pandas' C parser turns all-number columns into floats (7x faster than reading text);
    # a column with any other cell stays text, and _cells applies the same rules to it cell
    # by cell, quoting a bad cell as written. The missing-value spellings are given in the
    # usual cases; another casing leaves the column as text, where _cells reads it as missing.
    stream = _Bounded(_decompressed(handle, source.compression), source.path, len(source.names))
    return pd.read_csv(
        io.BufferedReader(stream, LINE_LIMIT),
        sep=source.delimiter,
        usecols=positions,
        keep_default_na=False,
        na_values=_NA_TOKENS,
        decimal="," if source.delimiter == ";" else ".",
        low_memory=False,
        encoding="utf-8",
    )
