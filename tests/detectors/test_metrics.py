"""Detection metrics, ARL intervals and false-alarm rate conversions."""

import math
from typing import Any, cast

import numpy as np
import pytest
from scipy import stats

from detectors import (
    CUSUM,
    ARLEstimate,
    DetectionResult,
    arl0_for_false_alarms_per_hour,
    arl0_samples,
    arl0_seconds,
    arl_estimate,
    arl_interval,
    detection_metrics,
    false_alarms_per_hour,
    run_lengths,
)


def test_detection_metrics_hand_example():
    alarm = np.zeros(100, bool)
    alarm[5:7] = True  # false alarm before the fault
    alarm[23:45] = True  # fault 1 (20, 40): delay 3, reverts at 45
    alarm[90:95] = True  # fault 2 (60, 80) missed; false alarm at 90
    m = detection_metrics(alarm, [(20, 40), (60, 80)], dt=0.01)
    f = m.faults
    assert list(f.detected) == [True, False] and list(f.missed) == [False, True]
    assert f.detection_delay[0] == pytest.approx(0.03)
    assert f.reversion_time[0] == pytest.approx(0.05) and not f.early_reversion[0]
    assert np.isnan(f.detection_delay[1]) and np.isnan(f.reversion_time[1])
    assert m.false_alarms == 2 and list(m.false_alarm_indices) == [5, 90]
    free_s = 60 * 0.01
    assert m.false_alarm_rate_per_hour == pytest.approx(2 / (free_s / 3600))
    s = m.summary_frame()
    assert s.detected[0] == 1 and s.missed[0] == 1 and s.false_alarms[0] == 2
    text = m.summary()
    assert isinstance(text, str) and "1 detected" in text and "2 false alarm" in text
    assert m.plot().axes


def test_alarm_on_before_the_fault_is_not_a_detection():
    # was: detected with delay 0 (the alarm rose at 10, before the fault at 20)
    alarm = np.zeros(60, bool)
    alarm[10:30] = True
    m = detection_metrics(alarm, [(20, 40)])
    assert not m.faults.detected[0] and m.false_alarms == 1
    # ... unless it falls and rises again inside the fault: a detection at the new edge
    alarm[31:35] = True
    m = detection_metrics(alarm, [(20, 40)])
    assert m.faults.detected[0] and m.faults.detection_index[0] == 31


def test_early_reversion_is_reported():
    # was: reversion time 0 (the first off sample at or after the end)
    alarm = np.zeros(60, bool)
    alarm[22:30] = True
    f = detection_metrics(alarm, [(20, 40)], dt=0.1).faults
    assert f.reverted[0] and f.early_reversion[0] and f.reversion_index[0] == 30
    assert f.reversion_time[0] == pytest.approx(-1.0)


def test_late_detection_within_grace_window():
    # a detection two samples after the fault end: a miss plus a false alarm without grace
    alarm = np.zeros(60, bool)
    alarm[42:45] = True
    plain = detection_metrics(alarm, [(20, 40)])
    assert plain.faults.missed[0] and plain.false_alarms == 1
    late = detection_metrics(alarm, [(20, 40)], dt=1e-3, grace=5e-3)
    assert late.faults.detected[0] and late.false_alarms == 0
    assert late.faults.detection_delay[0] == pytest.approx(22e-3)
    assert late.fault_free_time == pytest.approx((60 - 25) * 1e-3)


def test_grace_window_stops_at_the_next_fault():
    alarm = np.zeros(100, bool)
    alarm[52] = True
    m = detection_metrics(alarm, [(20, 40), (50, 60)], grace=0.02)
    assert not m.faults.detected[0] and m.faults.detected[1]


def test_restarting_detector_counts_every_alarm_sample():
    # CUSUM alarms on three consecutive samples: three events, read from the result
    res = CUSUM().run(np.array([0, 0, 9, 9, 9, 0, 0, 0.0]))
    assert list(np.flatnonzero(res.alarm)) == [2, 3, 4]
    m = detection_metrics(res, [(6, 8)])
    assert m.false_alarms == 3 and m.restarts
    assert detection_metrics(res.alarm, [(6, 8)]).false_alarms == 1  # plain array: edges
    assert detection_metrics(res.alarm, [(6, 8)], restarts=True).false_alarms == 3
    with pytest.raises(ValueError, match="restarts"):
        detection_metrics(res.alarm, [(6, 8)], restarts=cast(Any, "yes"))


def test_initial_alarm_of_a_chunk_is_respected():
    res = DetectionResult(np.zeros(5), np.array([True, True, False, False, False]), True)
    assert detection_metrics(res, [(3, 5)]).false_alarms == 0
    assert detection_metrics(res.alarm, [(3, 5)]).false_alarms == 1


def test_boolean_ground_truth_equals_intervals():
    rng = np.random.default_rng(0)
    alarm = rng.random(500) < 0.05
    truth = np.zeros(500, bool)
    truth[100:200] = True
    truth[300:310] = True
    a = detection_metrics(alarm, truth)
    b = detection_metrics(alarm, [(100, 200), (300, 310)])
    assert a.faults.equals(b.faults) and a.false_alarms == b.false_alarms


def test_alarm_still_on_at_end_is_not_reverted():
    alarm = np.zeros(50, bool)
    alarm[15:] = True
    f = detection_metrics(alarm, [(10, 20)]).faults
    assert f.detected[0] and not f.reverted[0] and np.isnan(f.reversion_time[0])


@pytest.mark.parametrize(
    ("alarm", "truth", "match"),
    [
        (np.zeros((2, 5), bool), [(0, 1)], "1-D"),
        (np.zeros(10, bool), [(5, 20)], "start"),
        (np.zeros(10, bool), [(1, 5), (4, 6)], "overlap"),
        (np.zeros(10, bool), np.zeros(9, bool), "one value per sample"),
        (np.zeros(10, bool), [(1, 2, 3)], "pair"),
    ],
)
def test_metrics_bad_input(alarm, truth, match):
    with pytest.raises(ValueError, match=match):
        detection_metrics(alarm, truth)
    with pytest.raises(ValueError, match="dt"):
        detection_metrics(np.zeros(3, bool), [(0, 1)], dt=0)
    with pytest.raises(ValueError, match="grace"):
        detection_metrics(np.zeros(3, bool), [(0, 1)], grace=-1.0)


def _coverage(n, reps, p, seed, warmup=0):
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(reps):
        rl = warmup + rng.geometric(p, size=n)
        est = arl_interval(rl, 0.95, warmup=warmup)
        hits += est.ci_low <= warmup + 1 / p <= est.ci_high
    return hits


@pytest.mark.parametrize("n", [5, 10, 30])
def test_arl_interval_coverage(n):
    # the Student-t interval covered 0.886 / 0.90 / 0.92 at n = 5 / 10 / 30 (issue 11)
    reps = 4000
    hits = _coverage(n, reps, 1 / 50, seed=n)
    # coverage >= 0.94: reject if the count is below the 0.1% quantile of Binomial(reps, 0.94)
    assert hits >= stats.binom.ppf(0.001, reps, 0.94), hits / reps


def test_arl_interval_with_warmup_covers():
    reps = 3000
    hits = _coverage(5, reps, 1 / 200, seed=3, warmup=1199)
    assert hits >= stats.binom.ppf(0.001, reps, 0.94), hits / reps


def test_arl_estimate_keeps_its_table():
    out = arl_estimate([10, 20, 30])
    assert list(out.columns) == [
        "n_runs",
        "n_alarms",
        "arl",
        "std",
        "se",
        "ci_low",
        "ci_high",
        "confidence",
        "method",
    ]
    assert out["ci_low"].iloc[0] >= 1.0
    assert out["ci_low"].iloc[0] < out["arl"].iloc[0] < out["ci_high"].iloc[0]
    assert out.method[0] == "geometric"


def test_arl_censored_exponential():
    rng = np.random.default_rng(3)
    raw = rng.geometric(1 / 200, size=2000)
    horizon = 300
    censored = raw > horizon
    rl = np.minimum(raw, horizon)
    est = arl_interval(rl, 0.999, censored=censored)
    assert isinstance(est, ARLEstimate) and est.method == "exponential-censored"
    assert est.ci_low <= 200 <= est.ci_high
    assert "exponential-censored" in est.summary()
    assert est.seconds(1000.0) == pytest.approx(
        (est.arl / 1e3, est.ci_low / 1e3, est.ci_high / 1e3)
    )
    none = arl_interval([5, 5], censored=[True, True])
    assert math.isinf(none.arl) and math.isinf(none.ci_high) and 0 < none.ci_low < 10


def test_run_lengths():
    a = np.array([[False, False, True, True], [False, False, False, False]])
    lengths, cens = run_lengths(a)
    assert list(lengths) == [3, 4] and list(cens) == [False, True]
    with pytest.raises(ValueError, match="run_lengths"):
        arl_estimate([0, 3])
    with pytest.raises(ValueError, match="confidence"):
        arl_estimate([1, 3], confidence=1.0)
    with pytest.raises(ValueError, match="warmup"):
        arl_interval([3, 4], warmup=3)


def test_false_alarm_rate_conversions():
    assert false_alarms_per_hour(3600.0) == 1.0
    assert arl0_for_false_alarms_per_hour(2.0) == 1800.0
    assert arl0_samples(3600.0, 1000.0) == 3.6e6
    assert arl0_seconds(3.6e6, 1000.0) == 3600.0
    for f, bad in [(false_alarms_per_hour, 0.0), (arl0_for_false_alarms_per_hour, -1.0)]:
        with pytest.raises(ValueError):
            f(bad)
    with pytest.raises(ValueError, match="fs"):
        arl0_samples(1.0, 0.0)
