"""validate_recording and detect_recording return what ``nhms validate`` / ``nhms detect`` print."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from matplotlib.figure import Figure

from nhms_env.cli import main
from nhms_env.experiments import (
    RecordingDetection,
    RecordingValidation,
    detect_recording,
    validate_recording,
)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("rec") / "sim"
    args = ["simulate", "--out", str(d), "--duration", "2", "--valve", "0.4e-3", "--quiet"]
    assert main([*args, "--leak", "1.3,0.2"]) == 0
    return d / "recording.csv"


def test_validation_result(recording: Path, tmp_path: Path) -> None:
    res = validate_recording(recording, tmp_path / "v")
    assert isinstance(res, RecordingValidation)
    s = json.loads((tmp_path / "v" / "summary.json").read_text())
    assert res.valid_fraction == pytest.approx(s["valid_fraction"])
    assert res.median_validity_ratio == pytest.approx(s["median_validity_ratio"])
    assert (res.is_white, res.is_normal) == (s["white"], s["normal"])
    text = res.summary()
    assert text.startswith(res.report.summary()) and "samples valid" in text.splitlines()[-1]
    assert (tmp_path / "v" / "validation.txt").read_text().strip() == text
    assert len(res.to_frame()) > 0 and isinstance(res.plot(), Figure)


def test_detection_result(recording: Path, tmp_path: Path) -> None:
    res = detect_recording(recording, tmp_path / "d", h1=math.inf)
    assert isinstance(res, RecordingDetection)
    table = res.to_frame()
    assert table.equals(pd.read_parquet(tmp_path / "d" / "detection.parquet"))
    assert (res.h1, res.h2) == (math.inf, math.inf)
    assert math.isnan(res.first_alarm("adaptive_alarm"))
    lines = res.summary().splitlines()
    assert lines[1].startswith("adaptive_alarm") and "never" in lines[1]
    fixed = table["time"][table["fixed_alarm"]]
    t = res.first_alarm("fixed_alarm")
    assert (math.isnan(t) and fixed.empty) or t == fixed.iloc[0]
    assert res.metrics is not None and set(res.metrics["detector"]) >= {"fixed_alarm"}
    assert isinstance(res.plot(), Figure)
