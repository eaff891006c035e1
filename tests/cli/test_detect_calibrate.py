"""``nhms detect --calibrate START:END --arl0 SECONDS``: thresholds calibrated on a fault-free
stretch of the recording (detectors.calibrate_threshold), then detection at them."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from detectors import WindowedGLRT, calibrate_threshold
from nhms_env.cli import main
from nhms_env.experiments import detect_recording

#: A 21-sample Eq. (40) window keeps each calibration to seconds.
FAST = ["--window", "0.02", "--h", "1000", "--calibration-samples", "5e6"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("rec") / "sim"
    args = ["simulate", "--out", str(d), "--duration", "4", "--valve", "0.4e-3", "--quiet"]
    assert main([*args, "--leak", "3,0.2"]) == 0
    return d / "recording.csv"


def test_calibrated_detection_through_the_cli(
    nhms: Callable[..., object], recording: Path, tmp_path: Path
) -> None:
    out = tmp_path / "d"
    r = nhms(
        "detect", str(recording), "--out", str(out), *FAST, "--calibrate", "0.5:2.5",
        "--arl0", "1", "--calibration-refits", "5", "--quiet",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr  # type: ignore[attr-defined]
    s = json.loads((out / "summary.json").read_text())
    cal = s["calibration"]
    assert cal["stretch_s"] == [0.5, 2.5] and cal["samples"] == 2000
    assert cal["stretch_first_time_s"] == pytest.approx(0.5)
    assert cal["stretch_last_time_s"] == pytest.approx(2.499)
    assert cal["arl0_target_s"] == 1.0 and cal["model"]["kind"] == "AR"
    assert len(cal["model"]["coefficients"]) == cal["model"]["order"]
    for name, param, key in (
        ("fixed_alarm", "threshold", "threshold"),
        ("adaptive_alarm", "h1", "h1"),
    ):
        c = cal[name]
        assert c["parameter"] == param and c["bootstrap_refits"] <= 5
        # the detectors ran at the calibrated thresholds
        assert s[key] == pytest.approx(c["threshold"])
        assert 0 < c["arl0_low_s"] < c["arl0_high_s"]
    assert s["h2"] == pytest.approx(s["h1"] / 2)
    table = pd.read_parquet(out / "detection.parquet")
    np.testing.assert_array_equal(table["fixed_alarm"], table["glrt"] > s["threshold"])
    text = (out / "calibration.txt").read_text().strip()
    assert text in r.stdout and "AR(" in text and "ARL0 in [" in text  # type: ignore[attr-defined]
    frame = pd.read_csv(out / "calibration.csv")
    assert list(frame["detector"]) == ["fixed_alarm", "adaptive_alarm"]


def test_the_stretch_is_start_to_end_and_the_seed_fixes_the_result(
    recording: Path, tmp_path: Path
) -> None:
    """The threshold is calibrate_threshold's on exactly the samples START <= time < END."""
    res = detect_recording(
        recording, tmp_path / "d", window=0.02, calibrate="0.5:2.5", arl0=0.5,
        calibrate_for="fixed", seed=3, calibration_samples=4e6, calibration_refits=0,
    )  # fmt: skip
    assert res.calibration is not None and list(res.calibration.results) == ["fixed_alarm"]
    x = res.table["residual"].to_numpy()
    own = calibrate_threshold(
        WindowedGLRT(21, threshold=100.0), x[500:2500], arl0=0.5, fs=1000.0,
        seed=np.random.SeedSequence(3).spawn(1)[0], max_samples=4e6, n_boot=0,
    )  # fmt: skip
    assert res.threshold == own.threshold
    assert res.h1 == 30.0  # not calibrated: the default
    other = detect_recording(
        recording, tmp_path / "e", window=0.02, calibrate=(0.5, 2.5), arl0=0.5,
        calibrate_for="fixed", seed=4, calibration_samples=4e6, calibration_refits=0,
    )  # fmt: skip
    assert other.threshold != res.threshold


def test_an_unreachable_arl0_names_the_bound(recording: Path, tmp_path: Path) -> None:
    # g of Eq. (41) is clipped at h: with h = 2 no h1 gives an ARL0 of 100 s.
    with pytest.raises(ValueError, match=r"adaptive_alarm, --h1.*raise"):
        detect_recording(
            recording, tmp_path / "d", window=0.02, h=2.0, calibrate="0.5:2.5", arl0=100.0,
            calibrate_for="adaptive", calibration_samples=4e6, calibration_refits=0,
        )  # fmt: skip
    assert not (tmp_path / "d").exists()


BAD = [
    (["--calibrate", "0.5:2.5"], "--calibrate needs --arl0"),
    (["--arl0", "10"], "--arl0 needs --calibrate"),
    (["--calibrate", "0.5:2.5", "--arl0", "1", "--threshold", "50"], "--threshold cannot"),
    (["--calibrate", "0.5:2.5", "--arl0", "1", "--h1", "5"], "--h1 cannot"),
    (["--calibrate", "0.5-2.5", "--arl0", "1"], "START:END"),
    (["--calibrate", "0.5:2.5:3", "--arl0", "1"], "START:END"),
    (["--calibrate", "a:b", "--arl0", "1"], "two numbers"),
    (["--calibrate", "0.5:nan", "--arl0", "1"], "finite"),
    (["--calibrate", "2:1", "--arl0", "1"], "END must be after START"),
    (["--calibrate", "1:1", "--arl0", "1"], "END must be after START"),
    (["--calibrate", "3.5:10", "--arl0", "1"], "outside the recording"),
    (["--calibrate=-5:1", "--arl0", "1"], "outside the recording"),
    (["--calibrate", "0.5:0.6", "--arl0", "1"], "at least 200"),
    (["--calibrate", "2.5:3.5", "--arl0", "1"], "not fault-free"),
    (["--calibrate", "0.5:2.5", "--arl0", "nan"], "--arl0"),
    (["--calibrate", "0.5:2.5", "--arl0", "inf"], "--arl0"),
    (["--calibrate", "0.5:2.5", "--arl0", "0"], "--arl0"),
    (["--calibrate", "0.5:2.5", "--arl0", "-1"], "--arl0"),
    (["--calibrate", "0.5:2.5", "--arl0", "1e12"], "at most"),
    (["--calibrate", "0.5:2.5", "--arl0", "1", "--calibration-refits", "-1"], "refits"),
]


@pytest.mark.parametrize(("args", "needle"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_calibration_errors_are_one_line_and_write_nothing(
    nhms: Callable[..., object], recording: Path, tmp_path: Path, args: list[str], needle: str
) -> None:
    out = tmp_path / "d"
    r = nhms("detect", str(recording), "--out", str(out), *FAST, *args, "--quiet")
    r.assert_user_error(needle)  # type: ignore[attr-defined]
    assert not out.exists()


def test_explicit_thresholds_still_work_without_calibration(
    recording: Path, tmp_path: Path
) -> None:
    res = detect_recording(recording, tmp_path / "d", threshold=math.inf, h1=12.0)
    assert (res.threshold, res.h1, res.h2, res.calibration) == (math.inf, 12.0, 6.0, None)
    assert "calibration" not in json.loads((tmp_path / "d" / "summary.json").read_text())
