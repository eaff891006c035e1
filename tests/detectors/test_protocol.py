"""The detector protocol: every built-in passes check_detector, broken ones fail it."""

import copy

import numpy as np
import pytest
from hypothesis import given, settings

import detectors as D
from detectors.base import Detector
from detectors.testing import DetectorCheckError, check_detector, signals

BUILT_IN = [
    D.CUSUM(),
    D.CUSUM(k=0.25, h=6.0, two_sided=False, mu0=1.0, sigma=2.0),
    D.GLRCUSUM(window=40, h=6.0),
    D.VarianceCUSUM(ratio=2.0, h=4.0, two_sided=True),
    D.VarianceCUSUM(ratio=0.5),
    D.EWMA(lam=0.2, L=3.0),
    D.EWMA(exact_limits=False),
    D.WindowedGLRT(window=50, threshold=25.0),
    D.WindowedGLRT(window=50, n0_min=5, n0_max=40, mode="growing", threshold=25.0),
    D.FixedThresholdGLRT(30.0, window=60),
    D.AdaptiveGLRT(delta=10.0, h=40.0, gamma0=15.0, h1=15.0, window=60),
    D.AdaptiveGLRT(window=60, mode="growing"),
    D.HysteresisAlarm(1.5, 0.5),
]


@pytest.mark.parametrize("det", BUILT_IN, ids=repr)
def test_built_in_detectors_pass_the_check(det):
    before = copy.deepcopy(det.get_params())
    check_detector(det, n_samples=900)
    assert det.get_params() == before


class _Counter(Detector):
    """A well-behaved minimal detector (running sum, alarm above 3)."""

    def init_state(self):
        return np.zeros(1)

    def process(self, x, state):
        out = np.empty(len(x))
        s = state[0]
        for i, v in enumerate(x):
            s += v
            out[i] = s
        state[0] = s
        return out, out > 3.0


class BatchDiffers(_Counter):
    def process(self, x, state):
        out, a = super().process(x, state)
        return out * (1 + 1e-15 * (len(x) > 1)), a


class ResetForgets(_Counter):
    def reset(self):
        if self._state is None:
            return super().reset()
        return self


class NotDeterministic(_Counter):
    def process(self, x, state):
        out, a = super().process(x, state)
        return out + np.random.default_rng().normal(size=out.shape) * 1e-9, a


class AcceptsNaN:
    """Duck-typed, no base class, silently propagates NaN."""

    def __init__(self):
        self.s = 0.0
        self.alarm = False

    def reset(self):
        self.s = 0.0
        self.alarm = False

    def update(self, x):
        self.s += x
        self.alarm = self.s > 3
        return self.s

    def run(self, x):
        x = np.asarray(x, float)
        if x.ndim == 2:
            out = [copy.deepcopy(self).run(r) for r in x]
            return D.DetectionResult(
                np.stack([o.statistic for o in out]), np.stack([o.alarm for o in out])
            )
        stat = np.array([self.update(v) for v in x], dtype=float)
        return D.DetectionResult(stat, stat > 3)


class StateChangedByBadInput(_Counter):
    def run(self, x):
        arr = np.asarray(x, float)
        if arr.ndim == 1 and arr.size and not np.isfinite(arr[-1]):
            self.process(arr[np.isfinite(arr)], self._state)
        return super().run(x)


def test_minimal_detector_passes():
    check_detector(_Counter())


@pytest.mark.parametrize(
    ("broken", "match"),
    [
        (BatchDiffers(), "differs from run"),
        (ResetForgets(), "reset"),
        (NotDeterministic(), "differs|deterministic"),
        (AcceptsNaN(), "ValueError"),
        (StateChangedByBadInput(), "changed the detector's state"),
    ],
)
def test_broken_detectors_fail_the_check(broken, match):
    with pytest.raises(DetectorCheckError, match=match):
        check_detector(broken)


def test_check_rejects_non_detectors():
    with pytest.raises(DetectorCheckError, match="update"):
        check_detector(object())


@settings(max_examples=30, deadline=None)
@given(sig=signals(min_size=5, max_size=400, level=10.0))
def test_streaming_equals_batch_on_drawn_signals(sig):
    for det in (D.CUSUM(), D.EWMA(), D.GLRCUSUM(window=30), D.WindowedGLRT(window=20)):
        a = copy.deepcopy(det).reset()
        b = copy.deepcopy(det).reset()
        r = a.run(sig.x)
        s = np.array([b.update(v) for v in sig.x])
        assert np.array_equal(r.statistic, s)
        assert a.alarm == b.alarm


def test_2d_run_rows_independent_and_state_unchanged():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(4, 300)) + np.array([[0.0], [1.0], [2.0], [3.0]])
    det = D.CUSUM()
    det.run(rng.normal(size=50))
    state = copy.deepcopy(det._state)
    r = det.run(x)
    assert r.statistic.shape == x.shape and r.alarm.shape == x.shape
    assert np.array_equal(det._state.s, state.s)
    for i in range(4):
        one = copy.deepcopy(det).run(x[i])
        assert np.array_equal(one.statistic, r.statistic[i])
    assert len(r.alarms) == 4


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: D.CUSUM(k=-1), "k"),
        (lambda: D.CUSUM(h=0), "h"),
        (lambda: D.CUSUM(sigma=0), "sigma"),
        (lambda: D.CUSUM(two_sided="yes"), "two_sided"),
        (lambda: D.EWMA(lam=1.5), "lam"),
        (lambda: D.EWMA(L=-1), "L"),
        (lambda: D.GLRCUSUM(window=0), "window"),
        (lambda: D.VarianceCUSUM(ratio=1.0), "ratio"),
        (lambda: D.HysteresisAlarm(10, 20), "h2"),
        (lambda: D.AdaptiveGLRT(delta=0), "delta"),
        (lambda: D.AdaptiveGLRT(gamma0=np.inf), "gamma0"),
    ],
)
def test_constructors_only_store_and_validate_at_reset(factory, match):
    det = factory()
    with pytest.raises(ValueError, match=match):
        det.reset()


def test_update_rejects_bad_samples():
    det = D.CUSUM()
    for bad in (np.nan, np.inf, "a", None):
        with pytest.raises(ValueError, match="x must be"):
            det.update(bad)


def test_result_plot_and_frame():
    r = D.CUSUM().run(np.random.default_rng(0).normal(size=500) + 1.0)
    assert r.plot(dt=1e-3, threshold=4.0).axes
    assert list(r.to_frame().columns) == ["statistic", "alarm"]


def test_legacy_private_hooks_still_work_with_a_deprecation_warning() -> None:
    with pytest.warns(DeprecationWarning, match="deprecated: implement"):

        class Old(Detector):
            def __init__(self, h: float = 1.0) -> None:
                self.h = h

            def _new_state(self):  # type: ignore[no-untyped-def]
                return None

            def _process(self, x, state):  # type: ignore[no-untyped-def]
                return np.abs(x), np.abs(x) > self.h

    r = Old().run(np.array([0.0, 2.0, 0.5]))
    assert r.alarm.tolist() == [False, True, False]


def test_a_subclass_missing_a_hook_fails_at_construction() -> None:
    class Half(Detector):
        def init_state(self):  # type: ignore[no-untyped-def]
            return None

    with pytest.raises(TypeError, match="abstract"):
        Half()  # type: ignore[abstract]
