"""The calibration results are one family: a threshold, the figure it is for, apply(), check().

Each check is seeded (deterministic) and is shown to be able to fail: the same result with a
threshold that gives another figure is refused.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from detectors import (
    CUSUM,
    EWMA,
    ARLCalibration,
    CalibrationCheck,
    DataCalibration,
    ThresholdCalibration,
    WindowedGLRT,
    calibrate_threshold,
)
from detectors.calibration import calibrate_arl
from detectors.thresholds import GLRTThreshold, glrt_threshold


def _ar1(n: int, seed: int, phi: float = 0.5) -> np.ndarray:
    e = np.random.default_rng(seed).standard_normal(n + 500)
    return 0.4 * signal.lfilter([1.0], [1.0, -phi], e)[500:]


def test_every_result_type_is_a_threshold_calibration():
    results = [
        glrt_threshold(0.05, n_samples=200),
        glrt_threshold(0.05, n_samples=200, method="monte_carlo", seed=1, n_sim=20_000),
        calibrate_arl(CUSUM(), 500),
        calibrate_arl(EWMA(lam=0.2), 300, seed=1, max_samples=2e6),
        calibrate_threshold(EWMA(lam=0.2), _ar1(4000, 1), arl0=200, seed=1, n_boot=5),
    ]
    for res in results:
        assert isinstance(res, ThresholdCalibration)
        assert res.figure in ("pfa", "arl0") and isinstance(res.method, str)
        assert 0.0 < res.confidence < 1.0 and math.isfinite(res.threshold)
        lo, hi = res.nominal_interval
        if math.isfinite(lo) and math.isfinite(hi):
            assert lo <= hi
    assert [r.figure for r in results] == ["pfa", "pfa", "arl0", "arl0", "arl0"]
    assert isinstance(results[2], ARLCalibration) and isinstance(results[4], DataCalibration)
    assert results[1].apply(WindowedGLRT(window=200)).threshold == results[1].threshold


def test_glrt_pfa_check_passes_and_refuses_another_threshold():
    res = glrt_threshold(0.05, n_samples=200, method="monte_carlo", seed=1, n_sim=20_000)
    check = res.check(seed=2, n_runs=4000)
    assert isinstance(check, CalibrationCheck) and check.passed
    row = check.rows.iloc[0]
    assert row.figure == "pfa" and row.threshold == res.threshold
    assert row.realised_low <= 0.05 <= row.realised_high
    # the threshold of pfa 0.1 sold as one of 0.05: ~400 alarms where the test allows ~236
    loose = glrt_threshold(0.10, n_samples=200, method="monte_carlo", seed=3, n_sim=20_000)
    assert not dataclasses.replace(res, threshold=loose.threshold).check(seed=2, n_runs=4000).passed
    # the asymptotic threshold (no Monte Carlo interval: tested against the nominal pfa)
    assert glrt_threshold(0.05, n_samples=500).check(seed=4, n_runs=2000).passed


def test_arl_check_passes_and_refuses_another_threshold():
    cal = calibrate_arl(CUSUM(), 500)
    assert cal.method == "markov-chain"
    check = cal.check(CUSUM(), seed=5)
    assert check.passed and check.rows.figure[0] == "arl0"
    # h one lower gives an ARL0 of a few hundred samples less: far outside 1000 runs' interval
    assert not dataclasses.replace(cal, threshold=cal.threshold - 1.0).check(CUSUM(), seed=5).passed
    with pytest.raises(ValueError, match="needs the detector"):
        cal.check()


def test_data_calibration_is_checked_under_its_own_noise_model():
    det = EWMA(lam=0.2, mu0=0.0, sigma=0.4 / math.sqrt(0.75))
    res = calibrate_threshold(det, _ar1(4000, 7), arl0=200, seed=1, n_boot=10, max_samples=1e6)
    assert res.check(det, seed=8, max_samples=4e6).passed
    # the white-noise threshold is right for white noise but far too low under the AR model
    white = calibrate_arl(det, 200, seed=9, max_samples=2e6)
    assert white.check(det, seed=8, max_samples=4e6).passed
    too_low = dataclasses.replace(res, threshold=white.threshold)
    assert not too_low.check(det, seed=8, max_samples=4e6).passed


def test_check_arguments_are_named():
    res = glrt_threshold(0.05, n_samples=200)
    with pytest.raises(ValueError, match="n_runs"):
        res.check(n_runs=10)
    with pytest.raises(ValueError, match="confidence"):
        res.check(confidence=1.5)
    assert isinstance(res, GLRTThreshold)
