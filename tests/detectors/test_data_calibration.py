"""Data-driven calibration on a user's coloured residual (AR sieve model, bootstrap interval)."""

import math
from typing import cast

import numpy as np
import pytest
from scipy import signal, stats

from detectors import CUSUM, EWMA, ARNoise, DataCalibration, calibrate_threshold, measure_arl0

PHI, SIGMA_E, MEAN = 0.5, 0.4, 2.0
SIGMA_X = SIGMA_E / math.sqrt(1 - PHI**2)


def _ar1(n, seed):
    e = np.random.default_rng(seed).standard_normal(n + 500)
    return MEAN + SIGMA_E * signal.lfilter([1.0], [1.0, -PHI], e)[500:]


TRUTH = ARNoise(MEAN, np.array([PHI]), SIGMA_E * np.random.default_rng(99).standard_normal(200_000))


def test_ar_noise_reproduces_the_process():
    rng = np.random.default_rng(1)
    y, state = TRUTH.sample(rng, 50_000, TRUTH.start(rng))
    y2, _ = TRUTH.sample(rng, 50_000, state)
    z = np.concatenate((y, y2))
    n = z.size
    assert abs(z.mean() - MEAN) < 4 * SIGMA_X * math.sqrt((1 + PHI) / (1 - PHI) / n)
    assert z.std() == pytest.approx(SIGMA_X, rel=0.02)
    # lag-1 autocorrelation, including across the chunk boundary
    assert np.corrcoef(z[:-1], z[1:])[0, 1] == pytest.approx(PHI, abs=0.01)


def test_calibrate_threshold_result_and_fit():
    x = _ar1(6000, seed=3)
    det = CUSUM(k=0.5, mu0=MEAN, sigma=SIGMA_X)
    res = calibrate_threshold(det, x, arl0=0.2, fs=1000.0, seed=1, n_boot=10, max_samples=1e6)
    assert isinstance(res, DataCalibration) and res.ar_order >= 1
    assert res.noise.phi[0] == pytest.approx(PHI, abs=0.05)
    assert res.arl0_target == 200.0 and res.arl0_low < 200.0 < res.arl0_high
    assert "AR(" in res.summary() and " s " in res.summary()
    frame = res.to_frame()
    assert frame.arl0_target_s[0] == pytest.approx(0.2)
    assert cast(CUSUM, res.apply(det)).h == res.threshold and res.plot().axes
    # white-noise calibration would be far too low a threshold for coloured noise
    assert res.threshold > 1.5 * cast(CUSUM, CUSUM().clone(h=1.0)).h


#: Replicates of the AR(1) coverage check; the first ``REPS_PER_ORDER`` also serve as the
#: order-1 replicates of the check across orders (the same null after standardisation).
AR1_REPS = 16
REPS_PER_ORDER = 6


def _coverage_replicate(det, x, truth, r):
    """Calibrate on stretch ``x`` (its 90 % interval), measure the ARL0 of the threshold on
    the true process (fresh data, 2000 direct runs): (calibration, measured ARL0, covered)."""
    res = calibrate_threshold(det, x, arl0=200, seed=r, n_boot=20, max_samples=5e5)
    got = measure_arl0(
        res.apply(det), seed=1000 + r, noise=truth, method="direct", n_runs=2000,
        run_length=1600, max_samples=2000 * 1700,
    )  # fmt: skip
    return res, got.arl, res.arl0_low <= got.arl <= res.arl0_high


@pytest.fixture(scope="module")
def ar1_replicates():
    """The AR(1) replicates, computed once: each a new 4000-sample stretch."""
    det = EWMA(lam=0.2, mu0=MEAN, sigma=SIGMA_X)
    return [_coverage_replicate(det, _ar1(4000, seed=100 + r), TRUTH, r) for r in range(AR1_REPS)]


@pytest.mark.slow
def test_calibrated_arl0_on_fresh_ar1_data_within_stated_interval(ar1_replicates):
    # each replicate: a new 4000-sample stretch, calibration with its 90% interval, and the
    # ARL0 of its threshold measured on the true AR(1) process (fresh data, 2000 runs)
    reps = len(ar1_replicates)
    assert reps == AR1_REPS
    covered = sum(c for _, _, c in ar1_replicates)
    # stated rate 0.9: fail only if the count is below the 1% quantile of Binomial(reps, 0.9)
    assert covered >= stats.binom.ppf(0.01, reps, 0.9), covered


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"residual": np.ones(500)}, "constant"),
        ({"residual": np.zeros(50)}, "residual"),
        ({"residual": np.r_[np.zeros(300), np.nan]}, "residual"),
        ({"arl0": -1.0}, "arl0"),
        ({"fs": 0.0}, "fs"),
        ({"n_boot": -1}, "n_boot"),
        ({"confidence": 2.0}, "confidence"),
        ({"residual": np.cumsum(np.random.default_rng(0).standard_normal(3000))}, "stationary"),
    ],
)
def test_bad_arguments(kwargs, match):
    args = {"residual": _ar1(1000, seed=0), "arl0": 200.0, "n_boot": 2, "max_samples": 2e5}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        calibrate_threshold(CUSUM(), **args)


#: true AR models of orders 0..3, each coefficient well away from zero
TRUE_PHIS = {0: [], 1: [0.5], 2: [0.5, -0.3], 3: [0.4, -0.3, 0.3]}


def _ar(phi, n, seed):
    e = np.random.default_rng(seed).standard_normal(n + 500)
    return signal.lfilter([1.0], np.r_[1.0, -np.asarray(phi, float)], e)[500:]


@pytest.mark.parametrize("order", sorted(TRUE_PHIS))
def test_order_is_chosen_by_bic(order):
    # AIC picked orders up to 16 on AR(1) stretches (26-32 of 40 right); BIC picks the truth
    # with probability -> 1, and at 4000 samples an extra order costs chi2_1 > ln 4000 (0.4 %)
    from detectors.data_calibration import _fit_ar

    chosen = [_fit_ar(_ar(TRUE_PHIS[order], 4000, 1000 * order + r), 30)[1] for r in range(40)]
    assert sum(c == order for c in chosen) >= 38, chosen
    assert max(chosen) <= order + 2, chosen


@pytest.mark.slow
def test_interval_covers_the_true_arl0_across_true_orders(ar1_replicates):
    # per replicate: a fresh 4000-sample stretch of a true AR(p), p = 0..3, calibrated with
    # its 90 % interval; the threshold's ARL0 measured on the true process (2000 direct runs).
    # Order 1 reuses the first 6 AR(1) replicates above: phi = 0.5 with the EWMA standardised
    # by the process's sd is the same null as here (mean and scale aside), so 6 replicates per
    # order still, none drawn twice.
    reps, covered, total = REPS_PER_ORDER, 0, 0
    for order, phi in TRUE_PHIS.items():
        if order == 1:
            assert TRUE_PHIS[1] == [PHI]
            shared = ar1_replicates[:reps]
            assert all(res.ar_order == 1 for res, _, _ in shared)
            covered += sum(c for _, _, c in shared)
            total += len(shared)
            continue
        a = np.r_[1.0, -np.asarray(phi, float)]
        impulse = signal.lfilter([1.0], a, np.r_[1.0, np.zeros(2000)])
        truth = ARNoise(
            0.0, np.asarray(phi, float), np.random.default_rng(99 + order).standard_normal(200_000)
        )
        det = EWMA(lam=0.2, mu0=0.0, sigma=float(np.sqrt(np.sum(impulse**2))))
        for r in range(reps):
            res, _, c = _coverage_replicate(det, _ar(phi, 4000, 1000 * order + r), truth, r)
            assert res.ar_order == order
            covered += c
            total += 1
    assert total == 4 * REPS_PER_ORDER
    # stated rate 0.9: fail only below the 1 % quantile of Binomial(total, 0.9)
    assert covered >= stats.binom.ppf(0.01, total, 0.9), (covered, total)


def test_documented_cusum_threshold_is_the_computed_one():
    # two-sided CUSUM k = 0.5 at ARL0 465: h = 4.99906, i.e. 4.9991 (not 4.9992)
    from pathlib import Path

    from detectors import threshold_for_arl

    h = threshold_for_arl(CUSUM(k=0.5), 465.0)
    assert f"{h:.4f}" == "4.9991"
    doc = (Path(__file__).resolve().parents[2] / "docs" / "calibration.md").read_text()
    assert "ARL0 465 gives h = 4.9991" in doc and "4.9992" not in doc
