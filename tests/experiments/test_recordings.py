"""Reading users' recordings: malformed files get errors naming the column and the row."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import pytest

from nhms_env.experiments import parse_column_map, read_recording

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner


def _frame(n: int = 50) -> pd.DataFrame:
    t = np.arange(n) * 1e-3
    return pd.DataFrame(
        {"time": t, "position": 0.01, "pressure": 79.9 + 0 * t, "valve": 1e-3, "supply": 80.0}
    )


@pytest.fixture(params=["csv", "parquet"])
def kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def _set(frame: pd.DataFrame, rows: Any, column: str, value: Any) -> None:
    """``frame.loc[rows, column] = value``, written once: mypy resolves pandas-stubs' ``.loc``
    overloads at every call site (about 0.15 s each)."""
    frame.loc[rows, column] = value


def _write(tmp_path: Path, frame: pd.DataFrame, kind: str) -> Path:
    p = tmp_path / f"rec.{kind}"
    if kind == "csv":
        frame.to_csv(p, index=False)
    else:
        frame.to_parquet(p, index=False)
    return p


def test_good_file_reads_with_mapping(tmp_path, kind: str) -> None:
    f = _frame().rename(columns={"pressure": "p_load", "valve": "xv"})
    p = _write(tmp_path, f, kind)
    rec = read_recording(p, columns=parse_column_map(["p_load=pressure,xv=valve"]))
    assert rec.dt == pytest.approx(1e-3)
    np.testing.assert_allclose(rec.data["pressure"], 79.9)


def test_missing_column_is_named(tmp_path, kind: str) -> None:
    p = _write(tmp_path, _frame().drop(columns="supply"), kind)
    with pytest.raises(ValueError, match=r"'supply'.*missing"):
        read_recording(p)


def test_text_in_numeric_column_names_row(tmp_path) -> None:
    f = _frame().astype({"pressure": object})
    _set(f, 7, "pressure", "oops")
    p = _write(tmp_path, f, "csv")
    with pytest.raises(ValueError, match=r"column 'pressure'.*row 7 \(CSV line 9\).*'oops'"):
        read_recording(p)


def test_nan_names_column_and_row(tmp_path, kind: str) -> None:
    f = _frame()
    _set(f, 11, "valve", np.nan)
    p = _write(tmp_path, f, kind)
    with pytest.raises(ValueError, match=r"column 'valve'.*first at row 11"):
        read_recording(p)


def test_non_monotonic_time(tmp_path, kind: str) -> None:
    f = _frame()
    _set(f, 20, "time", f["time"].to_numpy()[18])
    p = _write(tmp_path, f, kind)
    with pytest.raises(ValueError, match=r"'time' must be strictly increasing.*row 20"):
        read_recording(p)


def test_non_uniform_time(tmp_path, kind: str) -> None:
    f = _frame()
    _set(f, slice(30, None), "time", f["time"].to_numpy()[30:] + 0.0005)
    p = _write(tmp_path, f, kind)
    with pytest.raises(ValueError, match=r"uniformly sampled.*row 30"):
        read_recording(p)


def test_fs_replaces_time(tmp_path) -> None:
    f = _frame().drop(columns="time")
    p = _write(tmp_path, f, "csv")
    rec = read_recording(p, fs=500.0)
    assert rec.dt == pytest.approx(2e-3)


def test_bad_suffix_and_missing_file(tmp_path) -> None:
    with pytest.raises(ValueError, match="CSV"):
        read_recording(tmp_path / "x.txt")
    with pytest.raises(FileNotFoundError):
        read_recording(tmp_path / "x.csv")


@pytest.mark.parametrize("spec", ["a", "a=b", "=pressure", "a=pressure=b"])
def test_bad_column_map(spec: str) -> None:
    with pytest.raises(ValueError, match="--columns"):
        parse_column_map([spec])


# The rules below are validation.read_columns'; read_recording disagreed with validate_file on
# each of them before it used that reader.


def test_datetime_and_iso_time_columns(tmp_path, kind: str) -> None:
    f = _frame()
    f["time"] = pd.Timestamp("2024-05-01T08:00:00") + pd.to_timedelta(f["time"], unit="s")
    if kind == "csv":
        f["time"] = f["time"].dt.strftime("%Y-%m-%dT%H:%M:%S.%f")
    rec = read_recording(_write(tmp_path, f, kind))
    assert rec.dt == pytest.approx(1e-3, rel=1e-9)
    assert rec.t[0] == 0.0 and rec.t[-1] == pytest.approx(0.049)


def test_na_spellings_are_missing_values(tmp_path) -> None:
    f = _frame().astype({"pressure": object})
    _set(f, 6, "pressure", "n/a")
    with pytest.raises(ValueError, match=r"'pressure' has 1 missing .*row 6 \(CSV line 8\)"):
        read_recording(_write(tmp_path, f, "csv"))


def test_boolean_measurement_is_refused_but_flags_are_read(tmp_path) -> None:
    f = _frame()
    f["fault_active"] = np.arange(50) >= 25
    rec = read_recording(_write(tmp_path, f, "parquet"))
    np.testing.assert_array_equal(rec.fault_active, np.arange(50) >= 25)
    f["valve"] = True
    with pytest.raises(ValueError, match=r"column 'valve' holds booleans"):
        read_recording(_write(tmp_path, f, "parquet"))


def test_semicolon_csv_with_decimal_commas(tmp_path) -> None:
    p = tmp_path / "rec.csv"
    _frame().to_csv(p, index=False, sep=";", decimal=",")
    rec = read_recording(p)
    np.testing.assert_allclose(rec.data["pressure"], 79.9)
    assert rec.dt == pytest.approx(1e-3)


def test_mean_step_gives_the_exact_rate(tmp_path) -> None:
    # k / 1000 s as text: the median step gave 1 / dt = 999.9999999999991 Hz.
    f = pd.DataFrame({"time": np.arange(400) / 1000.0, "residual": np.sin(np.arange(400.0))})
    rec = read_recording(_write(tmp_path, f, "csv"), required=("time", "residual"))
    assert 1.0 / rec.dt == 1000.0


def test_fifo_and_directory_through_the_cli(tmp_path: Path, nhms: NhmsRunner) -> None:
    import os

    (tmp_path / "d.csv").mkdir()
    for cmd in ("validate", "detect"):
        nhms(cmd, str(tmp_path / "d.csv"), "--out", str(tmp_path / "o")).assert_user_error(
            "d.csv' is a directory, not a regular file"
        )
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "p.csv")
        # Before: "FILE 'p.csv' does not exist"; opening it for reading must not block.
        run = nhms("validate", str(tmp_path / "p.csv"), "--out", str(tmp_path / "o"), timeout=120)
        run.assert_user_error("p.csv' is a FIFO (named pipe), not a regular file")
    assert not (tmp_path / "o").exists()


def test_semicolon_file_through_the_cli(tmp_path: Path, nhms: NhmsRunner) -> None:
    rng = np.random.default_rng(3)
    f = pd.DataFrame({"time": np.arange(300) / 1e3, "my residual": rng.standard_normal(300)})
    f.to_csv(tmp_path / "r.csv", index=False, sep=";")
    run = nhms(
        "validate", str(tmp_path / "r.csv"), "--column", "my residual", "--out", str(tmp_path / "v")
    )
    assert run.returncode == 0, run.stderr
    mapped = nhms(
        "validate",
        str(tmp_path / "r.csv"),
        "--columns",
        "my residual=residual",
        "--out",
        str(tmp_path / "w"),
    )
    assert mapped.returncode == 0, mapped.stderr


def test_residual_column_found_without_reading_errors(tmp_path) -> None:
    # read_for_residual asks the reader which columns exist. It used to parse the text of
    # the error: "column 'residual' has 1 missing ... value" contains "missing" and
    # "'residual'", so a residual column with a gap was silently replaced by the leakage
    # residual computed from the inputs.
    from nhms_env.experiments._recording_io import read_for_residual

    f = _frame()
    f["residual"] = 0.1 * np.sin(np.arange(50.0))
    _set(f, 9, "residual", np.nan)
    p = _write(tmp_path, f, "csv")
    with pytest.raises(ValueError, match=r"'residual' has 1 missing.*row 9"):
        read_for_residual(p, {}, None)
    rec = read_for_residual(_write(tmp_path, f.fillna(0.0), "csv"), {}, None)
    assert "residual" in rec.data and "supply" not in rec.data
