"""Reading users' recordings: malformed files get errors naming the column and the row."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from nhms_env.experiments import parse_column_map, read_recording


def _frame(n: int = 50) -> pd.DataFrame:
    t = np.arange(n) * 1e-3
    return pd.DataFrame(
        {"time": t, "position": 0.01, "pressure": 79.9 + 0 * t, "valve": 1e-3, "supply": 80.0}
    )


@pytest.fixture(params=["csv", "parquet"])
def kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def _write(tmp_path, frame: pd.DataFrame, kind: str):  # type: ignore[no-untyped-def]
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
    f.loc[7, "pressure"] = "oops"
    p = _write(tmp_path, f, "csv")
    with pytest.raises(ValueError, match=r"column 'pressure'.*row 7 \(CSV line 9\).*'oops'"):
        read_recording(p)


def test_nan_names_column_and_row(tmp_path, kind: str) -> None:
    f = _frame()
    f.loc[11, "valve"] = np.nan
    p = _write(tmp_path, f, kind)
    with pytest.raises(ValueError, match=r"column 'valve'.*first at row 11"):
        read_recording(p)


def test_non_monotonic_time(tmp_path, kind: str) -> None:
    f = _frame()
    f.loc[20, "time"] = f.loc[18, "time"]
    p = _write(tmp_path, f, kind)
    with pytest.raises(ValueError, match=r"'time' must be strictly increasing.*row 20"):
        read_recording(p)


def test_non_uniform_time(tmp_path, kind: str) -> None:
    f = _frame()
    f.loc[30:, "time"] += 0.0005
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
