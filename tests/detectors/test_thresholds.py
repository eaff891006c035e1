"""Thresholds from a false-alarm probability: seeded calibration checks."""

import numpy as np
import pytest
from scipy import stats

from detectors import glrt_scan, glrt_statistic, pfa_for_threshold, threshold_for_pfa
from detectors._glrt_kernels import scan_max_rows


def _interval(p, n, n_cal=None, z=3.29):
    # 99.9% normal interval for a binomial proportion; with n_cal, the
    # calibration sample's own quantile error is added
    var = p * (1 - p) * (1 / n + (1 / n_cal if n_cal else 0.0))
    return p - z * np.sqrt(var), p + z * np.sqrt(var)


def test_known_jump_chi2_calibrated_for_long_segments():
    pfa, n_runs = 0.05, 4000
    thr = threshold_for_pfa(pfa, n_samples=1000, known_jump=True)
    assert thr == pytest.approx(stats.chi2.isf(0.05, 2))
    rng = np.random.default_rng(20240501)
    x = rng.standard_normal((n_runs, 1000))
    emp = np.mean(scan_max_rows(x, 500, 500, 1e-12) > thr)
    lo, hi = stats.binom.interval(0.999, n_runs, pfa)
    assert lo / n_runs <= emp <= hi / n_runs


def test_known_jump_small_sample_bias_is_upward_as_documented():
    n_runs = 8000
    thr = threshold_for_pfa(0.05, n_samples=20, known_jump=True)
    x = np.random.default_rng(7).standard_normal((n_runs, 20))
    emp = np.mean([glrt_statistic(r, 10) > thr for r in x])
    assert emp > _interval(0.05, n_runs)[1]


@pytest.mark.parametrize(("n", "lo", "hi"), [(200, 2, 198), (300, 30, 270)])
def test_monte_carlo_threshold_calibrated_on_independent_data(n, lo, hi):
    pfa, n_cal, n_test = 0.05, 20000, 6000
    thr = threshold_for_pfa(
        pfa, n_samples=n, n0_min=lo, n0_max=hi, method="monte_carlo", seed=1, n_sim=n_cal
    )
    x = np.random.default_rng(2).standard_normal((n_test, n)) * 3.0 + 40.0
    emp = np.mean(scan_max_rows(x, lo, hi, 1e-12) > thr)
    a, b = _interval(pfa, n_test, n_cal)
    assert a <= emp <= b


def test_asymptotic_max_threshold_is_conservative_but_close():
    pfa, n_runs, n = 0.05, 4000, 1000
    thr = threshold_for_pfa(pfa, n_samples=n, n0_min=100, n0_max=900)
    x = np.random.default_rng(9).standard_normal((n_runs, n))
    emp = np.mean(scan_max_rows(x, 100, 900, 1e-12) > thr)
    assert 0.5 * pfa <= emp <= _interval(pfa, n_runs)[1]
    assert pfa_for_threshold(thr, n_samples=n, n0_min=100, n0_max=900) == pytest.approx(pfa)
    # the maximum over candidates needs a higher threshold than one known jump
    assert thr > threshold_for_pfa(pfa, n_samples=n, known_jump=True)


def test_monte_carlo_is_seeded():
    kw = {"n_samples": 100, "method": "monte_carlo", "n_sim": 500}
    assert threshold_for_pfa(0.1, seed=3, **kw) == threshold_for_pfa(0.1, seed=3, **kw)
    assert threshold_for_pfa(0.1, seed=3, **kw) != threshold_for_pfa(0.1, seed=4, **kw)
    g = np.random.default_rng(5)
    assert np.isfinite(threshold_for_pfa(0.1, seed=g, **kw))


def test_threshold_consistent_with_scan():
    thr = threshold_for_pfa(0.01, n_samples=400, n0_min=40, n0_max=360)
    x = np.random.default_rng(0).normal(size=400)
    x[200:] += 1.0
    assert glrt_scan(x, 40, 360).max > thr


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pfa": 0.0, "n_samples": 100}, "pfa"),
        ({"pfa": 1.5, "n_samples": 100}, "pfa"),
        ({"pfa": 0.05, "n_samples": 3}, "n_samples"),
        ({"pfa": 0.05, "n_samples": 100, "method": "bootstrap"}, "method"),
        ({"pfa": 0.05, "n_samples": 100, "n0_min": 1}, "n0_min"),
        ({"pfa": 0.05, "n_samples": 100, "n0_max": 99}, "n0_max"),
        (
            {"pfa": 0.05, "n_samples": 100, "known_jump": True, "n0_min": 10, "n0_max": 20},
            "known_jump",
        ),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        threshold_for_pfa(**kwargs)
