"""Streaming equals batch for the windowed and adaptive GLRTs: update, run, chunked run."""

import copy

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from detectors import AdaptiveGLRT, FixedThresholdGLRT, WindowedGLRT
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
