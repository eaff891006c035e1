"""check_calibration: nominal against realised false alarms, for the built-ins and any detector."""

import numpy as np
import pytest

from detectors import (
    CUSUM,
    EWMA,
    GLRCUSUM,
    AdaptiveGLRT,
    CalibrationCheck,
    FixedThresholdGLRT,
    HysteresisAlarm,
    VarianceCUSUM,
    WindowedGLRT,
    check_calibration,
)


def test_check_table_and_text():
    res = check_calibration(CUSUM(), arl0=500, pfa=0.05, n_samples=100, seed=1, n_runs=2000)
    assert isinstance(res, CalibrationCheck)
    frame = res.to_frame()
    assert list(frame.figure) == ["arl0", "pfa"] and frame.passed.all() and res.passed
    assert frame.method[0] == "markov-chain"
    text = res.summary()
    assert isinstance(text, str) and "PASSED" in text
    assert res.plot().axes


def test_check_detects_a_wrong_promise():
    # a detector whose statistic depends on the threshold breaks threshold_crossing: the
    # one-pass calibration is then wrong, and the check must say so
    class Liar(CUSUM):
        threshold_crossing = True

        def process(self, x, state):
            stat, alarm = super().process(x, state)
            return stat, alarm | (np.abs(x) > 3.0)

    res = check_calibration(Liar(), arl0=2000, seed=2, max_samples=4e6)
    assert not res.passed


BUILT_INS = [
    CUSUM(),
    CUSUM(two_sided=False),
    EWMA(),
    GLRCUSUM(window=40),
    GLRCUSUM(window=None),
    VarianceCUSUM(),
    VarianceCUSUM(two_sided=True, ratio=0.7),
    WindowedGLRT(window=40),
    FixedThresholdGLRT(20.0, window=40),
    AdaptiveGLRT(window=40, delta=10.0, h=60.0, gamma0=15.0, h1=20.0),
    HysteresisAlarm(h1=2.0),
]


@pytest.mark.slow
@pytest.mark.parametrize("det", BUILT_INS, ids=lambda d: type(d).__name__)
def test_built_ins_pass(det):
    res = check_calibration(det, arl0=1000, pfa=0.05, n_samples=80, seed=3, max_samples=4e6)
    assert res.passed, res.summary()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pfa": 1.5}, "pfa"),
        ({"pfa": 0.001, "n_runs": 200}, "n_runs"),
        ({"confidence": 0.0}, "confidence"),
        ({"n_runs": 10}, "n_runs"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        check_calibration(CUSUM(), **kwargs)
