"""validate_file: CSV and Parquet recordings, fs from the time column, errors naming the row."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from validation import ResidualReport, validate_file, validate_residual

FS = 1000.0
N = 3000


@pytest.fixture
def recording() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    return pd.DataFrame(
        {
            "time": np.arange(N) / FS,
            "r": 0.0963 * rng.standard_normal(N),
            "pL": 60.0 + rng.standard_normal(N),
        }
    )


def _write(frame: pd.DataFrame, path: Path) -> Path:
    if path.suffix == ".parquet":
        frame.to_parquet(path)
    else:
        frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_infers_fs(recording: pd.DataFrame, tmp_path: Path, suffix: str) -> None:
    path = _write(recording, tmp_path / f"rec{suffix}")
    report = validate_file(path, "r")
    assert isinstance(report, ResidualReport)
    assert report.fs == pytest.approx(FS, rel=1e-9)
    assert report.name == "r"
    direct = validate_residual(recording["r"].to_numpy(), FS)
    assert report.whiteness.pvalue == pytest.approx(direct.whiteness.pvalue, rel=1e-9)  # type: ignore[union-attr]
    assert report.normality.pvalue == pytest.approx(direct.normality.pvalue, rel=1e-9)  # type: ignore[union-attr]


def test_given_fs_needs_no_time_column(recording: pd.DataFrame, tmp_path: Path) -> None:
    path = _write(recording.drop(columns="time"), tmp_path / "rec.csv")
    assert validate_file(path, "pL", fs=250.0).fs == 250.0
    with pytest.raises(
        ValueError, match=r"time column 'time' is not in the file.*\['r', 'pL'\].*pass fs"
    ):
        validate_file(path, "pL")


def test_custom_time_column_and_datetimes(recording: pd.DataFrame, tmp_path: Path) -> None:
    frame = recording.rename(columns={"time": "t"})
    frame["t"] = pd.Timestamp("2024-01-01") + pd.to_timedelta(frame["t"], unit="s")
    path = _write(frame, tmp_path / "rec.parquet")
    assert validate_file(path, "r", time_column="t").fs == pytest.approx(FS, rel=1e-9)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_missing_column(recording: pd.DataFrame, tmp_path: Path, suffix: str) -> None:
    path = _write(recording, tmp_path / f"rec{suffix}")
    with pytest.raises(
        ValueError, match=r"\['residual'\] missing; its columns are \['time', 'r', 'pL'\]"
    ):
        validate_file(path, "residual")


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_text_in_the_column(recording: pd.DataFrame, tmp_path: Path, suffix: str) -> None:
    frame = recording.astype({"r": object})
    frame.loc[1234, "r"] = "0.1oops"
    frame.loc[2000, "r"] = "bad"
    frame["r"] = frame["r"].astype(str)
    path = _write(frame, tmp_path / f"rec{suffix}")
    line = r" \(CSV line 1236\)" if suffix == ".csv" else ""
    with pytest.raises(
        ValueError, match=rf"column 'r' must hold numbers, but row 1234{line} holds '0.1oops'"
    ):
        validate_file(path, "r")


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_missing_values(recording: pd.DataFrame, tmp_path: Path, suffix: str) -> None:
    frame = recording.copy()
    frame.loc[[17, 40], "r"] = np.nan
    path = _write(frame, tmp_path / f"rec{suffix}")
    with pytest.raises(
        ValueError, match=r"column 'r' has 2 missing or non-finite value\(s\), the first at row 17"
    ):
        validate_file(path, "r")
    report = validate_file(path, "r", nan_policy="omit")
    assert report.n == N - 2 and report.n_omitted == 2
    assert report.fs == pytest.approx(FS, rel=1e-9)


def test_non_monotonic_time(recording: pd.DataFrame, tmp_path: Path) -> None:
    frame = recording.copy()
    time = frame["time"].to_numpy(copy=True)
    time[500] = time[498]
    frame["time"] = time
    path = _write(frame, tmp_path / "rec.csv")
    with pytest.raises(
        ValueError, match=r"time column 'time' must be strictly increasing, but row 500"
    ):
        validate_file(path, "r")


def test_non_uniform_time(recording: pd.DataFrame, tmp_path: Path) -> None:
    frame = recording.drop(index=700).reset_index(drop=True)
    path = _write(frame, tmp_path / "rec.parquet")
    with pytest.raises(ValueError, match=r"must be uniformly sampled.*step to row 700 is 0.002"):
        validate_file(path, "r")


def test_text_in_the_time_column(recording: pd.DataFrame, tmp_path: Path) -> None:
    frame = recording.astype({"time": str})
    frame.loc[3, "time"] = "t0"
    path = _write(frame, tmp_path / "rec.csv")
    with pytest.raises(
        ValueError, match=r"column 'time' must hold numbers, but row 3 \(CSV line 5\)"
    ):
        validate_file(path, "r")


def test_unsupported_file_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"CSV or Parquet recording.*\.xlsx"):
        validate_file(tmp_path / "rec.xlsx", "r")
    with pytest.raises(FileNotFoundError):
        validate_file(tmp_path / "absent.csv", "r")


def test_bad_arguments(recording: pd.DataFrame, tmp_path: Path) -> None:
    path = _write(recording, tmp_path / "rec.csv")
    with pytest.raises(ValueError, match="fs must be"):
        validate_file(path, "r", fs=-1.0)
    with pytest.raises(ValueError, match="time_rtol"):
        validate_file(path, "r", time_rtol=0.0)
    with pytest.raises(ValueError, match="nan_policy"):
        validate_file(path, "r", nan_policy="skip")


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_given_fs_is_checked_against_time_column(
    recording: pd.DataFrame, tmp_path: Path, suffix: str
) -> None:
    path = _write(recording, tmp_path / f"rec{suffix}")
    assert validate_file(path, "r", fs=FS).fs == FS
    # Within the relative tolerance 1e-3 of the time column's 1000 Hz.
    assert validate_file(path, "r", fs=FS * (1 + 5e-4)).fs == pytest.approx(FS * (1 + 5e-4))
    with pytest.raises(ValueError, match=r"fs = 500 Hz.*'time'.*1000 Hz.*seconds"):
        validate_file(path, "r", fs=500.0)
    with pytest.raises(ValueError, match=r"fs = 1002 Hz.*1000 Hz"):
        validate_file(path, "r", fs=1002.0)


def test_zst_without_zstandard_is_a_value_error(tmp_path: Path) -> None:
    import importlib.util

    path = tmp_path / "rec.csv.zst"
    path.write_bytes(b"not zstd")
    if importlib.util.find_spec("zstandard") is None:
        with pytest.raises(ValueError, match=r"optional package"):
            validate_file(path, "r", fs=FS)
    else:
        with pytest.raises(Exception):  # noqa: B017 - corrupt data: any reader error
            validate_file(path, "r", fs=FS)
