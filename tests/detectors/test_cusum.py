"""CUSUM family: published ARLs, Markov chain against Monte Carlo."""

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
        CUSUM().update("1.0")
