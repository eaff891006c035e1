"""Eq. (41) with hysteresis, and the composed AdaptiveGLRT."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from detectors import AdaptiveGLRT, HysteresisAlarm, WindowedGLRT, adaptive_cusum, detection_metrics


def eq41_reference(x, delta, h, gamma0):
    # docs/MODEL.md#eq41, written out literally
    gamma, g, out = gamma0, 0.0, []
    for xk in x:
        e = xk - gamma
        gamma = xk - np.sign(e) * min(abs(e), delta)
        g = min(h, max(0.0, g + e))
        out.append(g)
    return np.array(out)


@settings(max_examples=50, deadline=None)
@given(
    x=st.lists(st.floats(0, 200), min_size=1, max_size=300),
    delta=st.floats(0.1, 100),
    h=st.floats(1, 200),
    gamma0=st.floats(0, 100),
)
def test_adaptive_cusum_matches_note_4(x, delta, h, gamma0):
    g = adaptive_cusum(np.array(x), delta=delta, h=h, gamma0=gamma0)
    np.testing.assert_allclose(g, eq41_reference(x, delta, h, gamma0), rtol=1e-12, atol=1e-12)
    assert np.all((g >= 0) & (g <= h))


def test_adaptive_cusum_2d_rows():
    x = np.abs(np.random.default_rng(0).normal(size=(3, 50))) * 40
    g = adaptive_cusum(x)
    for i in range(3):
        np.testing.assert_array_equal(g[i], adaptive_cusum(x[i]))


def test_hysteresis_rises_above_h1_falls_below_h2():
    g = np.array([0, 10, 31, 20, 16, 14, 20, 31, 29, 14.9])
    r = HysteresisAlarm(30).run(g)
    assert list(r.alarm) == [False, False, True, True, True, False, False, True, True, False]
    assert list(r.alarms) == [2, 7]


@pytest.mark.parametrize("mode", ["sliding", "growing"])
def test_adaptive_glrt_is_the_composition(mode):
    rng = np.random.default_rng(8)
    x = 50.0 + rng.normal(size=3000)
    x[1500:2200] += 0.8
    w = 200
    det = AdaptiveGLRT(delta=20, h=60, gamma0=15, h1=20, window=w, mode=mode)
    res, glrt = det.run_with_glrt(x)
    ref_glrt = WindowedGLRT(w, mode=mode).run(x).statistic
    np.testing.assert_array_equal(glrt, ref_glrt)
    g = adaptive_cusum(ref_glrt[w - 1 :], delta=20, h=60, gamma0=15)
    np.testing.assert_array_equal(res.statistic[w - 1 :], g)
    assert np.all(res.statistic[: w - 1] == 0)
    np.testing.assert_array_equal(res.alarm, HysteresisAlarm(20).run(res.statistic).alarm)


def test_adaptive_glrt_detects_and_reverts_a_pulse_fault():
    # DC far above the noise, a pulse of mean and variance change (cf. Fig. 9)
    rng = np.random.default_rng(14)
    n, dt = 20000, 1e-3
    x = 3.0e3 + 0.1 * rng.normal(size=n)
    x[14000:15000] += 0.08 + 0.05 * rng.normal(size=1000)
    # the growing reading of docs/MODEL.md#eq40-windowing (data from the start of the
    # stream) reverts once; the sliding window sees the fault's end as a new change
    res = AdaptiveGLRT(window=1200, mode="growing").run(x)
    m = detection_metrics(res.alarm, [(14000, 15000)], dt=dt)
    row = m.faults.iloc[0]
    assert row.detected and row.detection_delay < 0.5
    assert row.reverted and row.reversion_time < 0.5
    assert m.false_alarms == 0


def test_rising_threshold_above_the_upper_bound_is_rejected():
    # g is clipped to [0, h]: h1 > h could never alarm
    with pytest.raises(ValueError, match="must not exceed the upper bound"):
        AdaptiveGLRT(h=10.0, h1=30.0, window=50).run(np.zeros(100))
