"""Issue 12 item 3: the isolator's evidence algebra, its batching, and its calibration under
mismatch and an unknown onset."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binom, binomtest, chi2
from scipy.stats import multivariate_normal as mvn

from nhms_env import FaultSampler
from nhms_env.envs import (
    HYPOTHESES,
    NHMSActiveDiagnosisEnv,
    SinusoidPolicy,
    run_episode,
    run_episodes,
)
from nhms_env.envs import _evidence as ev

FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}


def _sums(rng: np.random.Generator, n: int, D: int, V: int, w: np.ndarray):
    e = rng.normal(size=(n, 1, 2))
    N = rng.normal(size=(n, 1, D, 2))
    S1 = rng.normal(size=(n, 1, V, 2))
    S2 = rng.normal(size=(n, 1, V, 2))
    per = ev.increments(w, e, N, S1, S2, None)
    lag = ev.increments(w, e[1:], N[1:], S1[1:], S2[1:], (e[:-1], N[:-1], S1[:-1], S2[:-1]), True)
    tot = {k: v.sum(0) for k, v in per.items()} | {k: lag[k] for k in ev.LAG_KEYS}
    return ev.Sums(**tot), per, (e, N, S1, S2)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), theta=st.floats(-2, 2), n=st.integers(2, 8))
def test_quartic_is_the_exact_gaussian_marginal(seed: int, theta: float, n: int) -> None:
    """The quartic's value equals log N(e | d(theta) + N'm, W^-1 + N'P0 N) minus the same at
    theta = 0, computed densely with scipy (the nuisance integrated out exactly)."""
    rng = np.random.default_rng(seed)
    D, V = 3, 2
    w = np.array([2.0, 0.5])
    s, _, (e, N, S1, S2) = _sums(rng, n, D, V, w)
    m = 0.3 * rng.normal(size=(1, D))
    P0 = np.diag(rng.uniform(0.2, 2.0, D))
    M, u0, _ = ev.posterior_nuisance(s, m, np.linalg.inv(P0))
    k = ev.quartic(s, m, M, u0)
    J = N[:, 0].transpose(0, 2, 1).reshape(2 * n, D)
    cov = np.diag(np.tile(1 / w, n)) + J @ P0 @ J.T

    def dense(t: float, v: int) -> float:
        d = (S1[:, 0, v] * t + S2[:, 0, v] * t * t).ravel()
        return float(mvn(d + J @ m[0], cov).logpdf(e[:, 0].ravel()))

    for v in range(V):
        want = dense(theta, v) - dense(0.0, v)
        got = float(ev.poly(tuple(a[0, v] for a in k), np.asarray(theta)))
        assert got == pytest.approx(want, rel=1e-8, abs=1e-8)


def test_residual_statistics_and_sandwich_match_direct_sums() -> None:
    rng = np.random.default_rng(1)
    n, D, V, L = 40, 3, 2, 10
    w = np.array([2.0, 0.5])
    s, per, (e, N, S1, S2) = _sums(rng, n, D, V, w)
    th = rng.normal(size=(1, V))
    de = rng.normal(size=(1, V, D))
    rss, lag = ev.residual_stats(s, th, de)
    starts = np.arange(0, n, L)
    blocks = {k: np.moveaxis(np.add.reduceat(per[k], starts, axis=0), 0, 1) for k in ev.BLOCK_KEYS}
    p0 = np.diag([2.0, 1.0, 0.5])
    sand = ev.sandwich(blocks, s, p0, th, de)
    for v in range(V):
        t, d = th[0, v], de[0, v]
        r = e[:, 0] - S1[:, 0, v] * t - S2[:, 0, v] * t * t - np.einsum("i,kic->kc", d, N[:, 0])
        assert rss[0, v] == pytest.approx((r * w * r).sum(), rel=1e-10)
        assert lag[0, v] == pytest.approx((r[1:] * w * r[:-1]).sum(), rel=1e-10)
        q = S1[:, 0, v] + 2 * t * S2[:, 0, v]
        A = np.einsum("kic,kjc->ij", N[:, 0] * w, N[:, 0]) + p0
        Lv = np.linalg.solve(A, np.einsum("kic,kc->i", N[:, 0] * w, q))
        q = q - np.einsum("i,kic->kc", Lv, N[:, 0])  # efficient score direction
        g = np.add.reduceat((q * w * r).sum(-1), starts)
        info = np.add.reduceat((q * w * q).sum(-1), starts)
        m = int((info > 0.01 * info.max()).sum())  # informative blocks: chi-square upper bound
        want = (g * g).sum() / info.sum() * m / chi2.ppf(0.1, m)
        assert sand[0, v] == pytest.approx(max(want, 1.0), rel=1e-9)


def test_batch_equals_single_episodes() -> None:
    """run_episodes (all episodes in lockstep) reproduces run_episode on the single env."""
    kw: dict[str, Any] = {
        "plant_uncertainty": FULL,
        "fault_sampler": FaultSampler(onset=(0.0, 0.15)),
        "horizon": 250,
    }
    pol = SinusoidPolicy(0.3, (3.0, 2.0))
    seeds = [2, 5, 9]
    batch = run_episodes(kw, pol, seeds, batch=2)
    env = NHMSActiveDiagnosisEnv(**kw)
    for i, s in enumerate(seeds):
        out = run_episode(env, pol, s)
        np.testing.assert_array_equal(out["info"]["belief"], batch.belief[i])
        assert out["return"] == batch.returns[i]
        assert HYPOTHESES.index(out["info"]["decision"]) == batch.decision[i]


def test_belief_is_a_distribution_under_mismatch() -> None:
    env = NHMSActiveDiagnosisEnv(
        plant_uncertainty=FULL, fault_sampler=FaultSampler(onset=(0.0, 0.1)), horizon=200
    )
    out = run_episode(env, SinusoidPolicy(1.0, (3.0, 2.0)), 4)
    b = out["info"]["belief"]
    assert np.isfinite(b).all() and (b >= 0).all() and abs(b.sum() - 1) < 1e-12


# Sequential error target: an isolation is named once a belief >= 1 - alpha held for
# min_dwell samples; calibrated, such an isolation is wrong with probability <= alpha.
_ALPHA = 0.05


@pytest.mark.slow
def test_calibrated_under_full_mismatch_and_random_onset() -> None:
    """42 stratified, seeded episodes (6 per class) at issue 12's full mismatch with the
    onset uniform on [0, 0.5] s and a full-amplitude sinusoid:

    * wrong first isolations: compatible with a rate <= alpha (below the 99.9 % binomial
      quantile of the isolations made);
    * final decisions stated with confidence >= 0.95 are right with a rate whose 99 %
      Clopper-Pearson upper bound reaches 0.95 (not shown overconfident);
    * accuracy: the lower 99 % bound above 0.8 (the passive baseline cannot reach it:
      friction is invisible at rest).
    """
    from nhms_env.envs.design import _stratified_seeds

    sampler = FaultSampler(onset=(0.0, 0.5))
    seeds = _stratified_seeds(sampler, 1e-3, 6, 500)
    kw = {"plant_uncertainty": FULL, "fault_sampler": sampler}
    r = run_episodes(kw, SinusoidPolicy(1.0, (3.0, 2.0)), seeds)
    made = r.isolated >= 0
    wrong = int((made & (r.isolated != r.truth)).sum())
    assert wrong <= binom.ppf(0.999, int(made.sum()), _ALPHA), (wrong, int(made.sum()))
    sure = r.confidence >= 0.95
    k, n = int(r.correct[sure].sum()), int(sure.sum())
    assert n >= 20 and binomtest(k, n).proportion_ci(0.99).high >= 0.95, (k, n)
    acc = binomtest(int(r.correct.sum()), len(seeds)).proportion_ci(0.99)
    assert acc.low > 0.8, (int(r.correct.sum()), len(seeds))
