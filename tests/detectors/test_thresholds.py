"""Thresholds from a false-alarm probability: seeded calibration checks with binomial tolerances.

Promise under test (issue 11): with method="asymptotic" the realised pfa is not above the
upper end of a 99% binomial interval around the request, for N >= 50, pfa in [1e-3, 0.1],
known or unknown jump and any candidate range (defaults included), and it is at least half
the request for N >= 500 (checked as: not below the lower end of a 99% binomial interval
around pfa / 2).
"""

import math
from typing import Any

import numpy as np
import pytest
from scipy import stats

from detectors import (
    GLRTThreshold,
    glrt_scan,
    glrt_statistic,
    glrt_threshold,
    pfa_for_threshold,
    threshold_for_pfa,
)

PFAS = (0.1, 0.05, 0.01, 1e-3)


def _statistic(x, lo, hi):
    """Eq. (36) for candidates lo..hi of every row, in numpy (independent of the kernels)."""
    n = x.shape[1]
    x = x - x.mean(axis=1, keepdims=True)
    c1 = np.cumsum(x, axis=1)
    c2 = np.cumsum(x * x, axis=1)
    n1 = np.arange(lo, hi + 1)
    n2 = n - n1
    s1, q1 = c1[:, n1 - 1], c2[:, n1 - 1]
    s2, q2 = c1[:, -1:] - s1, c2[:, -1:] - q1
    v0 = c2[:, -1:] / n
    v1 = q1 / n1 - (s1 / n1) ** 2
    v2 = q2 / n2 - (s2 / n2) ** 2
    return n1 * np.log(v0 / v1) + n2 * np.log(v0 / v2)


def _known(n, n0, n_runs, seed):
    rng = np.random.default_rng(seed)
    rows = max(1, 2_000_000 // n)
    out = []
    for start in range(0, n_runs, rows):
        x = rng.standard_normal((min(rows, n_runs - start), n))
        v0, v1, v2 = x.var(axis=1), x[:, :n0].var(axis=1), x[:, n0:].var(axis=1)
        out.append(n0 * np.log(v0 / v1) + (n - n0) * np.log(v0 / v2))
    return np.concatenate(out)


def _maxima(n, lo, hi, n_runs, seed, *, scale=1.0, offset=0.0):
    rng = np.random.default_rng(seed)
    rows = max(1, 2_000_000 // n)
    out = []
    for start in range(0, n_runs, rows):
        x = offset + scale * rng.standard_normal((min(rows, n_runs - start), n))
        out.append(_statistic(x, lo, hi).max(axis=1))
    return np.concatenate(out)


def test_numpy_reference_equals_glrt_scan():
    x = np.random.default_rng(0).standard_normal((3, 300))
    ref = _statistic(x, 2, 298)
    for row, r in zip(x, ref, strict=True):
        np.testing.assert_allclose(glrt_scan(row).statistic, r, rtol=1e-9)


#: family-wise level of one test's checks: each of its k checks runs at level FAMILY_LEVEL / k
#: (Bonferroni), so an exact threshold fails a test with probability at most 1 %
FAMILY_LEVEL = 0.01
assert len(PFAS) == 4  # the default number of checks of _assert_calibrated


def _assert_calibrated(maxima, thr, pfa, n, *, checks=4):
    runs = maxima.size
    count = int(np.count_nonzero(maxima > thr))
    upper = stats.binom.ppf(1.0 - 0.5 * FAMILY_LEVEL / checks, runs, pfa)
    assert count <= upper, f"realised {count / runs:.4g} > allowed {upper / runs:.4g} at {pfa}"
    if n >= 500:
        lower = stats.binom.ppf(0.5 * FAMILY_LEVEL / checks, runs, 0.5 * pfa)
        assert count >= lower, f"realised {count / runs:.4g} below half of {pfa} (wasteful)"


def test_default_range_n100_keeps_pfa():
    # the DeLong tail gave 0.114 here (issue 11); two-sample segments dominate the maximum
    maxima = _maxima(100, 2, 98, 20000, seed=11)
    for pfa in (0.05, 0.01):
        _assert_calibrated(maxima, threshold_for_pfa(pfa, n_samples=100), pfa, 100, checks=2)


@pytest.mark.parametrize(("n", "n0"), [(20, 2), (20, 10), (1000, 2), (1000, 10)])
def test_known_jump_exact_at_small_segments(n, n0):
    # chi-square(2) gave 0.22 at n0 = 2 and 0.066-0.076 at n0 = 10 (nominal 0.05)
    runs = 40000
    thr = threshold_for_pfa(0.05, n_samples=n, n0_min=n0, known_jump=True)
    count = int(np.count_nonzero(_known(n, n0, runs, seed=n + n0) > thr))
    lo, hi = stats.binom.interval(0.99, runs, 0.05)
    assert lo <= count <= hi


def test_glrt_statistic_matches_reference():
    x = np.random.default_rng(1).standard_normal(50)
    assert glrt_statistic(x, 2) == pytest.approx(_statistic(x[None], 2, 2)[0, 0], rel=1e-9)


def test_known_jump_long_segments_near_chi_square():
    thr = threshold_for_pfa(0.05, n_samples=1000, known_jump=True)
    # chi-square(2) scaled by the Bartlett factor 1 + (11/12)(1/n0 + 1/(N - n0) - 1/N)
    bartlett = 1 + 11 / 12 * (1 / 500 + 1 / 500 - 1 / 1000)
    assert thr == pytest.approx(stats.chi2.isf(0.05, 2) * bartlett, rel=5e-4)


def test_pfa_for_threshold_inverts_threshold_for_pfa():
    cases: tuple[dict[str, Any], ...] = (
        {"n_samples": 100},
        {"n_samples": 1000, "n0_min": 100, "n0_max": 900},
        {"n_samples": 50, "n0_min": 2, "known_jump": True},
    )
    for kw in cases:
        for pfa in (0.1, 1e-3):
            thr = threshold_for_pfa(pfa, **kw)
            assert pfa_for_threshold(thr, **kw) == pytest.approx(pfa, rel=1e-6)
    assert pfa_for_threshold(float("inf"), n_samples=100) == 0.0


def test_max_needs_more_than_one_known_jump():
    n = 1000
    assert threshold_for_pfa(0.05, n_samples=n) > threshold_for_pfa(
        0.05, n_samples=n, known_jump=True
    )
    assert threshold_for_pfa(0.05, n_samples=n, n0_min=100, n0_max=900) < threshold_for_pfa(
        0.05, n_samples=n
    )


def _grid():
    cases = []
    for n, runs in ((50, 40000), (100, 40000), (500, 30000), (2000, 10000), (10000, 3000)):
        trim = max(2, n // 20)
        mid = n // 2
        cases += [
            pytest.param(n, 2, n - 2, runs, id=f"N{n}-default"),
            pytest.param(n, trim, n - trim, runs, id=f"N{n}-trim5pct"),
            pytest.param(n, mid - n // 50, mid + n // 50, runs, id=f"N{n}-short-mid"),
        ]
    cases.append(pytest.param(300, 2, 60, 40000, id="N300-left-end"))
    return cases


@pytest.mark.slow
@pytest.mark.parametrize(("n", "lo", "hi", "runs"), _grid())
def test_unknown_jump_grid(n, lo, hi, runs):
    maxima = _maxima(n, lo, hi, runs, seed=[2026, n, lo, hi], scale=2.5, offset=-7.0)
    for pfa in PFAS:
        _assert_calibrated(
            maxima, threshold_for_pfa(pfa, n_samples=n, n0_min=lo, n0_max=hi), pfa, n
        )


@pytest.mark.slow
@pytest.mark.parametrize("n", [50, 500, 2000])
def test_known_jump_grid(n):
    runs = 40000 if n < 2000 else 15000
    jumps = (2, 3, 10, n // 2, n - 2)
    level = 1.0 - FAMILY_LEVEL / (len(jumps) * len(PFAS))
    for n0 in jumps:
        stat = _known(n, n0, runs, seed=[2026, n, n0])
        for pfa in PFAS:
            thr = threshold_for_pfa(pfa, n_samples=n, n0_min=n0, known_jump=True)
            count = int(np.count_nonzero(stat > thr))
            lo, hi = stats.binom.interval(level, runs, pfa)
            assert lo <= count <= hi, (n0, pfa, count / runs)


def test_monte_carlo_reports_its_sampling_error():
    res = glrt_threshold(0.05, n_samples=200, method="monte_carlo", seed=1)
    assert isinstance(res, GLRTThreshold) and res.n_sim >= 13000
    # default size: realised pfa within 10% of the request (95% interval well inside)
    assert 0.9 * 0.05 <= res.pfa_low < 0.05 < res.pfa_high <= 1.1 * 0.05
    assert res.threshold_low <= res.threshold <= res.threshold_high
    assert res.threshold == threshold_for_pfa(0.05, n_samples=200, method="monte_carlo", seed=1)
    assert "realised pfa" in res.summary() and isinstance(res.summary(), str)
    assert res.to_frame().shape[0] == 1
    assert res.plot().axes


@pytest.mark.parametrize(("n", "lo", "hi"), [(200, 2, 198), (300, 30, 270)])
def test_monte_carlo_threshold_calibrated_on_independent_data(n, lo, hi):
    res = glrt_threshold(0.05, n_samples=n, n0_min=lo, n0_max=hi, method="monte_carlo", seed=1)
    runs = 20000
    count = int(
        np.count_nonzero(_maxima(n, lo, hi, runs, seed=2, scale=3.0, offset=40.0) > res.threshold)
    )
    # binomial noise of the test around the threshold's own 95% range of realised pfa
    assert stats.binom.ppf(0.0005, runs, res.pfa_low) <= count
    assert count <= stats.binom.ppf(0.9995, runs, res.pfa_high)


def test_monte_carlo_is_seeded():
    kw: dict[str, Any] = {"n_samples": 100, "method": "monte_carlo", "n_sim": 500}
    assert threshold_for_pfa(0.1, seed=3, **kw) == threshold_for_pfa(0.1, seed=3, **kw)
    assert threshold_for_pfa(0.1, seed=3, **kw) != threshold_for_pfa(0.1, seed=4, **kw)
    assert np.isfinite(threshold_for_pfa(0.1, seed=np.random.default_rng(5), **kw))


def test_asymptotic_analysis_summary():
    res = glrt_threshold(0.01, n_samples=400, n0_min=40, n0_max=360)
    assert "Siegmund" in res.approximation and math.isnan(res.pfa_low)
    assert "0.01" in res.summary()
    x = np.random.default_rng(0).normal(size=400)
    x[200:] += 1.0
    assert glrt_scan(x, 40, 360).max > res.threshold


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pfa": 0.0, "n_samples": 100}, "pfa"),
        ({"pfa": 1.5, "n_samples": 100}, "pfa"),
        ({"pfa": "0.05", "n_samples": 100}, "pfa"),
        ({"pfa": 1e-300, "n_samples": 100}, "pfa"),
        ({"pfa": 0.05, "n_samples": 3}, "n_samples"),
        ({"pfa": 0.05, "n_samples": 100, "method": "bootstrap"}, "method"),
        ({"pfa": 0.05, "n_samples": 100, "n0_min": 1}, "n0_min"),
        ({"pfa": 0.05, "n_samples": 100, "n0_max": 99}, "n0_max"),
        ({"pfa": 0.05, "n_samples": 100, "known_jump": "yes"}, "known_jump"),
        (
            {"pfa": 0.05, "n_samples": 100, "known_jump": True, "n0_min": 10, "n0_max": 20},
            "known_jump",
        ),
        ({"pfa": 1e-6, "n_samples": 100, "method": "monte_carlo"}, "max_samples"),
        ({"pfa": 1e-9, "n_samples": 100, "method": "monte_carlo"}, "max_samples"),
        ({"pfa": 0.05, "n_samples": 100, "method": "monte_carlo", "seed": "a"}, "seed"),
        ({"pfa": 0.05, "n_samples": 100, "method": "monte_carlo", "seed": -1}, "seed"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        threshold_for_pfa(**kwargs)


def test_pfa_for_threshold_bad_threshold():
    with pytest.raises(ValueError, match="threshold"):
        pfa_for_threshold(-1.0, n_samples=100)


@pytest.mark.parametrize(("pfa", "n_sim"), [(0.99999, None), (0.9999, 500), (1.0 - 1e-12, 100)])
def test_monte_carlo_pfa_near_one(pfa: float, n_sim: int | None) -> None:
    # a pfa that rounds to rank n_sim + 1 (a hypothesis draw once raised IndexError here)
    res = glrt_threshold(pfa, n_samples=50, method="monte_carlo", seed=0, n_sim=n_sim)
    assert math.isfinite(res.threshold)
    assert res.null_tail is not None
    assert res.threshold == float(res.null_tail.min())  # the smallest of the maxima
    # the realised pfa's interval holds the target where n_sim resolves it (1e4 for 0.99999)
    assert res.pfa_low <= pfa and (pfa <= res.pfa_high or 1.0 - pfa < 1.0 / res.n_sim)
    assert threshold_for_pfa(pfa, n_samples=50, method="monte_carlo", seed=0, n_sim=n_sim) == (
        res.threshold
    )
