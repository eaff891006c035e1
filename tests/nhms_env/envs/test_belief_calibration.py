"""Issue 12: reliability of the final belief, and its recalibration (temperature and lapse)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from nhms_env.envs import BeliefMap, fit_belief_map, reliability
from nhms_env.envs.belief_calibration import _recalibrate

K = 7
TINY = st.sampled_from([0.0, 5e-324, 1e-310, 1e-300])  # exact zeros and subnormals


def _softmax(z: np.ndarray) -> np.ndarray:
    p = np.exp(z - z.max(axis=1, keepdims=True))
    return np.asarray(p / p.sum(axis=1, keepdims=True))


def _draw(rng: np.random.Generator, p: np.ndarray) -> np.ndarray:
    """One class per row of the probability rows p (inverse CDF)."""
    c = p.cumsum(axis=1)
    u = rng.random((p.shape[0], 1)) * c[:, -1:]
    return np.asarray((u > c).sum(axis=1))


def _hessian_se(f: Callable[[np.ndarray], float], x: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Standard errors from the inverse finite-difference Hessian of a total NLL f at x."""
    d = x.size
    H = np.empty((d, d))
    for i in range(d):
        for j in range(d):
            e_i, e_j = np.eye(d)[i] * h, np.eye(d)[j] * h
            H[i, j] = (
                f(x + e_i + e_j) - f(x + e_i - e_j) - f(x - e_i + e_j) + f(x - e_i - e_j)
            ) / (4 * h * h)
    return np.sqrt(np.diag(np.linalg.inv(H)))


def test_reliability_of_a_hand_example() -> None:
    b = np.array([[0.9, 0.1], [0.8, 0.2], [0.3, 0.7], [0.45, 0.55]])
    truth = np.array([0, 1, 1, 0])
    r = reliability(b, truth, bins=2)  # bins [0.5, 0.75), [0.75, 1]
    assert r.table["n"].tolist() == [2, 2]
    np.testing.assert_allclose(r.table["confidence"], [0.625, 0.85])
    np.testing.assert_allclose(r.table["accuracy"], [0.5, 0.5])
    assert r.ece == pytest.approx((2 * 0.125 + 2 * 0.35) / 4)
    assert r.accuracy == 0.5
    assert r.log_score == pytest.approx(np.log([0.9, 0.2, 0.7, 0.45]).mean())


def test_temperature_is_recovered_within_its_standard_error() -> None:
    """Beliefs sharpened three-fold from a calibrated model: the fit finds T = 3, within 4
    standard errors from the observed information (the seed is fixed: a wrong fit fails it,
    a right one would fail for about 6e-5 of seeds)."""
    rng = np.random.default_rng(20261215)
    n = 3000
    z = rng.normal(0.0, 1.5, (n, K))
    truth = _draw(rng, _softmax(z))
    sharp = _softmax(3.0 * z)
    cal = fit_belief_map(sharp, truth, lapse=False)
    rows = np.arange(n)

    def total_nll(x: np.ndarray) -> float:
        return float(-np.log(_recalibrate(sharp, math.exp(x[0]), 0.0)[rows, truth]).sum())

    se = _hessian_se(total_nll, np.array([math.log(cal.temperature)]))[0]
    assert abs(math.log(cal.temperature) - math.log(3.0)) < 4 * se
    assert cal.lapse == 0.0
    assert cal.log_score_after > cal.log_score_before


def test_lapse_is_recovered_within_its_standard_error() -> None:
    """A calibrated model that is simply wrong (truth uniform) in 10 % of episodes."""
    rng = np.random.default_rng(7)
    n, eps0 = 4000, 0.1
    p = _softmax(rng.normal(0.0, 3.0, (n, K)))
    truth = _draw(rng, (1 - eps0) * p + eps0 / K)
    cal = fit_belief_map(p, truth)
    rows = np.arange(n)

    def total_nll(x: np.ndarray) -> float:
        eps = 1.0 / (1.0 + math.exp(-x[1]))
        return float(-np.log(_recalibrate(p, math.exp(x[0]), eps)[rows, truth]).sum())

    x = np.array([math.log(cal.temperature), math.log(cal.lapse / (1 - cal.lapse))])
    se = _hessian_se(total_nll, x)
    assert abs(x[0]) < 4 * se[0]
    assert abs(x[1] - math.log(eps0 / (1 - eps0))) < 4 * se[1]


def test_held_out_log_score_matches_the_true_model() -> None:
    """Fitted on one sample, applied to another: the recalibrated beliefs score as well as
    the true (calibrated) ones, within 4 standard errors of the paired difference, while the
    raw overconfident beliefs score worse by more than that."""
    rng = np.random.default_rng(3)
    n = 3000
    z_tr, z_te = rng.normal(0.0, 1.5, (n, K)), rng.normal(0.0, 1.5, (n, K))
    cal = fit_belief_map(_softmax(3 * z_tr), _draw(rng, _softmax(z_tr)))
    t_te = _draw(rng, _softmax(z_te))
    rows = np.arange(n)
    true = np.log(_softmax(z_te)[rows, t_te])
    fitted = np.log(cal.apply(_softmax(3 * z_te))[rows, t_te])
    raw = np.log(_softmax(3 * z_te)[rows, t_te])
    d = fitted - true
    assert abs(d.mean()) < 4 * d.std(ddof=1) / math.sqrt(n)
    d_raw = raw - true
    assert d_raw.mean() < -4 * d_raw.std(ddof=1) / math.sqrt(n)
    assert (
        reliability(cal.apply(_softmax(3 * z_te)), t_te).ece
        < reliability(_softmax(3 * z_te), t_te).ece
    )


@settings(max_examples=100, deadline=None)
@given(
    arrays(np.float64, (6, K), elements=st.floats(1e-6, 1.0) | TINY),
    st.floats(0.01, 100.0),
    st.floats(0.0, 0.5),
)
def test_recalibration_keeps_every_decision(raw: np.ndarray, t: float, eps: float) -> None:
    raw[:, 0] = np.maximum(raw[:, 0], 1e-6)
    b = raw / raw.sum(axis=1, keepdims=True)
    top = np.sort(b, axis=1)
    distinct = top[:, -1] > top[:, -2] * (1 + 1e-6)
    out = BeliefMap(t, eps, 1, 0.0, 0.0).apply(b)
    np.testing.assert_allclose(out.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(out >= 0)
    np.testing.assert_array_equal(out.argmax(axis=1)[distinct], b.argmax(axis=1)[distinct])


def test_identity_map_and_plot() -> None:
    from matplotlib.figure import Figure

    b = _softmax(np.random.default_rng(0).normal(size=(20, K)))
    np.testing.assert_allclose(BeliefMap(1.0, 0.0, 20, 0.0, 0.0).apply(b), b)
    fig = reliability(b, np.zeros(20, dtype=int)).plot()
    assert isinstance(fig, Figure)
    assert "temperature" in fit_belief_map(b, np.zeros(20, dtype=int)).summary()


def test_a_truth_at_belief_zero_needs_the_lapse() -> None:
    b = np.array([[1.0, 0.0], [0.5, 0.5]])
    t = np.array([1, 0])
    with pytest.raises(ValueError, match="lapse=True"):
        fit_belief_map(b, t, lapse=False)
    cal = fit_belief_map(b, t)
    assert 0 < cal.lapse <= 0.5 and math.isfinite(cal.log_score_after)


@pytest.mark.parametrize(
    ("belief", "truth", "match"),
    [
        (np.ones((3, 1)), np.zeros(3, dtype=int), "belief"),
        (np.full((2, 2), 0.7), np.zeros(2, dtype=int), "sum to 1"),
        (np.array([[0.5, np.nan], [0.5, 0.5]]), np.zeros(2, dtype=int), "belief"),
        (np.array([[1.5, -0.5], [0.5, 0.5]]), np.zeros(2, dtype=int), "belief"),
        (np.full((2, 2), 0.5), np.zeros(3, dtype=int), "truth"),
        (np.full((2, 2), 0.5), np.array([0.0, 1.0]), "truth"),
        (np.full((2, 2), 0.5), np.array([0, 2]), "truth"),
        (np.array([["a", "b"]]), np.zeros(1, dtype=int), "belief"),
    ],
)
def test_bad_input_names_the_argument(belief: object, truth: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        fit_belief_map(belief, truth)
    with pytest.raises(ValueError, match=match):
        reliability(belief, truth)


def test_bad_bins_and_lapse() -> None:
    b = np.full((2, 2), 0.5)
    with pytest.raises(ValueError, match="bins"):
        reliability(b, np.zeros(2, dtype=int), bins=0)
    with pytest.raises(ValueError, match="lapse"):
        fit_belief_map(b, np.zeros(2, dtype=int), lapse=1)  # type: ignore[arg-type]


def _capped(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """Beliefs whose top confidence c is right with probability min(c, 0.75): calibrated
    below 0.75, overconfident above (what no single temperature bends), and the ideal map."""
    c = rng.uniform(0.3, 1.0, n)
    b = np.repeat(((1 - c) / (K - 1))[:, None], K, axis=1)
    top = rng.integers(0, K, n)
    b[np.arange(n), top] = c
    a = np.minimum(c, 0.75)
    ideal = np.repeat(((1 - a) / (K - 1))[:, None], K, axis=1)
    ideal[np.arange(n), top] = a
    return b, top, a, ideal


def _truths(rng: np.random.Generator, top: np.ndarray, a: np.ndarray) -> np.ndarray:
    other = (top + rng.integers(1, K, top.size)) % K
    return np.where(rng.random(top.size) < a, top, other)


def test_isotonic_map_reaches_the_ideal_maps_calibration() -> None:
    """Held out, the isotonic map's ECE is within 4 sds (the ideal map's ECE spread over 40
    fresh draws of the truth) of the ideal map's own ECE on the same sample, while the raw
    beliefs fail that check: the check has power."""
    rng = np.random.default_rng(5)
    n = 3000
    b_tr, top_tr, a_tr, _ = _capped(rng, n)
    cal = fit_belief_map(b_tr, _truths(rng, top_tr, a_tr), method="isotonic")
    assert cal.method == "isotonic" and "isotonic" in cal.summary()
    b, top, a, ideal = _capped(rng, n)
    t = _truths(rng, top, a)
    sd = float(np.std([reliability(ideal, _truths(rng, top, a)).ece for _ in range(40)], ddof=1))
    floor = reliability(ideal, t).ece
    assert reliability(cal.apply(b), t).ece <= floor + 4 * sd
    assert reliability(b, t).ece > floor + 4 * sd


@settings(max_examples=150, deadline=None)
@given(
    arrays(np.float64, (6, K), elements=st.floats(1e-3, 1.0) | TINY),
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=6),
)
def test_isotonic_remap_keeps_every_decision(raw: np.ndarray, ys: list[float]) -> None:
    raw[:, 0] = np.maximum(raw[:, 0], 1e-3)  # every row holds some belief
    b = raw / raw.sum(axis=1, keepdims=True)
    top = np.sort(b, axis=1)
    distinct = top[:, -1] > top[:, -2] * (1 + 1e-6)
    x = np.linspace(1 / K, 1.0, len(ys))
    cal = BeliefMap(1.0, 0.0, 1, 0.0, 0.0, method="isotonic", knots=(x, np.sort(ys)))
    out = cal.apply(b)
    np.testing.assert_allclose(out.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(out >= 0)
    np.testing.assert_array_equal(out.argmax(axis=1)[distinct], b.argmax(axis=1)[distinct])


def test_isotonic_handles_certain_beliefs_and_bad_method() -> None:
    b = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, 0.8, 0.0]])
    t = np.array([0, 1, 1])
    cal = fit_belief_map(b, t, method="isotonic")
    out = cal.apply(b)
    assert np.all(np.isfinite(out)) and np.all(out[:, 0][:2] < 1.0)
    np.testing.assert_allclose(out[0, 1:], out[0, 1])  # the rest spread evenly
    with pytest.raises(ValueError, match="method"):
        fit_belief_map(b, t, method="platt")
