"""The detector protocol: every built-in passes each named check, broken ones fail the right one."""

import copy
import warnings
from typing import Any, cast

import numpy as np
import pytest
from hypothesis import given, settings

import detectors as D
from detectors.base import Detector
from detectors.testing import (
    DetectorCheckError,
    check_detector,
    detector_checks,
    parametrize_with_checks,
    signals,
)

BUILT_IN = [
    D.CUSUM(),
    D.CUSUM(k=0.25, h=6.0, two_sided=False, mu0=1.0, sigma=2.0),
    D.GLRCUSUM(window=40, h=6.0),
    D.GLRCUSUM(window=None, h=6.0, mu0=0.5, sigma=2.0),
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


@parametrize_with_checks(BUILT_IN, n_samples=900)
def test_built_in_detectors_pass_every_check(detector, check):
    before = copy.deepcopy(detector.get_params())
    check(detector)
    assert detector.get_params() == before


def test_parametrize_with_checks_gives_one_id_per_detector_and_check():
    mark = parametrize_with_checks(BUILT_IN[:2])
    argnames, pairs = mark.args[0], mark.args[1]
    ids = mark.kwargs["ids"]
    assert argnames == ("detector", "check")
    assert len(pairs) == len(ids) == len(set(ids)) > 2 * 15
    names = [c.name for d, c in pairs if d is BUILT_IN[0]]
    for needle in (
        "check_update_equals_run",
        "check_init_only_stores_parameters",
        "check_get_set_params_round_trip",
        "check_clone",
        "check_threshold_param_is_a_parameter",
        "check_threshold_inf_never_alarms",
        "check_threshold_crossing",
        "check_restarts_flag",
    ):
        assert needle in names
        assert f"{BUILT_IN[0]!r}-{needle}" in ids


class _Counter(Detector):
    """A well-behaved minimal detector (running sum, alarm above 3), no constructor."""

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


class _Level(Detector):
    """A well-behaved level alarm on |x| with threshold parameter h."""

    threshold_param = "h"
    threshold_crossing = True

    def __init__(self, h: float = 3.0) -> None:
        self.h = h

    def init_state(self):
        if not float(self.h) > 0:
            raise ValueError(f"h must be positive, got {self.h!r}")
        return None

    def process(self, x, state):
        s = np.abs(x)
        return s, s > self.h


class ValidatesInInit(_Level):
    def __init__(self, h: float = 3.0) -> None:
        if not h > 0:
            raise ValueError("h must be positive")
        self.h = h


class ExtraAttribute(_Level):
    def __init__(self, h: float = 3.0) -> None:
        self.h = h
        self.scale = 2.0


class NotAParameter(_Level):
    threshold_param = "limit"


class InfStillAlarms(_Level):
    def process(self, x, state):
        s = np.abs(x)
        return s, s > min(self.h, 4.0)


class FalseCrossingClaim(_Level):
    def process(self, x, state):
        s = np.abs(x) * (1.0 + 1.0 / self.h)
        return s, s > self.h


def _running_sum(x, state):
    out = np.empty(len(x))
    s = state[0]
    for i, v in enumerate(x):
        s += v
        out[i] = s
    state[0] = s
    return out


class FalseRestartClaim(_Level):
    """Claims to restart, but its running sum never does."""

    restarts = True

    def init_state(self):
        return np.zeros(1)

    def process(self, x, state):
        s = _running_sum(np.abs(x), state)
        return s, s > self.h


class SetParamsKeepsState(_Level):
    def init_state(self):
        return np.zeros(1)

    def process(self, x, state):
        s = _running_sum(x, state)
        return s, s > self.h

    def set_params(self, **changes):
        for k, v in changes.items():
            setattr(self, k, v)
        return self


def test_minimal_detector_passes():
    report = check_detector(_Counter())
    assert report.passed and not report.failures
    assert "checks passed" in report.summary()


@pytest.mark.parametrize(
    ("broken", "check", "match"),
    [
        (BatchDiffers(), "check_update_equals_run", "differs from run"),
        (ResetForgets(), "check_reset_restores_initial_behaviour", "reset"),
        (NotDeterministic(), "check_update_equals_run", "differs from run"),
        (AcceptsNaN(), "check_rejects_bad_input", "ValueError"),
        (StateChangedByBadInput(), "check_rejected_input_leaves_state", "changed the detector"),
        (ValidatesInInit(), "check_init_only_stores_parameters", "only store their arguments"),
        (ExtraAttribute(), "check_init_only_stores_parameters", "not parameters: \\['scale'\\]"),
        (NotAParameter(), "check_threshold_param_is_a_parameter", "'limit' is not a constructor"),
        (InfStillAlarms(), "check_threshold_inf_never_alarms", "h=inf must never alarm"),
        (FalseCrossingClaim(), "check_threshold_crossing", "depends on h|first alarm"),
        (FalseRestartClaim(), "check_restarts_flag", "restarts is True"),
        (SetParamsKeepsState(), "check_get_set_params_round_trip", "drop the streaming state"),
    ],
)
def test_broken_detectors_fail_the_named_check(broken, check, match):
    with pytest.raises(DetectorCheckError, match=match) as info:
        check_detector(broken)
    assert info.value.check == check
    assert check in str(info.value)


def test_well_behaved_level_detector_passes_the_threshold_checks():
    report = check_detector(_Level(), on_fail=None)
    assert report.passed, report.summary()
    assert "check_threshold_crossing" in set(report.to_frame()["check"])


def test_run_every_check_and_report_all_failures():
    class TwoFaults(ExtraAttribute):
        def process(self, x, state):
            s = np.abs(x)
            return s, s > min(self.h, 4.0)

    report = check_detector(TwoFaults(), on_fail=None)
    failed = {f.check for f in report.failures}
    assert {"check_init_only_stores_parameters", "check_threshold_inf_never_alarms"} <= failed
    assert not report.passed
    frame = report.to_frame()
    assert list(frame.columns) == ["check", "passed", "message"]
    assert len(frame) == len(list(detector_checks(TwoFaults())))
    with pytest.raises(DetectorCheckError) as info:
        report.raise_if_failed()
    assert len(info.value.failures) == len(report.failures) >= 2
    for name in failed:
        assert name in str(info.value)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = check_detector(TwoFaults(), on_fail="warn")
    assert len(caught) == len(again.failures)


def test_generate_only_yields_named_checks_that_run_alone():
    pairs = list(check_detector(D.CUSUM(), generate_only=True))
    names = [c.name for _, c in pairs]
    assert len(names) == len(set(names)) and names[0] == "check_protocol_members"
    for det, check in pairs:
        assert det is pairs[0][0]
        assert check.description
        check(det)
    with pytest.raises(DetectorCheckError, match="FalseCrossingClaim failed check_threshold"):
        dict((c.name, c) for _, c in check_detector(FalseCrossingClaim(), generate_only=True))[
            "check_threshold_crossing"
        ](FalseCrossingClaim())


def test_check_rejects_non_detectors():
    with pytest.raises(DetectorCheckError, match="update"):
        check_detector(object())


@pytest.mark.parametrize(
    "call",
    [
        lambda: check_detector(D.CUSUM),
        lambda: list(detector_checks(D.CUSUM)),
        lambda: parametrize_with_checks([D.CUSUM()]).args[1][0][1](D.CUSUM),
    ],
)
def test_a_class_instead_of_an_instance_is_a_value_error(call):
    with pytest.raises(ValueError, match=r"detector must be a detector instance.*CUSUM\(\)"):
        call()
    with pytest.raises(ValueError, match=r"detectors\[1\] must be a detector instance"):
        parametrize_with_checks([D.CUSUM(), D.EWMA])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_samples": 5}, "n_samples"),
        ({"n_samples": 2.5}, "n_samples"),
        ({"seed": -1}, "seed"),
        ({"on_fail": "ignore"}, "on_fail"),
        ({"generate_only": "yes"}, "generate_only"),
    ],
)
def test_check_detector_argument_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        check_detector(D.CUSUM(), **kwargs)


def test_numpy_integers_are_accepted_where_ints_are():
    x = np.random.default_rng(0).normal(size=300)
    np_: Any = np  # the hints say int/float; numpy scalars are what this test passes
    assert check_detector(
        D.GLRCUSUM(window=np_.int16(10)), n_samples=np_.int64(60), seed=np_.uint8(3)
    )
    w = D.WindowedGLRT(np_.int64(50), n0_min=np_.int32(3), n0_max=np_.int64(40))
    assert w.run(x).statistic.shape == (300,) and w.n_candidates == 38
    assert D.glrt_statistic(x, np_.int64(100)) == D.glrt_statistic(x, 100)
    assert np.array_equal(
        D.glrt_scan(x, np_.int32(2), np_.int64(10)).statistic, D.glrt_scan(x, 2, 10).statistic
    )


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
    assert np.array_equal(det._state.a, state.a)
    for i in range(4):
        one = copy.deepcopy(det).run(x[i])
        assert np.array_equal(one.statistic, r.statistic[i])
    assert len(r.alarms) == 4


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: D.CUSUM(k=-1), "k must be"),
        (lambda: D.CUSUM(h=0), "h must be"),
        (lambda: D.CUSUM(sigma=0), "sigma must be"),
        (lambda: D.CUSUM(two_sided=cast(Any, "yes")), "two_sided must be"),
        (lambda: D.EWMA(lam=1.5), "lam must"),
        (lambda: D.EWMA(L=-1), "L must be"),
        (lambda: D.EWMA(exact_limits=cast(Any, 1)), "exact_limits must be"),
        (lambda: D.GLRCUSUM(window=0), "window must be"),
        (lambda: D.VarianceCUSUM(ratio=1.0), "ratio must differ"),
        (lambda: D.HysteresisAlarm(10, 20), "h2"),
        (lambda: D.AdaptiveGLRT(delta=0), "delta must be"),
        (lambda: D.AdaptiveGLRT(gamma0=np.inf), "gamma0 must be"),
        (lambda: D.AdaptiveGLRT(h=10.0, h1=30.0), "must not exceed the upper bound"),
        (lambda: D.WindowedGLRT(window=3), "window must be"),
        (lambda: D.WindowedGLRT(mode="expanding"), "mode must be"),
        (lambda: D.FixedThresholdGLRT(None), "threshold must be"),  # type: ignore[arg-type]
    ],
)
def test_constructors_only_store_and_errors_name_the_argument_at_first_use(factory, match):
    det = factory()  # constructing never validates (scikit-learn's rule)
    for use in (det.reset, lambda: det.update(0.0), lambda: det.run(np.zeros(70))):
        with pytest.raises(ValueError, match=match):
            use()


def test_parameters_are_validated_once_per_state_not_per_sample():
    det = D.CUSUM(k=-1.0)
    with pytest.raises(ValueError, match="k must be"):
        det.run(np.zeros(5))
    assert det.set_params(k=0.5).run(np.ones(5)).statistic[-1] == 2.5
    det = D.CUSUM(h=3.0)
    det.update(0.5)
    det.h = -1.0  # an attribute assignment takes effect at the next reset()
    assert det.update(0.5) == 0.0
    with pytest.raises(ValueError, match="h must be"):
        det.reset()


def test_update_rejects_bad_samples():
    det = D.CUSUM()
    bads: tuple[Any, ...] = (np.nan, np.inf, "a", None, 1 + 2j, np.complex128(1.0))
    for bad in bads:
        with pytest.raises(ValueError, match="x must be"):
            det.update(bad)


@pytest.mark.parametrize(
    ("bad", "what"),
    [
        (np.array([1.0, 2.0]) + 1j, "complex"),
        (["1", "2", "3"], "text"),
        ([True, False], "boolean"),
        (np.array([1.0, None, 3.0], dtype=object), "NoneType"),
    ],
)
def test_run_rejects_data_that_are_not_real_numbers(bad, what):
    for det in (D.CUSUM(), D.WindowedGLRT(window=4)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no ComplexWarning: a ValueError instead
            with pytest.raises(ValueError, match=f"x must be an array of real numbers.*{what}"):
                det.run(bad)


def test_result_plot_summary_and_frame():
    from matplotlib.figure import Figure

    r = D.CUSUM().run(np.random.default_rng(0).normal(size=500) + 1.0)
    fig = r.plot(dt=1e-3, threshold=4.0)
    assert isinstance(fig, Figure) and fig.axes
    other = Figure()
    ax = other.add_subplot()
    assert r.plot(ax=ax) is other and ax.lines
    assert list(r.to_frame().columns) == ["statistic", "alarm"]
    assert r.to_frame().index.name == "sample"
    s = r.summary()
    assert isinstance(s, str) and f"{len(r.alarms)} alarm event(s)" in s and "500 samples" in s
    r2 = D.CUSUM().run(np.random.default_rng(1).normal(size=(3, 200)) + 1.0)
    frame = r2.to_frame()
    assert frame.index.names == ["run", "sample"] and len(frame) == 600
    assert frame.loc[2]["statistic"].to_numpy().tolist() == r2.statistic[2].tolist()
    assert "3 runs x 200 samples" in r2.summary()
    assert isinstance(r2.plot(), Figure)


def test_legacy_private_hooks_still_work_with_a_deprecation_warning() -> None:
    with pytest.warns(DeprecationWarning, match="deprecated: implement"):

        class Old(Detector):
            def __init__(self, h: float = 1.0) -> None:
                self.h = h

            def _new_state(self) -> None:
                return None

            def _process(self, x: np.ndarray, state: None) -> tuple[np.ndarray, np.ndarray]:
                return np.abs(x), np.abs(x) > self.h

    # Detector fills the abstract hooks from the legacy ones when the class is created
    r = Old().run(np.array([0.0, 2.0, 0.5]))  # type: ignore[abstract]
    assert r.alarm.tolist() == [False, True, False]


def test_a_subclass_missing_a_hook_fails_at_construction() -> None:
    class Half(Detector):
        def init_state(self) -> None:
            return None

    with pytest.raises(TypeError, match="abstract"):
        Half()  # type: ignore[abstract]
