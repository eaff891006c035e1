"""Streaming equals batch for every built-in detector: update, run, chunked run."""

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from detectors import (
    CUSUM,
    EWMA,
    GLRCUSUM,
    AdaptiveGLRT,
    FixedThresholdGLRT,
    HysteresisAlarm,
    VarianceCUSUM,
    WindowedGLRT,
)
from detectors.testing import signals


@st.composite
def _streams(draw):
    # ordinary signals, or the same moved across decades segment by segment (the
    # stream then re-bases its power-of-two scale, also mid-chunk)
    sig = draw(signals(min_size=20, max_size=500, level=1e3))
    x = sig.x.copy()
    if draw(st.booleans()):
        n_seg = draw(st.integers(2, 6))
        edges = sorted(draw(st.lists(st.integers(1, x.size - 1), min_size=n_seg, max_size=n_seg)))
        exps = draw(st.lists(st.integers(-300, 300), min_size=n_seg + 1, max_size=n_seg + 1))
        for (a, b), e in zip(zip([0, *edges], [*edges, x.size], strict=True), exps, strict=True):
            x[a:b] *= 10.0**e
    if draw(st.booleans()):
        x[: draw(st.integers(0, x.size // 3))] = 0.0
    return x


def _detectors(window, lo, hi, mode, threshold):
    return [
        WindowedGLRT(window, lo, hi, mode=mode, threshold=threshold),
        FixedThresholdGLRT(threshold, window, lo, hi, mode=mode),
        AdaptiveGLRT(
            delta=5.0, h=40.0, gamma0=5.0, h1=10.0, window=window, n0_min=lo, n0_max=hi, mode=mode
        ),
    ]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=_streams(),
    window=st.integers(4, 80),
    mode=st.sampled_from(["sliding", "growing"]),
    threshold=st.floats(1.0, 60.0),
    data=st.data(),
)
def test_update_equals_run_equals_chunked_run_bit_for_bit(x, window, mode, threshold, data):
    lo = data.draw(st.integers(2, window - 2))
    hi = data.draw(st.integers(lo, window - 2))
    cuts = sorted(set(data.draw(st.lists(st.integers(1, x.size - 1), max_size=8))))
    for det in _detectors(window, lo, hi, mode, threshold):
        whole = det.clone().run(x)
        d = det.clone()
        parts = [d.run(c) for c in np.split(x, cuts)]
        assert np.array_equal(np.concatenate([p.statistic for p in parts]), whole.statistic)
        assert np.array_equal(np.concatenate([p.alarm for p in parts]), whole.alarm)
        u = det.clone()
        stat = np.empty(x.size)
        alarm = np.empty(x.size, dtype=bool)
        for i, v in enumerate(x):
            stat[i] = u.update(v)
            alarm[i] = u.alarm
        assert np.array_equal(stat, whole.statistic), type(det).__name__
        assert np.array_equal(alarm, whole.alarm)
        assert u.alarm == d.alarm == bool(whole.alarm[-1])
        if isinstance(det, WindowedGLRT):
            assert u.best_jump == d.best_jump


def test_engine_state_persists_and_stays_bounded():
    # update does not rebuild an O(window) engine per call: the state holds it, its size
    # depends on the window only, and a 2-D run leaves the detector's own state untouched
    rng = np.random.default_rng(3)
    det = AdaptiveGLRT(window=300)
    det.run(rng.standard_normal(1000))
    before = copy.deepcopy(det._state)
    size = det._state.window.nbytes
    det.run(rng.standard_normal((3, 500)))
    assert np.array_equal(det._state.window.scr, before.window.scr)
    assert np.array_equal(det._state.ad, before.ad)
    for v in rng.standard_normal(2000):
        det.update(v)
    assert det._state.window.nbytes == size <= 40 * 300 * 8


def _compiled_update_detectors(h):
    return [
        CUSUM(h=h, mu0=0.3, sigma=2.0),
        CUSUM(h=h, two_sided=False),
        EWMA(L=h / 4.0, lam=0.2),
        EWMA(L=h / 4.0, exact_limits=False),
        VarianceCUSUM(h=h, two_sided=True, ratio=0.6),
        GLRCUSUM(window=7, h=h),
        GLRCUSUM(window=None, h=h, mu0=-0.2, sigma=0.5),
        HysteresisAlarm(h1=h, h2=h / 3.0),
    ]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.lists(st.floats(-50.0, 50.0), min_size=1, max_size=200),
    h=st.floats(1.0, 20.0),
    as_numpy=st.booleans(),
    data=st.data(),
)
def test_single_step_kernels_equal_run_bit_for_bit(x, h, as_numpy, data):
    # update() is one compiled call on the state arrays; it must give what run() gives,
    # for Python floats and numpy scalars alike, and so must a chunked run
    arr = np.asarray(x)
    cuts = sorted(set(data.draw(st.lists(st.integers(1, max(1, arr.size - 1)), max_size=5))))
    for det in _compiled_update_detectors(h):
        whole = det.clone().run(arr)
        u = det.clone()
        vals = arr if as_numpy else arr.tolist()
        stat, alarm = [], []
        for v in vals:
            stat.append(u.update(v))
            alarm.append(u.alarm)
        assert np.array_equal(np.array(stat), whole.statistic), repr(det)
        assert np.array_equal(np.array(alarm), whole.alarm), repr(det)
        d = det.clone()
        parts = [d.run(c) for c in np.split(arr, cuts) if c.size]
        assert np.array_equal(np.concatenate([p.statistic for p in parts]), whole.statistic)


def test_single_step_kernels_refuse_bad_samples_and_keep_their_state():
    rng = np.random.default_rng(4)
    x = rng.normal(size=50)
    for det in _compiled_update_detectors(5.0):
        ref = det.clone()
        ref.run(x)
        d = det.clone()
        d.run(x)
        for bad in (np.nan, np.inf, -np.inf, "1.0", 1e200):
            if bad == 1e200 and isinstance(d, HysteresisAlarm):
                continue  # a hysteresis alarm takes any finite statistic
            with pytest.raises(ValueError):
                d.update(bad)
        assert d.update(0.25) == ref.update(0.25), repr(det)
        assert d.alarm == ref.alarm
