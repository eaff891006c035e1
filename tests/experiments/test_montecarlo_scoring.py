"""How the benchmark scores a run: a false alarm before the onset is never a detection.

A threshold-crossing detector is scored from one pass at threshold ``inf``. Without care, a
statistic that crossed before the onset and stays up would count as a detection at the
onset (delay 0): River ADWIN's grid statistic is a running maximum, so every pre-onset
false alarm became a "detection". The rule (docs/benchmark.md, "How a run is scored"): a
detector that restarts after an alarm is restarted after the false alarm and its first
alarm at or after the onset is the detection; for a level alarm the detection is the first
new upward crossing of the threshold at or after the onset.

The plugins are plain functions of |z|, so the expected scores are computed here from the
standardised residual, without the chunk runner.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark
from nhms_env.experiments.montecarlo._chunk import segments, simulate_residuals
from nhms_env.experiments.montecarlo._passes import first_rise

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner

HERE = Path(__file__).parent
RUNS = 3
LEAK = "leak_step_0.2"
#: |z| > 1 happens on about a third of the samples of the standardised residual, so every
#: run alarms before the onset at this threshold; |z| > 30 never happens.
LOW = 1.0


@pytest.fixture
def plugins(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.syspath_prepend(str(HERE))
    import mc_plugins

    return mc_plugins


def _expected(cfg: BenchmarkConfig, h: float) -> dict[str, list[float]]:
    """Per leak run at threshold ``h``: the pre-onset false alarm, and each plugin's delay."""
    j = [s.name for s in cfg.scenarios].index(LEAK)
    res = simulate_residuals(cfg, j, 0, RUNS)
    seg = segments(cfg, j, res.shape[1])
    assert seg.k_on is not None and seg.k_end is not None
    dt = 1e-3
    keys = ("false_alarm", "latch", "restarting", "restarting_per_threshold", "edge")
    out: dict[str, list[float]] = {k: [] for k in keys}
    for x in res:
        z = np.abs((x[10000:] - x[1000:10000].mean()) / x[1000:10000].std(ddof=1))
        z[: seg.warm] = -np.inf  # the warm-up every detector skips
        above = z > h
        out["false_alarm"].append(float(above[seg.warm : seg.k_on].any()))
        fault = np.flatnonzero(above[seg.k_on : seg.k_end])
        # The latch stays up after a pre-onset alarm: it never alarms anew.
        first = fault[0] * dt if fault.size else np.nan
        out["latch"].append(np.nan if out["false_alarm"][-1] else first)
        # Restarted after each alarm, the restarting latch alarms on every |z| > h.
        out["restarting"].append(first)
        out["restarting_per_threshold"].append(first)
        # A level alarm's detection is a new upward crossing: above now, not the sample before.
        rise = np.flatnonzero(above[seg.k_on : seg.k_end] & ~above[seg.k_on - 1 : seg.k_end - 1])
        out["edge"].append(rise[0] * dt if rise.size else np.nan)
    return out


@pytest.mark.parametrize("h", [LOW, 30.0])
def test_a_false_alarm_before_the_onset_is_not_a_detection(plugins, h: float) -> None:
    names = {
        "latch": f"mc_plugins:Latch@{h}",
        "restarting": f"mc_plugins:RestartingLatch@{h}",
        "restarting_per_threshold": f"mc_plugins:RestartingLatchPerThreshold@{h}",
        "edge": f"mc_plugins:Shewhart@{h}",
    }
    cfg = BenchmarkConfig.from_names(
        runs=RUNS,
        chunk_size=RUNS,
        scenarios=f"fault_free,{LEAK}",
        detectors=",".join(names.values()),
    )
    res = run_benchmark(cfg, workers=1, progress=False)
    runs = res.to_frame("runs")
    exp = _expected(cfg, h)
    if h == LOW:
        assert exp["false_alarm"] == [1.0] * RUNS  # the case under test occurs in every run
    else:
        assert exp["false_alarm"] == [0.0] * RUNS and np.isnan(exp["restarting"]).all()
    roc = res.to_frame("roc")
    for key, name in names.items():
        mine = runs[(runs.detector == name) & (runs.scenario == LEAK)].sort_values("run")
        assert mine["false_alarm"].tolist() == [bool(v) for v in exp["false_alarm"]]
        np.testing.assert_allclose(mine["delay_s"].to_numpy(), exp[key], rtol=0, atol=1e-9)
        at = roc[(roc.detector == name) & (roc.scenario == LEAK) & np.isclose(roc.threshold, h)]
        assert float(at["p_detect"].iloc[0]) == pytest.approx(np.isfinite(exp[key]).mean())
    if h == LOW:
        latch = runs[(runs.detector == names["latch"]) & (runs.scenario == LEAK)]
        assert latch["delay_s"].isna().all()  # on main: 0.0, a "detection" at the onset


def test_cli_scores_a_pre_onset_false_alarm_as_a_false_alarm(
    nhms: NhmsRunner, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Through the real ``nhms`` entry point: the latch's pre-onset alarms are no detections."""
    monkeypatch.setenv("PYTHONPATH", f"{HERE}:{Path(__file__).parents[2]}")
    out = tmp_path / "bench"
    run = nhms(
        "benchmark",
        "--runs",
        "2",
        "--scenarios",
        f"fault_free,{LEAK}",
        "--detectors",
        f"mc_plugins:Latch@{LOW}",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    assert run.returncode == 0, run.stderr
    runs = pd.read_csv(out / "runs.csv")
    leak = runs[runs.scenario == LEAK]
    assert len(leak) == 2 and leak["false_alarm"].all()
    assert leak["delay_s"].isna().all()
    summary = pd.read_csv(out / "summary.csv").set_index("scenario")
    assert summary.loc[LEAK, "p_detect"] == 0.0


@given(
    level=st.lists(st.booleans(), max_size=40),
    lo=st.integers(0, 45),
    width=st.integers(0, 45),
)
def test_first_rise_is_the_first_sample_switching_on(level, lo, width) -> None:
    a = np.asarray(level, dtype=bool)
    hi = lo + width
    got = first_rise(a, lo, hi)
    want = -1
    for i in range(lo, min(hi, a.size)):
        if a[i] and not (i > 0 and a[i - 1]):
            want = i - lo
            break
    assert got == want
