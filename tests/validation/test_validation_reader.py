"""read_columns: the one reader of recordings, its rules, and that both callers share them.

Each rule is checked on CSV and Parquet where it applies, and through validate_file and
nhms_env's read_recording, which disagreed before (booleans, "n/a", the time step, datetimes).
"""

from __future__ import annotations

import bz2
import gzip
import lzma
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from nhms_env.experiments import read_recording
from validation import RecordingColumns, read_column_names, read_columns, validate_file

FS = 1000.0
N = 400


@pytest.fixture
def frame() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    return pd.DataFrame(
        {
            "time": np.arange(N) / FS,
            "pressure": 79.9 + rng.standard_normal(N),
            "valve": 1e-3,
            "supply": 80.0,
            "residual": rng.standard_normal(N),
        }
    )


def _set(frame: pd.DataFrame, rows: Any, column: str, value: Any) -> None:
    """``frame.loc[rows, column] = value``, written once: mypy resolves pandas-stubs' ``.loc``
    overloads at every call site (about 0.15 s each, 2.2 s for this module's cold check)."""
    frame.loc[rows, column] = value


def _write(frame: pd.DataFrame, path: Path, **csv: object) -> Path:
    if path.suffix in (".parquet", ".pq"):
        frame.to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False, **csv)  # type: ignore[call-overload]
    return path


def _both(path: Path, **kwargs: object) -> tuple[RecordingColumns, object]:
    """The residual column read by validation and by nhms_env (same rules)."""
    ours = read_columns(path, ["residual"], **kwargs)  # type: ignore[arg-type]
    theirs = read_recording(path, required=("time", "residual"))
    return ours, theirs


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_good_file(frame: pd.DataFrame, tmp_path: Path, suffix: str) -> None:
    path = _write(frame, tmp_path / f"rec{suffix}")
    rec = read_columns(path, ["residual", "pressure"], optional=["absent"])
    assert rec.fs == FS and rec.dt == 1.0 / FS and rec.time_column == "time"
    np.testing.assert_array_equal(rec.data["residual"], frame["residual"].to_numpy())
    assert list(rec.data) == ["residual", "pressure"] and rec.n == N
    assert rec.columns == tuple(frame.columns)
    assert rec.step_deviation < 1e-9
    assert rec["residual"] is rec.data["residual"] and rec["time"] is rec.time
    assert list(rec.to_frame().columns) == ["residual", "pressure"]
    assert f"{N} rows at fs = 1000 Hz" in rec.summary()


def test_time_step_is_the_mean_step_checked_against_the_median(
    frame: pd.DataFrame, tmp_path: Path
) -> None:
    # k / 1000 s written as text: read_recording's median step gave fs = 999.9999999999991.
    path = _write(frame, tmp_path / "rec.csv")
    ours, theirs = _both(path)
    assert ours.fs == FS and theirs.dt == 1.0 / FS  # type: ignore[attr-defined]
    # One gap is reported at its own row; validate_file (mean as reference) named row 1.
    gap = _write(frame.drop(index=200).reset_index(drop=True), tmp_path / "gap.csv")
    for read in (lambda: read_columns(gap, ["residual"]), lambda: validate_file(gap, "residual")):
        with pytest.raises(
            ValueError,
            match=r"gap.csv': time column 'time' must be uniformly sampled, but the step to "
            r"row 200 \(CSV line 202\) is 0.002.*1 of 398 steps",
        ):
            read()
    # Jitter within time_rtol is accepted and reported.
    jitter = frame.copy()
    jitter["time"] += np.where(np.arange(N) % 2, 3e-7, 0.0)
    rec = read_columns(_write(jitter, tmp_path / "jitter.parquet"), ["residual"])
    assert 2e-4 < rec.step_deviation < 1e-3 and rec.fs == pytest.approx(FS, rel=1e-6)


def test_given_fs_is_used_and_checked(frame: pd.DataFrame, tmp_path: Path) -> None:
    path = _write(frame, tmp_path / "rec.csv")
    assert read_columns(path, ["residual"], fs=1000.4).fs == 1000.4
    with pytest.raises(ValueError, match=r"fs = 500 Hz disagrees with time column 'time'"):
        read_columns(path, ["residual"], fs=500.0)
    assert read_columns(path, ["residual"], fs=500.0, time_column=None).fs == 500.0
    no_time = _write(frame.drop(columns="time"), tmp_path / "notime.csv")
    rec = read_columns(no_time, ["residual"], fs=250.0)
    assert rec.time_column is None and rec.time[-1] == (N - 1) / 250.0
    with pytest.raises(ValueError, match=r"fs is None and time column 'time' is not in"):
        read_columns(no_time, ["residual"])


@pytest.mark.parametrize(
    "stamps",
    [
        lambda t: pd.Series(
            pd.Timestamp("2024-05-01 12:00") + pd.to_timedelta(t, unit="s")
        ).dt.strftime("%Y-%m-%dT%H:%M:%S.%f"),
        lambda t: pd.Timestamp("2024-05-01 12:00", tz="UTC") + pd.to_timedelta(t, unit="s"),
        lambda t: pd.Series(
            pd.Timestamp("2024-05-01 12:00", tz="Europe/Berlin") + pd.to_timedelta(t, unit="s")
        ).dt.strftime("%Y-%m-%dT%H:%M:%S.%f%z"),
    ],
)
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_datetime_time_columns(
    frame: pd.DataFrame, tmp_path: Path, stamps: object, suffix: str
) -> None:
    # Before: "column 'time' must hold numbers" for ISO text (both readers) and for Parquet
    # datetimes (read_recording), although validate_file documented them.
    f = frame.copy()
    f["time"] = stamps(f["time"])  # type: ignore[operator]
    path = _write(f, tmp_path / f"rec{suffix}")
    ours, theirs = _both(path)
    assert ours.fs == pytest.approx(FS, rel=1e-9) and ours.start is not None
    assert ours.time[0] == 0.0 and ours.time[-1] == pytest.approx((N - 1) / FS)
    assert theirs.dt == pytest.approx(1.0 / FS, rel=1e-9)  # type: ignore[attr-defined]
    assert validate_file(path, "residual").fs == pytest.approx(FS, rel=1e-9)


def test_bad_datetime_cell_is_named(frame: pd.DataFrame, tmp_path: Path) -> None:
    f = frame.copy()
    f["time"] = (pd.Timestamp("2024-05-01") + pd.to_timedelta(f["time"], unit="s")).astype(str)
    _set(f, 17, "time", "2024-05-01 noon")
    path = _write(f, tmp_path / "rec.csv")
    with pytest.raises(
        ValueError, match=r"time column 'time' holds datetimes, but row 17 \(CSV line 19\)"
    ):
        read_columns(path, ["residual"])


@pytest.mark.parametrize(("sep", "decimal"), [(";", "."), (";", ","), ("\t", "."), ("|", ".")])
def test_delimiters_are_found_from_the_header(
    frame: pd.DataFrame, tmp_path: Path, sep: str, decimal: str
) -> None:
    # Before: "column 'residual' is not in ...; its columns are ['time;pressure;...']".
    path = _write(frame, tmp_path / "rec.csv", sep=sep, decimal=decimal)
    ours, theirs = _both(path)
    assert ours.delimiter == sep and ours.fs == pytest.approx(FS)
    np.testing.assert_allclose(ours.data["residual"], frame["residual"], rtol=1e-15)
    np.testing.assert_allclose(theirs.data["residual"], frame["residual"], rtol=1e-15)  # type: ignore[attr-defined]


def test_quoted_names_do_not_vote_for_a_delimiter(tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    path.write_text('"a;b";"c,d,e"\n1;2\n3;4\n')
    assert read_column_names(path) == ("a;b", "c,d,e")


@pytest.mark.parametrize("opener", [gzip.open, bz2.open, lzma.open])
@pytest.mark.parametrize("name", ["rec.csv", "rec.tsv", "REC.CSV"])
def test_compressed_files(frame: pd.DataFrame, tmp_path: Path, opener: object, name: str) -> None:
    ext = {gzip.open: ".gz", bz2.open: ".bz2", lzma.open: ".xz"}[opener]  # type: ignore[index]
    path = tmp_path / (name + ext)
    sep = "\t" if "tsv" in name else ","
    with opener(path, "wt") as out:  # type: ignore[operator]
        frame.to_csv(out, index=False, sep=sep)
    ours, _ = _both(path)
    np.testing.assert_array_equal(ours.data["residual"], frame["residual"].to_numpy())


@pytest.mark.skipif(
    __import__("importlib.util").util.find_spec("zstandard") is not None,
    reason="checks the message when the optional zstandard package is absent",
)
def test_zstd_without_zstandard(tmp_path: Path) -> None:
    path = tmp_path / "rec.csv.zst"
    path.write_bytes(b"\x28\xb5\x2f\xfd")
    with pytest.raises(ValueError, match=r"rec.csv.zst' could not be read.*'zstandard'"):
        read_columns(path, ["r"], fs=1.0)


@pytest.mark.parametrize("suffix", [".csv.gz", ".parquet"])
def test_corrupt_files(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"rec{suffix}"
    path.write_bytes(b"this is not compressed or columnar data\n" * 10)
    with pytest.raises(ValueError, match=rf"rec{suffix}' could not be read as"):
        read_columns(path, ["r"], fs=1.0)


def test_directory_fifo_and_missing_file(tmp_path: Path) -> None:
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(ValueError, match=r"dir.csv' is a directory, not a regular file"):
        read_columns(tmp_path / "dir.csv", ["r"])
    with pytest.raises(FileNotFoundError, match=r"absent.csv' does not exist"):
        read_columns(tmp_path / "absent.csv", ["r"])


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    # Opening a FIFO for reading waits for a writer; the reader must not.
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    code = (
        "import sys\nfrom validation import read_columns\n"
        "try:\n    read_columns(sys.argv[1], ['r'])\n"
        "except ValueError as e:\n    print(e)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(fifo)], capture_output=True, text=True, timeout=120
    )
    assert "is a FIFO (named pipe), not a regular file" in done.stdout, done.stderr


def test_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"CSV or Parquet recording .*\.csv\.gz.*\.pq.*\.xlsx"):
        read_columns(tmp_path / "rec.xlsx", ["r"])


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_booleans_are_flags_not_numbers(frame: pd.DataFrame, tmp_path: Path, suffix: str) -> None:
    # Before: read_recording read a Parquet boolean column as 0/1 numbers, validate_file
    # refused it; in CSV both refused "True" without saying it is a boolean.
    f = frame.copy()
    f["residual"] = f["residual"] > 0
    path = _write(f, tmp_path / f"rec{suffix}")
    expected = "holds booleans, not numbers"
    for read in (
        lambda: read_columns(path, ["residual"]),
        lambda: read_recording(path, required=("time", "residual")),
        lambda: validate_file(path, "residual"),
    ):
        with pytest.raises(ValueError, match=rf"column 'residual' .*{expected}"):
            read()


@pytest.mark.parametrize(
    "cells",
    [
        [True, False] * (N // 2),
        ["true", "FALSE"] * (N // 2),
        [1, 0] * (N // 2),
        ["1.0", "0"] * (N // 2),
    ],
)
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_flag_spellings(frame: pd.DataFrame, tmp_path: Path, cells: list, suffix: str) -> None:
    f = frame.copy()
    f["fault_active"] = cells
    path = _write(f, tmp_path / f"rec{suffix}")
    expected = np.tile([True, False], N // 2)
    rec = read_columns(path, ["residual"], optional=["fault_active"], flags=["fault_active"])
    np.testing.assert_array_equal(rec.flags["fault_active"], expected)
    ours = read_recording(path, required=("time", "residual"))
    np.testing.assert_array_equal(ours.fault_active, expected)


@pytest.mark.parametrize("bad", ["2", "yes", ""])
def test_bad_flags_are_named(frame: pd.DataFrame, tmp_path: Path, bad: str) -> None:
    f = frame.copy().astype({"supply": object})
    f["fault_active"] = "0"
    _set(f, 33, "fault_active", bad)
    path = _write(f, tmp_path / "rec.csv")
    with pytest.raises(
        ValueError, match=r"column 'fault_active' is a flag column .*row 33 \(CSV line 35\)"
    ):
        read_recording(path, required=("time", "residual"))


@pytest.mark.parametrize("token", ["", "nan", "NaN", "NA", "n/a", "N/A", "null", "None", "#N/A"])
def test_missing_value_spellings(frame: pd.DataFrame, tmp_path: Path, token: str) -> None:
    # Before: read_recording called "n/a" text ("must hold numbers"), validate_file missing.
    f = frame.astype({"residual": object})
    _set(f, [5, 9], "residual", token)
    path = _write(f, tmp_path / "rec.csv")
    for read in (
        lambda: read_columns(path, ["residual"]),
        lambda: read_recording(path, required=("time", "residual")),
        lambda: validate_file(path, "residual"),
    ):
        with pytest.raises(
            ValueError,
            match=r"rec.csv': column 'residual' has 2 missing or non-finite value\(s\), the "
            r"first at row 5 \(CSV line 7\)",
        ):
            read()
    rec = read_columns(path, ["residual"], missing="nan")
    assert rec.n_missing == {"residual": 2} and np.isnan(rec.data["residual"][[5, 9]]).all()
    assert validate_file(path, "residual", nan_policy="omit").n == N - 2


def test_missing_values_in_parquet_text_and_nulls(frame: pd.DataFrame, tmp_path: Path) -> None:
    f = frame.astype({"residual": object, "pressure": "Float64"})
    f["residual"] = f["residual"].astype(str)
    _set(f, 3, "residual", "n/a")
    _set(f, 4, "pressure", pd.NA)
    path = _write(f, tmp_path / "rec.parquet")
    rec = read_columns(path, ["residual", "pressure"], missing="nan")
    assert rec.n_missing == {"residual": 1, "pressure": 1}
    with pytest.raises(ValueError, match=r"column 'pressure' has 1 missing .* at row 4 "):
        read_columns(path, ["pressure"])


def test_text_and_infinity_are_named(frame: pd.DataFrame, tmp_path: Path) -> None:
    f = frame.astype({"residual": object})
    _set(f, 30, "residual", "True")
    with pytest.raises(ValueError, match=r"row 30 \(CSV line 32\) holds 'True' \(a boolean\)"):
        read_columns(_write(f, tmp_path / "bool.csv"), ["residual"])
    _set(f, 30, "residual", 0.5)
    _set(f, 12, "residual", "1.2.3")
    path = _write(f, tmp_path / "rec.csv")
    with pytest.raises(
        ValueError,
        match=r"column 'residual' must hold numbers, but row 12 \(CSV line 14\) "
        r"holds '1.2.3' \(not a number\)",
    ):
        read_columns(path, ["residual"])
    _set(f, 12, "residual", "-inf")
    path = _write(f, tmp_path / "inf.csv")
    with pytest.raises(
        ValueError, match=r"1 missing or non-finite value\(s\).*row 12 \(CSV line 14\) \(-inf\)"
    ):
        read_columns(path, ["residual"])


def test_time_column_problems_are_named(frame: pd.DataFrame, tmp_path: Path) -> None:
    f = frame.astype({"time": object})
    _set(f, 8, "time", "")
    with pytest.raises(ValueError, match=r"time column 'time' is missing a value at row 8"):
        read_columns(_write(f, tmp_path / "a.csv"), ["residual"])
    f = frame.copy()
    _set(f, 20, "time", f["time"].to_numpy()[18])
    with pytest.raises(
        ValueError, match=r"time column 'time' must be strictly increasing, but row 20 has"
    ):
        read_columns(_write(f, tmp_path / "b.parquet"), ["residual"])
    with pytest.raises(ValueError, match=r"time column 'time' has 1 row\(s\); 2 are needed"):
        read_columns(_write(frame.head(1), tmp_path / "c.csv"), ["residual"])
    with pytest.raises(ValueError, match=r"has a header but no data rows"):
        read_columns(_write(frame.head(0), tmp_path / "d.csv"), ["residual"])


def test_column_names_with_spaces(frame: pd.DataFrame, tmp_path: Path) -> None:
    # Surrounding spaces in a header are ignored, inner ones kept; --columns maps either.
    f = frame.rename(columns={"residual": "  my residual ", "pressure": " pressure"})
    path = _write(f, tmp_path / "rec.csv")
    assert {"pressure", "my residual"} <= set(read_column_names(path))
    rec = read_columns(path, ["my residual", "pressure"])
    np.testing.assert_array_equal(rec.data["my residual"], frame["residual"])
    ours = read_recording(path, columns={" my residual": "residual"}, required=("time", "residual"))
    np.testing.assert_array_equal(ours.data["residual"], frame["residual"])
    assert validate_file(path, "my residual").name == "my residual"


def test_duplicate_names_after_stripping(frame: pd.DataFrame, tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    body = frame[["time", "residual", "residual"]].to_csv(index=False, header=False)
    path.write_text("time,residual, residual \n" + body)
    with pytest.raises(ValueError, match=r"2 columns are named 'residual'"):
        read_columns(path, ["residual"])
    # A duplicate nobody asked for does not matter.
    assert read_columns(path, []).n == N


def test_header_only_and_empty_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match=r"empty.csv' is empty"):
        read_columns(empty, ["r"])


def test_bad_arguments(frame: pd.DataFrame, tmp_path: Path) -> None:
    path = _write(frame, tmp_path / "rec.csv")
    with pytest.raises(ValueError, match="fs must be"):
        read_columns(path, ["residual"], fs="1000")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="time_rtol"):
        read_columns(path, ["residual"], time_rtol=2.0)
    with pytest.raises(ValueError, match="missing must be"):
        read_columns(path, ["residual"], missing="omit")  # type: ignore[arg-type]


def test_reading_does_not_load_the_statistics_stack() -> None:
    code = (
        "import sys\nfrom validation import read_columns, read_column_names\n"
        "heavy = [m for m in ('statsmodels', 'scipy.stats', 'matplotlib') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "import validation\nassert set(validation.__all__) <= set(dir(validation))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


# -- bounded memory: a line limit and a memory budget, stated and named ------------------------


def _gzip(*blocks: tuple[bytes, int]) -> bytes:
    return b"".join(gzip.compress(block, 1) * count for block, count in blocks)


def _overlong(kind: str, directory: Path) -> Path:
    """A recording with a line over the limit: sparse NULs, gzip bombs, a long last line."""
    path = directory / ("rec.csv.gz" if kind.startswith("gzip") else "rec.csv")
    if kind == "sparse-NULs":  # 2 GiB of NUL bytes after the header, in a 4 KiB file
        path.write_bytes(b"time,pressure\n")
        os.truncate(path, 2 << 30)
    elif kind == "gzip-3GiB-line":
        path.write_bytes(_gzip((b"time,pressure\n", 1), (b"7" * 2**20, 3072)))
    elif kind == "gzip-3GiB-header":
        path.write_bytes(_gzip((b"t" * 2**20, 3072)))
    else:
        path.write_bytes(b"time,pressure\n0,1\n" + b"1" * (2**20 + 1) + b"\n")
    return path


@pytest.mark.parametrize("kind", ["sparse-NULs", "gzip-3GiB-line", "gzip-3GiB-header", "last-line"])
def test_a_line_over_the_limit_is_refused_naming_it(tmp_path: Path, kind: str) -> None:
    from validation._source import LINE_LIMIT

    with pytest.raises(ValueError, match=f"longer than {LINE_LIMIT >> 20} MiB, the limit"):
        read_columns(_overlong(kind, tmp_path), ["pressure"])


def test_a_line_just_within_the_limit_is_read(tmp_path: Path) -> None:
    from validation._source import LINE_LIMIT

    pad = LINE_LIMIT - len("0.001,2,") - 1  # the newline is not counted
    path = tmp_path / "rec.csv"
    path.write_text("time,pressure,note\n0,1,x\n0.001,2," + "y" * pad + "\n0.002,3,z\n")
    assert read_columns(path, ["pressure"]).data["pressure"].tolist() == [1.0, 2.0, 3.0]


def test_a_header_field_beyond_the_csv_field_limit_is_a_value_error(tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    path.write_bytes(b"time," + b"p" * 200_000 + b"\n0,1\n0.001,2\n")
    with pytest.raises(ValueError, match="field limit"):
        read_columns(path, ["time"])


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz", ".parquet"])
def test_a_recording_beyond_the_memory_budget_is_refused(
    tmp_path: Path, frame: pd.DataFrame, suffix: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from validation import _source

    path = tmp_path / f"rec{suffix}"
    big = pd.concat([frame] * 50, ignore_index=True)  # 20 000 rows of 5 columns
    big["time"] = np.arange(len(big)) / FS
    big.to_parquet(path) if suffix == ".parquet" else big.to_csv(path, index=False)
    assert read_columns(path, ["pressure"]).n == len(big)
    monkeypatch.setattr(_source, "MEMORY_BUDGET", 1 << 20)
    with pytest.raises(ValueError, match="more than 1 MiB of memory"):
        read_columns(path, ["pressure"])
