"""The ``nhms`` command line at its edges, through the real console script.

Bad arguments and bad files end in exit status 2 with one line on stderr and nothing changed
outside ``--out``; non-finite numbers are written in the documented way; arguments that look
like options (negative numbers) or hold spaces (column names) are accepted.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import pytest

from nhms_env.cli import main
from nhms_env.experiments.recordings import parse_column_map

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner, Snapshot


def _strict_json(path: Path) -> Any:
    """Parse a JSON output, refusing the non-standard NaN/Infinity literals."""

    def refuse(token: str) -> None:
        raise AssertionError(f"{path.name} holds the non-standard literal {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


@pytest.fixture(scope="module")
def frame(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    d = tmp_path_factory.mktemp("rec") / "sim"
    args = ["simulate", "--out", str(d), "--duration", "2.5", "--leak", "1.5,0.1,2", "--quiet"]
    assert main(args) == 0
    return pd.read_csv(d / "recording.csv")


def _write(frame: pd.DataFrame, path: Path) -> Path:
    frame.to_csv(path, index=False)
    return path


# -- non-finite numbers in the outputs -------------------------------------------------------


def test_validate_with_zero_supply_writes_inf_as_documented(
    frame: pd.DataFrame, tmp_path: Path, nhms: NhmsRunner, snapshot: Snapshot
) -> None:
    src = _write(frame.assign(supply=0.0), tmp_path / "rec.csv")
    out = tmp_path / "v"
    r = nhms("validate", str(src), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert "median validity ratio sigma/(p - y2) = inf" in r.stdout
    s = _strict_json(out / "summary.json")
    assert s["median_validity_ratio"] == "inf" and s["valid_fraction"] == 0.0
    assert "= inf" in (out / "validation.txt").read_text()
    names = {p.name for p in out.iterdir()}
    assert names == {
        ".nhms-output.json",
        "summary.json",
        "validation.txt",
        "validation.csv",
        "validation.parquet",
        "validation.png",
    }


def test_detect_infinite_thresholds_never_alarm_and_are_written_as_inf(
    frame: pd.DataFrame, tmp_path: Path, nhms: NhmsRunner
) -> None:
    src = _write(frame.assign(supply=0.0), tmp_path / "rec.csv")
    out = tmp_path / "d"
    # 1e309 is beyond the largest float: it reads as inf, "never alarm" for every threshold.
    r = nhms("detect", str(src), "--threshold", "1e309", "--h1", "inf", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "first alarm: never; alarm on 0 of 2500 samples" in r.stdout
    assert r.stdout.count("never") == 2
    s = _strict_json(out / "summary.json")
    assert (s["threshold"], s["h1"], s["h2"]) == ("inf", "inf", "inf")
    assert s["median_validity_ratio"] == "inf"
    table = pd.read_csv(out / "detection.csv")
    assert np.isinf(table["validity_ratio"]).all()  # CSV: the text inf
    assert "inf" in (out / "detection.csv").read_text()
    assert pd.read_parquet(out / "detection.parquet")["validity_ratio"].map(np.isinf).all()
    assert not table["fixed_alarm"].any() and not table["adaptive_alarm"].any()
    m = pd.read_csv(out / "metrics.csv")
    assert not m["detected"].any()
    for name in ("alarms.csv", "detection.png", "glrt.png", "residual.png", "metrics.parquet"):
        assert (out / name).stat().st_size > 0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--window", "inf"], "--window"),
        (["--window", "1e309"], "--window"),
        (["--window", "1e308"], "--window"),  # finite, but 1e308 s / 1 ms overflows
        (["--fs", "1e309"], "--fs"),
        (["--delta", "1e309"], "--delta"),
        (["--h", "nan"], "--h"),
        (["--gamma0", "-inf"], "--gamma0"),
        (["--h2", "-1e-3"], "--h2"),
        (["--threshold", "nan"], "--threshold"),
        (["--threshold", "-inf"], "--threshold"),
        (["--window", "2", "--window", "3"], "given more than once"),
    ],
)
def test_detect_overflowing_and_non_finite_arguments(
    frame: pd.DataFrame,
    tmp_path: Path,
    nhms: NhmsRunner,
    snapshot: Snapshot,
    args: list[str],
    needle: str,
) -> None:
    src = _write(frame, tmp_path / "rec.csv")
    before = snapshot(tmp_path)
    r = nhms("detect", str(src), *args, "--out", str(tmp_path / "d"))
    r.assert_user_error(needle)
    assert snapshot(tmp_path) == before and not (tmp_path / "d").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["--valve", "-1e-3"],
        ["--valve", "-.5e-3"],
        ["--leak", "0.2,0.1", "--valve", "-0.0016"],
    ],
)
def test_negative_option_values_are_numbers(
    tmp_path: Path, nhms: NhmsRunner, args: list[str]
) -> None:
    out = tmp_path / "s"
    r = nhms("simulate", "--duration", "0.3", *args, "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    valve = pd.read_csv(out / "recording.csv")["valve"]
    assert (valve < 0).all()


def test_negative_gamma0_reaches_the_detector(
    frame: pd.DataFrame, tmp_path: Path, nhms: NhmsRunner
) -> None:
    src = _write(frame, tmp_path / "rec.csv")
    r = nhms("detect", str(src), "--gamma0", "-5", "--out", str(tmp_path / "d"))
    assert r.returncode == 0, r.stderr


# -- column names -----------------------------------------------------------------------------


def test_columns_with_spaces_commas_and_equals_are_mapped(
    frame: pd.DataFrame, tmp_path: Path, nhms: NhmsRunner
) -> None:
    renamed = frame.rename(
        columns={"pressure": "Load pressure [bar]", "valve": " valve ", "supply": "p_s, bar=abs"}
    )
    src = _write(renamed, tmp_path / "rec.csv")
    out = tmp_path / "v"
    r = nhms(
        "detect",
        str(src),
        "--columns",
        "Load pressure [bar]=pressure",
        "--columns",
        '" valve "=valve,"p_s, bar=abs"=supply',
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    got = pd.read_parquet(out / "detection.parquet")
    assert len(got) == len(frame)


def test_parse_column_map_quoting_and_refusals() -> None:
    assert parse_column_map(['"a, b"=pressure', " c = valve , d=supply"]) == {
        "a, b": "pressure",
        "c": "valve",
        "d": "supply",
    }
    assert parse_column_map(['" x "=time', '"say ""hi"""=residual']) == {
        " x ": "time",
        'say "hi"': "residual",
    }
    for bad, needle in [
        (["a"], "OLD=NEW"),
        (["a=b=c"], "OLD=NEW"),
        (['"a=pressure'], "unterminated"),
        (["a=nope"], "must be one of"),
        (["=pressure"], "empty"),
        (["a=pressure,b=pressure"], "both"),
        (["a=pressure", "a=valve"], "twice"),
        (['a"b"=pressure'], "quote the whole name"),
        (['a"b=pressure'], "unterminated"),
    ]:
        with pytest.raises(ValueError, match=needle):
            parse_column_map(bad)


# -- bad files --------------------------------------------------------------------------------


def _bad_files(frame: pd.DataFrame, d: Path) -> dict[str, tuple[Path, str]]:
    """name -> (path, a needle its one-line error must hold)."""
    head = frame.head(600)
    files: dict[str, tuple[Path, str]] = {}
    (d / "empty.csv").write_bytes(b"")
    files["empty"] = (d / "empty.csv", "empty.csv")
    (d / "binary.csv").write_bytes(np.random.default_rng(0).bytes(4000))
    files["binary"] = (d / "binary.csv", "binary.csv")
    (d / "binary.parquet").write_bytes(np.random.default_rng(1).bytes(4000))
    files["binary parquet"] = (d / "binary.parquet", "binary.parquet")
    (d / "folder.csv").mkdir()
    files["directory"] = (d / "folder.csv", "is a directory")
    os.mkfifo(d / "fifo.csv")
    files["fifo"] = (d / "fifo.csv", "not a regular file")
    files["missing"] = (d / "missing.csv", "does not exist")
    files["wrong columns"] = (_write(head.drop(columns="valve"), d / "cols.csv"), "'valve'")
    nan = head.assign(pressure=head["pressure"].where(head.index != 9))
    files["NaN"] = (_write(nan, d / "nan.csv"), "row 9")
    inf = head.assign(supply=head["supply"].where(head.index != 11, np.inf))
    files["inf"] = (_write(inf, d / "inf.csv"), "row 11")
    text = head.assign(valve=head["valve"].astype(object).where(head.index != 13, "1,6 mm"))
    files["text"] = (_write(text, d / "text.csv"), "row 13")
    files["huge time"] = (_write(head.assign(time=head["time"] * 1e306), d / "ht.csv"), "window")
    files["tiny time"] = (_write(head.assign(time=head["time"] * 1e-300), d / "tt.csv"), "window")
    files["header only"] = (_write(head.head(0), d / "header.csv"), "no data rows")
    return files


BAD = (
    "empty|binary|binary parquet|directory|fifo|missing|wrong columns|NaN|inf|text|"
    "huge time|tiny time|header only"
).split("|")


@pytest.fixture(scope="module")
def bad_files(
    frame: pd.DataFrame, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, tuple[Path, str]]:
    return _bad_files(frame, tmp_path_factory.mktemp("bad"))


@pytest.mark.parametrize("case", BAD)
def test_bad_file_is_one_line(
    bad_files: dict[str, tuple[Path, str]],
    tmp_path: Path,
    nhms: NhmsRunner,
    snapshot: Snapshot,
    case: str,
) -> None:
    path, needle = bad_files[case]
    # Both subcommands read files the same way; alternate them to keep the run short (the
    # in-process sweep below runs both on every file).
    cmd = "detect" if BAD.index(case) % 2 else "validate"
    if case in ("huge time", "tiny time") and cmd == "validate":
        cmd = "detect"  # validate accepts any uniform time axis
    root = path.parent
    before, here = snapshot(root), snapshot(tmp_path)
    r = nhms(cmd, str(path), "--out", str(tmp_path / "o"), "--quiet", timeout=120.0)
    r.assert_user_error(needle)
    assert snapshot(root) == before and snapshot(tmp_path) == here
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("cmd", ["validate", "detect"])
def test_every_bad_file_in_process(
    bad_files: dict[str, tuple[Path, str]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    cmd: str,
) -> None:
    for case, (path, needle) in bad_files.items():
        if cmd == "validate" and case in ("huge time", "tiny time"):
            continue
        rc = main([cmd, str(path), "--out", str(tmp_path / "o"), "--quiet"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and "\n" not in err and needle in err, (case, rc, err)
        assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_unreadable_file(frame: pd.DataFrame, tmp_path: Path) -> None:
    src = _write(frame.head(300), tmp_path / "rec.csv")
    os.chmod(src, 0)
    cmd = [str(Path(sys.executable).with_name("nhms"))]
    if os.geteuid() == 0:
        # root reads anything: drop the capabilities that let it (util-linux's setpriv)
        caps = "-dac_override,-dac_read_search"
        cmd = ["setpriv", f"--inh-caps={caps}", f"--bounding-set={caps}", *cmd]
    r = subprocess.run(
        [*cmd, "validate", str(src), "--out", str(tmp_path / "o"), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, MPLBACKEND="Agg"),
        check=False,
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "cannot be read" in lines[0] and "ermission" in lines[0]
    assert not (tmp_path / "o").exists() and stat.S_IMODE(src.stat().st_mode) == 0
