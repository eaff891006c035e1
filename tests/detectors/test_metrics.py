"""Detection metrics and ARL estimates."""

import numpy as np
import pytest
from scipy import stats

from detectors import arl_estimate, detection_metrics, run_lengths


def test_detection_metrics_hand_example():
    alarm = np.zeros(100, bool)
    alarm[5:7] = True  # false alarm before the fault
    alarm[23:45] = True  # fault 1 (20, 40): delay 3, reverts at 45
    alarm[90:95] = True  # fault 2 (60, 80) missed; false alarm at 90
    m = detection_metrics(alarm, [(20, 40), (60, 80)], dt=0.01)
    f = m.faults
    assert list(f.detected) == [True, False] and list(f.missed) == [False, True]
    assert f.detection_delay[0] == pytest.approx(0.03)
    assert f.reversion_time[0] == pytest.approx(0.05)
    assert np.isnan(f.detection_delay[1]) and np.isnan(f.reversion_time[1])
    assert m.false_alarms == 2
    free_s = 60 * 0.01
    assert m.false_alarm_rate_per_hour == pytest.approx(2 / (free_s / 3600))
    s = m.summary()
    assert s.detected[0] == 1 and s.missed[0] == 1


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


def test_arl_interval_covers_geometric_mean():
    # 200 repetitions of a 60-run ARL estimate: 95% intervals cover the truth
    rng = np.random.default_rng(12)
    p, reps = 1 / 50, 200
    cover = 0
    for _ in range(reps):
        rl = rng.geometric(p, size=60)
        ci = arl_estimate(rl, 0.95)
        cover += ci.ci_low[0] <= 50 <= ci.ci_high[0]
    lo, hi = stats.binom.interval(0.999, reps, 0.95)
    assert lo - 6 <= cover <= hi  # the t interval is slightly liberal for skewed data


def test_arl_censored_exponential():
    rng = np.random.default_rng(3)
    raw = rng.geometric(1 / 200, size=2000)
    horizon = 300
    censored = raw > horizon
    rl = np.minimum(raw, horizon)
    ci = arl_estimate(rl, 0.999, censored=censored)
    assert ci.method[0] == "exponential-censored"
    assert ci.ci_low[0] <= 200 <= ci.ci_high[0]


def test_run_lengths():
    a = np.array([[False, False, True, True], [False, False, False, False]])
    lengths, cens = run_lengths(a)
    assert list(lengths) == [3, 4] and list(cens) == [False, True]
    with pytest.raises(ValueError, match="run_lengths"):
        arl_estimate([0, 3])
    with pytest.raises(ValueError, match="confidence"):
        arl_estimate([1, 3], confidence=1.0)


def test_arl_interval_never_goes_below_one_sample():
    out = arl_estimate([10, 20, 30])
    assert out["ci_low"].iloc[0] >= 1.0
    assert out["ci_high"].iloc[0] > out["arl"].iloc[0]
