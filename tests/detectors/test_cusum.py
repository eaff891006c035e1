"""CUSUM family: published ARLs, Markov chain against Monte Carlo."""

from typing import Any, cast

import numpy as np
import pytest

from detectors import CUSUM, EWMA, GLRCUSUM, VarianceCUSUM, arl_estimate, cusum_arl, run_lengths

# Montgomery, Introduction to Statistical Quality Control, Table 9.3 (two-sided, k = 0.5)
MONTGOMERY = {
    (4.0, 0.0): (168.0, 1.0),
    (4.0, 0.5): (26.6, 0.1),
    (4.0, 1.0): (8.38, 0.01),
    (4.0, 2.0): (3.34, 0.01),
    (5.0, 0.0): (465.0, 1.0),
    (5.0, 0.5): (38.0, 0.1),
    (5.0, 1.0): (10.4, 0.05),
    (5.0, 2.0): (4.01, 0.01),
}


@pytest.mark.parametrize(("key", "ref"), list(MONTGOMERY.items()))
def test_markov_chain_matches_published_table(key, ref):
    h, shift = key
    value, tol = ref
    assert cusum_arl(0.5, h, shift) == pytest.approx(value, abs=tol)


def test_markov_chain_converges_in_states():
    a = cusum_arl(0.5, 4.0, 0.0, n_states=200)
    b = cusum_arl(0.5, 4.0, 0.0, n_states=800)
    assert abs(a - b) / b < 1e-3
    assert cusum_arl(0.5, 4.0, 1.0, two_sided=False) > cusum_arl(0.5, 4.0, 1.0) > 0


def _mc_arl(det, shift, n_runs, length, seed):
    x = np.random.default_rng(seed).standard_normal((n_runs, length)) + shift
    lengths, censored = run_lengths(det.run(x).alarm)
    assert not censored.any()
    return arl_estimate(lengths, confidence=0.999)


@pytest.mark.parametrize(
    ("h", "shift", "length"), [(4.0, 0.0, 3000), (5.0, 0.0, 8000), (4.0, 1.0, 200), (5.0, 1.0, 200)]
)
def test_monte_carlo_arl_agrees_with_markov_chain(h, shift, length):
    ci = _mc_arl(CUSUM(0.5, h), shift, 3000, length, seed=int(h * 10 + shift))
    ref = cusum_arl(0.5, h, shift)
    assert ci.ci_low[0] <= ref <= ci.ci_high[0]


def test_one_sided_cusum_monte_carlo_shifted():
    ci = _mc_arl(CUSUM(0.5, 4.0, two_sided=False), 1.0, 3000, 200, seed=1)
    assert ci.ci_low[0] <= cusum_arl(0.5, 4.0, 1.0, two_sided=False) <= ci.ci_high[0]


def test_cusum_statistic_restarts_after_alarm():
    r = CUSUM(k=0.5, h=4.0).run(np.full(30, 2.0))
    # S+ grows 1.5 per sample: 1.5, 3.0, 4.5 -> alarm, restart
    assert list(r.alarms[:3]) == [2, 5, 8]
    assert r.statistic[2] == pytest.approx(4.5) and r.statistic[3] == pytest.approx(1.5)


def test_mu0_sigma_standardise():
    x = np.random.default_rng(0).normal(size=500)
    a = CUSUM().run(x).statistic
    b = CUSUM(mu0=10.0, sigma=3.0).run(10.0 + 3.0 * x).statistic
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_other_detectors_react_faster_to_their_change():
    rng = np.random.default_rng(4)
    n_runs = 400
    base = rng.standard_normal((n_runs, 4000))
    for det, changed in [
        (GLRCUSUM(window=100, h=8.0), base + 1.0),
        (EWMA(lam=0.1, L=2.7), base + 1.0),
        (VarianceCUSUM(ratio=2.0, h=5.0), base * 2.0),
    ]:
        arl0 = run_lengths(det.run(base).alarm)[0].mean()
        arl1 = run_lengths(det.run(changed).alarm)[0].mean()
        assert arl1 < arl0 / 5, det


def test_ewma_exact_limits_standardise_first_sample():
    r = EWMA(lam=0.2, L=3.0).run(np.array([1.0]))
    # z1 = 0.2, sd(z1) = 0.2 exactly
    assert r.statistic[0] == pytest.approx(1.0)


def test_glr_cusum_statistic_definition():
    x = np.array([0.5, 2.0, -1.0, 3.0])
    r = GLRCUSUM(window=3, h=100.0).run(x)
    ref = []
    for k in range(4):
        best = max(x[j : k + 1].sum() ** 2 / (2 * (k + 1 - j)) for j in range(max(0, k - 2), k + 1))
        ref.append(best)
    np.testing.assert_allclose(r.statistic, ref)


def test_text_samples_are_rejected():
    with pytest.raises(ValueError, match="one real number"):
        CUSUM().update(cast(Any, "1.0"))


def test_run_lengths_read_from_alarms_match_the_markov_chain_at_a_3_sigma_shift():
    # A restarting CUSUM returns to its initial state at every alarm, so the run lengths
    # read from .alarms of one long stream are i.i.d.; consecutive alarm samples are
    # separate events (merging them gave ARL1 2.35 instead of 2.19 here).
    import warnings

    from scipy.linalg import LinAlgWarning

    n = 200_000
    x = np.random.default_rng(20261215).standard_normal(n) + 3.0
    r = CUSUM(k=0.5, h=4.0).run(x)
    lengths = np.diff(np.concatenate(([-1], r.alarms)))
    m = lengths.size
    mean = lengths.mean()
    half = 3.29 * lengths.std(ddof=1) / np.sqrt(m)  # 99.9% normal interval, m ~ 9e4
    with warnings.catch_warnings():
        # the downward chain (ARL ~ 1e13 at this shift) is ill-conditioned; it adds ~1e-13
        warnings.simplefilter("ignore", LinAlgWarning)
        ref = cusum_arl(0.5, 4.0, 3.0)
        finer = cusum_arl(0.5, 4.0, 3.0, n_states=1600)
    assert abs(ref - finer) < 0.01 * half  # the chain's discretisation is negligible here
    assert mean - half <= ref <= mean + half, (mean, half, ref)
    # the interval is tight enough to see the merged-events reading as wrong
    rising = np.flatnonzero(r.alarm & ~np.concatenate(([False], r.alarm[:-1])))
    merged = np.diff(np.concatenate(([-1], rising))).mean()
    assert not mean - half <= merged <= mean + half


def test_ewma_with_a_tiny_smoothing_constant_is_well_defined():
    # lam = 1e-300: 1 - (1 - lam)**(2k) cancels to 0 in floating point; the chart is then
    # the standardised cumulative sum, which is what it computes
    x = np.random.default_rng(1).standard_normal(500) + 0.2
    for lam in (1e-300, 5e-324):
        r = EWMA(lam=lam, L=3.0).run(x)
        k = np.arange(1, x.size + 1)
        limit = np.abs(np.cumsum(x)) / np.sqrt(k)
        first = int(np.argmax(limit > 3.0)) if (limit > 3.0).any() else x.size
        np.testing.assert_allclose(r.statistic[:first], limit[:first], rtol=1e-12)
        asym = EWMA(lam=lam, exact_limits=False).run(x).statistic
        assert np.all(np.isfinite(asym)) and np.all(asym < 1e-140)


@pytest.mark.parametrize("lam", [1e-3, 0.05, 0.3, 1.0])
def test_ewma_equals_the_textbook_recursion(lam):
    x = np.random.default_rng(2).standard_normal(400)
    r = EWMA(lam=lam, L=np.inf).run(x)
    z, ref = 0.0, []
    for i, u in enumerate(x, start=1):
        z = lam * u + (1 - lam) * z
        ref.append(abs(z) / np.sqrt(lam / (2 - lam) * (1 - (1 - lam) ** (2 * i))))
    np.testing.assert_allclose(r.statistic, ref, rtol=1e-9)


def test_variance_cusum_at_extreme_ratios_is_well_defined():
    x = np.array([0.3, -1.2, 0.0, 2.5, 0.0, 0.0, 1.0])
    for ratio in (1e300, 1e-300, 1e200):
        for two_sided in (False, True):
            r = VarianceCUSUM(ratio=ratio, h=5.0, two_sided=two_sided).run(x)
            assert np.all(np.isfinite(r.statistic))
    # sigma -> 1e-300 sigma: the likelihood ratio is ln(1e300) at z = 0 exactly, and -inf
    # (a restart at 0) anywhere else
    r = VarianceCUSUM(ratio=1e-300, h=np.inf).run(x)
    expect = [0.0, 0.0, 300 * np.log(10), 0.0, 300 * np.log(10), 600 * np.log(10), 0.0]
    np.testing.assert_allclose(r.statistic, expect, rtol=1e-12)


def test_numpy_integer_and_float_parameters_are_accepted():
    x = np.random.default_rng(3).standard_normal(100)
    np_: Any = np  # the hints say int/float; numpy scalars are what this test passes
    a = GLRCUSUM(window=np_.int64(20), h=np_.float32(8.0)).run(x).statistic
    b = GLRCUSUM(window=20, h=8.0).run(x).statistic
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("cls", [CUSUM, EWMA, GLRCUSUM, VarianceCUSUM])
def test_standardised_overflow_is_refused_not_a_silent_nan(
    cls: type[CUSUM | EWMA | GLRCUSUM | VarianceCUSUM],
) -> None:
    # EWMA(L=inf, sigma=1e-10).run([1e300, -1e300, ...]) gave [inf, nan, nan, ...]
    det = cls(sigma=1e-10)
    det.run(np.zeros(5))
    before = det.run(np.zeros(3)).statistic
    det.reset()
    det.run(np.zeros(5))
    with pytest.raises(ValueError, match="standard deviations from mu0"):
        det.run(np.array([1e300, -1e300, 0.0]))
    with pytest.raises(ValueError, match="standard deviations from mu0"):
        det.update(-1e300)
    np.testing.assert_array_equal(det.run(np.zeros(3)).statistic, before)
