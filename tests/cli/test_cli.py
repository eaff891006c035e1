"""End-to-end tests of the ``nhms`` command line on small configurations."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
import pytest

from nhms_env.cli import main

SUBCOMMANDS = ("reproduce", "simulate", "validate", "detect", "benchmark", "active")


def test_console_script_help() -> None:
    exe = Path(sys.executable).with_name("nhms")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "nhms_env.cli"]
    out = subprocess.run([*cmd, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0
    for name in SUBCOMMANDS:
        assert name in out.stdout


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_subcommand_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([name, "--help"]) == 0
    assert "--out" in capsys.readouterr().out


def test_active_help_lists_every_built_in_policy(capsys: pytest.CaptureFixture[str]) -> None:
    from nhms_env.envs import policy_names

    assert main(["active", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    missing = [n for n in policy_names() if f" {n}," not in text]
    assert not missing, f"`nhms active --help` does not list {missing}"


def test_usage_error_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--duration", "-1", "--out", "x"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "duration" in err


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("sim") / "sim"
    rc = main(["simulate", "--out", str(d), "--duration", "5", "--leak", "3.5,0.1,4.5", "--quiet"])
    assert rc == 0
    return d / "recording.csv"


def test_simulate_refuses_to_overwrite(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = recording.read_bytes()
    rc = main(["simulate", "--out", str(recording.parent), "--duration", "2", "--seed", "9"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--force" in err and "\n" not in err
    assert recording.read_bytes() == before


def test_simulate_force_replaces(tmp_path: Path) -> None:
    out = tmp_path / "s"
    assert main(["simulate", "--out", str(out), "--duration", "1", "--format", "parquet"]) == 0
    assert main(["simulate", "--out", str(out), "--duration", "1", "--force"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".nhms-output.json", "recording.csv", "trajectory.png"]


def test_validate_recording(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "v"
    assert main(["validate", str(recording), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["n"] == 5000 and s["fs"] == pytest.approx(1000.0)
    assert (out / "validation.png").stat().st_size > 0
    assert len(pd.read_parquet(out / "validation.parquet")) > 0


def test_validate_named_column(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "v2"
    assert (
        main(
            ["validate", str(recording), "--column", "pressure", "--fs", "1000", "--out", str(out)]
        )
        == 0
    )
    assert json.loads((out / "summary.json").read_text())["column"] == "pressure"


def test_detect_recording(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "d"
    assert main(["detect", str(recording), "--out", str(out)]) == 0
    table = pd.read_parquet(out / "detection.parquet")
    assert len(table) == 5000
    m = pd.read_csv(out / "metrics.csv")
    assert set(m["detector"]) == {"fixed_alarm", "adaptive_alarm"}
    # At the default operating point the 0.1 leak is detected by the adaptive GLRT.
    assert bool(m.loc[m["detector"] == "adaptive_alarm", "detected"].iloc[0])


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda f: f.drop(columns="pressure"), "'pressure'"),
        (lambda f: f.assign(valve=f["valve"].astype(object).where(f.index != 40, "x")), "row 40"),
        (lambda f: f.assign(supply=f["supply"].where(f.index != 12)), "row 12"),
        (lambda f: f.assign(time=f["time"].where(f.index != 30, 0.0)), "row 30"),
    ],
)
def test_malformed_files_fail_cleanly(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit, needle: str
) -> None:
    f = edit(pd.read_csv(recording).head(200))
    bad = tmp_path / "bad.csv"
    f.to_csv(bad, index=False)
    for cmd in ("validate", "detect"):
        out = tmp_path / f"o_{cmd}"
        assert main([cmd, str(bad), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err and "Traceback" not in err
        assert not out.exists()


def test_benchmark_small(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "b"
    rc = main(
        [
            "benchmark",
            "--out",
            str(out),
            "--runs",
            "2",
            "--workers",
            "1",
            "--quiet",
            "--scenarios",
            "leak_step_0.2",
            "--detectors",
            "cusum,ewma",
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "leak_step_0.2" in text and "fault_free" in text
    for name in ("runs", "roc", "summary", "arl"):
        assert (out / f"{name}.csv").exists() and (out / f"{name}.parquet").exists()
    assert (out / "roc.png").exists()
    assert main(["benchmark", "--out", str(out), "--runs", "2"]) == 2


def test_benchmark_unknown_names(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["benchmark", "--out", str(tmp_path / "b"), "--detectors", "magic"]) == 2
    assert "magic" in capsys.readouterr().err


def test_validity_reported_and_low_fraction_warned(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The default operating point (x_v = 1.6 mm) has sigma/(p - y2) > 1: few valid samples.
    for cmd in ("validate", "detect"):
        out = tmp_path / cmd
        assert main([cmd, str(recording), "--out", str(out)]) == 0
        cap = capsys.readouterr()
        s = json.loads((out / "summary.json").read_text())
        assert 0.0 <= s["valid_fraction"] < 0.5 and s["median_validity_ratio"] > 1.0
        assert "samples valid" in cap.out and "median validity ratio" in cap.out
        warn = [line for line in cap.err.splitlines() if "warning" in line]
        assert len(warn) == 1 and "valid" in warn[0]
    table = pd.read_parquet(tmp_path / "detect" / "detection.parquet")
    assert table["valid"].mean() == pytest.approx(s["valid_fraction"])
    assert float(table["validity_ratio"].median()) == pytest.approx(s["median_validity_ratio"])
    assert "samples valid" in (tmp_path / "validate" / "validation.txt").read_text()


def test_high_validity_is_not_warned(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "s"
    assert main(["simulate", "--out", str(rec), "--duration", "2", "--valve", "0.4e-3"]) == 0
    out = tmp_path / "d"
    capsys.readouterr()
    assert main(["detect", str(rec / "recording.csv"), "--out", str(out)]) == 0
    cap = capsys.readouterr()
    s = json.loads((out / "summary.json").read_text())
    assert s["valid_fraction"] > 0.5 and s["median_validity_ratio"] < 1.0
    assert "nhms detect: warning" not in cap.err


def test_file_residual_validity_not_claimed(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = pd.read_csv(recording).head(500)
    f["residual"] = f["pressure"] - f["pressure"].mean()
    src = tmp_path / "r.csv"
    f.to_csv(src, index=False)
    out = tmp_path / "v"
    assert main(["validate", str(src), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["valid_fraction"] is None and s["median_validity_ratio"] is None
    assert "not checked" in capsys.readouterr().out


def test_detect_fs_keeps_time_column_and_checks_it(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = pd.read_csv(recording).head(2000)
    f["time"] = f["time"] + 10.0
    src = tmp_path / "late.csv"
    f.to_csv(src, index=False)
    out = tmp_path / "d"
    assert main(["detect", str(src), "--fs", "1000", "--out", str(out)]) == 0
    table = pd.read_parquet(out / "detection.parquet")
    assert table["time"].iloc[0] == pytest.approx(10.0)
    assert table["time"].to_numpy() == pytest.approx(f["time"].to_numpy())
    capsys.readouterr()
    bad = tmp_path / "d_bad"
    assert main(["detect", str(src), "--fs", "500", "--out", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--fs 500" in err and "1000 Hz" in err and "\n" not in err
    assert not bad.exists()
    # Without a time column --fs builds one from 0 s.
    f.drop(columns="time").to_csv(tmp_path / "notime.csv", index=False)
    out2 = tmp_path / "d2"
    assert main(["detect", str(tmp_path / "notime.csv"), "--fs", "1000", "--out", str(out2)]) == 0
    t2 = pd.read_parquet(out2 / "detection.parquet")["time"]
    assert t2.iloc[0] == 0.0 and t2.iloc[-1] == pytest.approx(1.999)


def test_validate_column_named_in_errors_and_time_like_columns(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = pd.read_csv(recording).head(400)
    f["timestamp"] = f["time"] * 1e3
    src = tmp_path / "r.csv"
    f.to_csv(src, index=False)
    assert main(["validate", str(src), "--column", "nope", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "'nope'" in err and "'residual'" not in err
    for col in ("time", "timestamp"):
        out = tmp_path / col
        assert main(["validate", str(src), "--column", col, "--out", str(out)]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["column"] == col and s["n"] == 400 and s["fs"] == pytest.approx(1000.0)
        # A ramp is the opposite of white noise.
        assert s["white"] is False


@pytest.mark.parametrize("suffix", [".csv.bz2", ".csv.xz", ".csv.gz", ".tsv", ".CSV.XZ", ".pq"])
def test_cli_accepts_validate_file_suffixes(recording: Path, tmp_path: Path, suffix: str) -> None:
    from validation._files import _CSV_SUFFIXES, _PARQUET_SUFFIXES

    assert suffix.lower().endswith(_CSV_SUFFIXES + _PARQUET_SUFFIXES)
    f = pd.read_csv(recording).head(300)
    src = tmp_path / f"rec{suffix}"
    if suffix == ".pq":
        f.to_parquet(src, index=False)
    else:
        compression: Literal["xz", "infer"] = "xz" if suffix == ".CSV.XZ" else "infer"
        f.to_csv(src, index=False, sep="\t" if suffix == ".tsv" else ",", compression=compression)
    out = tmp_path / "v"
    assert main(["validate", str(src), "--column", "pressure", "--out", str(out)]) == 0
    assert json.loads((out / "summary.json").read_text())["n"] == 300


def test_cli_suffix_set_is_validation_s(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    from validation._files import _CSV_SUFFIXES, _PARQUET_SUFFIXES

    bad = tmp_path / "rec.txt"
    bad.write_text("time,residual\n0,1\n")
    assert main(["validate", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    for s in _CSV_SUFFIXES + _PARQUET_SUFFIXES:
        assert s in err
    # .csv.zst is accepted by suffix; reading it needs the optional zstandard package.
    zst = tmp_path / "rec.csv.zst"
    if importlib.util.find_spec("zstandard") is not None:
        rng = np.random.default_rng(1)
        frame = pd.DataFrame({"time": np.arange(300) / 1e3, "residual": rng.standard_normal(300)})
        frame.to_csv(zst, index=False)
        assert main(["validate", str(zst), "--out", str(tmp_path / "z")]) == 0
    else:
        zst.write_bytes(b"not zstd")
        assert main(["validate", str(zst), "--out", str(tmp_path / "z")]) == 2
        err = capsys.readouterr().err.strip()
        assert "FILE must be" not in err and "could not be read" in err and "\n" not in err
