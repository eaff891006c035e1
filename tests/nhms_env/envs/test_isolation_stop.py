"""Issue 12: the isolator's sequential stop rule, recorded and calibrated."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import beta

from nhms_env import FaultSampler
from nhms_env.envs import (
    DecisionTrace,
    SinusoidPolicy,
    StopRule,
    choose_stop_rule,
    record_decisions,
    run_episodes,
)

KW: dict[str, Any] = {
    "plant_uncertainty": {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2},
    "fault_sampler": FaultSampler(onset=(0.0, 0.15)),
    "horizon": 400,
}
POLICY = SinusoidPolicy(0.5, (3.0, 2.0))
SEEDS = [1, 2, 3, 4, 6, 8]


@pytest.fixture(scope="module")
def trace() -> DecisionTrace:
    return record_decisions(KW, POLICY, SEEDS, batch=4)


def test_trace_is_the_run_and_reproduces_the_isolators_rule(trace: DecisionTrace) -> None:
    ep = trace.episodes
    assert ep is not None
    ref = run_episodes(KW, POLICY, SEEDS)
    np.testing.assert_array_equal(ep.belief, ref.belief)
    assert trace.decision.shape == (len(SEEDS), KW["horizon"] + 1)
    assert (ep.isolation_step >= 0).sum() >= 3  # the test needs isolations to compare
    step, hyp = trace.first_isolation(0.95, 20)  # the env's default rule
    np.testing.assert_array_equal(step, ep.isolation_step)
    np.testing.assert_array_equal(hyp, ep.isolated)
    # the last recorded sample is the final decision
    np.testing.assert_array_equal(trace.decision[:, -1], ep.decision)


@pytest.mark.parametrize(("confidence", "min_dwell"), [(0.999, 60), (0.6, 1)])
def test_any_rule_replayed_equals_the_env_run_with_it(
    trace: DecisionTrace, confidence: float, min_dwell: int
) -> None:
    """The stop rule does not feed back: the trace gives every rule's isolations exactly."""
    kw = KW | {"confidence": confidence, "min_dwell": min_dwell}
    ep = run_episodes(kw, POLICY, SEEDS)
    np.testing.assert_array_equal(ep.belief, trace.episodes.belief)  # type: ignore[union-attr]
    step, hyp = trace.first_isolation(confidence, min_dwell)
    np.testing.assert_array_equal(step, ep.isolation_step)
    np.testing.assert_array_equal(hyp, ep.isolated)


def _reference_first_isolation(t: DecisionTrace, c: float, d: int) -> tuple[list[int], list[int]]:
    """The rule written out sample by sample, episode by episode."""
    steps, hyps = [], []
    for i in range(t.truth.size):
        run, prev, found = 0, -1, (-1, -1)
        for k in range(t.n_samples):
            j = int(t.decision[i, k])
            ok = bool(t.detected[i, k]) and j > 0 and t.top_belief[i, k] >= c
            run = run + 1 if ok and j == prev else (1 if ok else 0)
            prev = j if ok else -1
            if run >= d:
                found = (k, j)
                break
        steps.append(found[0])
        hyps.append(found[1])
    return steps, hyps


@st.composite
def synthetic_traces(draw: st.DrawFn) -> DecisionTrace:
    n = draw(st.integers(1, 5))
    h = draw(st.integers(1, 30))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    return DecisionTrace(
        truth=rng.integers(0, 7, n),
        onset_step=rng.integers(-1, h, n),
        decision=rng.integers(0, 3, (n, h)).astype(np.int8),  # few hypotheses: long runs
        top_belief=rng.choice([0.5, 0.9, 0.95, 0.99, 0.999], (n, h)),
        detected=rng.random((n, h)) < 0.8,
    )


@settings(max_examples=150, deadline=None)
@given(
    synthetic_traces(),
    st.sampled_from([0.51, 0.9, 0.95, 0.99, 0.999]),
    st.integers(1, 8),
)
def test_first_isolation_equals_the_rule_written_out(t: DecisionTrace, c: float, d: int) -> None:
    step, hyp = t.first_isolation(c, d)
    ref_step, ref_hyp = _reference_first_isolation(t, c, d)
    assert step.tolist() == ref_step
    assert hyp.tolist() == ref_hyp


def _hand_trace() -> DecisionTrace:
    """Five episodes of truth 1; two open with a 10-sample wrong spell (hypothesis 2, belief
    0.97), then all hold hypothesis 1 at 0.999."""
    n, h = 5, 40
    dec = np.ones((n, h), dtype=np.int8)
    top = np.full((n, h), 0.999)
    dec[:2, :10] = 2
    top[:2, :10] = 0.97
    return DecisionTrace(
        truth=np.ones(n, dtype=np.int64),
        onset_step=np.zeros(n, dtype=np.int64),
        decision=dec,
        top_belief=top,
        detected=np.ones((n, h), dtype=bool),
    )


def test_stop_table_counts_and_bounds() -> None:
    t = _hand_trace()
    tab = t.stop_table([0.95, 0.99], [5, 20])
    row = tab[(tab["confidence"] == 0.95) & (tab["min_dwell"] == 5)].iloc[0]
    assert (row["isolations"], row["wrong_isolations"], row["correct_isolations"]) == (5, 2, 3)
    assert row["wrong_upper"] == pytest.approx(beta.ppf(0.95, 3, 3))
    row = tab[(tab["confidence"] == 0.99) & (tab["min_dwell"] == 5)].iloc[0]
    assert row["wrong_isolations"] == 0 and row["isolations"] == 5
    assert row["wrong_upper"] == pytest.approx(1 - 0.05 ** (1 / 5))  # zero of five
    # the wrong spell lasts 10 samples: a dwell of 20 outlasts it even at 0.95
    row = tab[(tab["confidence"] == 0.95) & (tab["min_dwell"] == 20)].iloc[0]
    assert row["wrong_isolations"] == 0
    assert row["delay_median_steps"] == 19  # 29 in the two, 19 in the other three


def test_calibration_picks_the_most_powerful_admissible_rule() -> None:
    t = _hand_trace()
    cal = choose_stop_rule(t, alpha=0.5, confidences=[0.95, 0.99], dwells=[5, 20])
    assert isinstance(cal, StopRule)
    # (0.99, 5) and (0.95, 20) are error-free; (0.99, 5) isolates as many, sooner
    assert (cal.confidence, cal.min_dwell, cal.met) == (0.99, 5, True)
    assert cal.wrong_upper <= 0.5
    assert cal.env_kwargs() == {"confidence": 0.99, "min_dwell": 5}
    assert "met" in cal.summary()
    # nothing can be bounded below 0.05 with five isolations: the smallest bound, flagged
    strict = choose_stop_rule(t, alpha=0.05, confidences=[0.95, 0.99], dwells=[5, 20])
    assert not strict.met and strict.wrong_upper > 0.05
    assert "NOT met" in strict.summary()


def test_calibration_plot_returns_a_figure() -> None:
    from matplotlib.figure import Figure

    fig = choose_stop_rule(_hand_trace(), alpha=0.5).plot()
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.5}, "alpha"),
        ({"alpha": float("nan")}, "alpha"),
        ({"level": 1.0}, "level"),
        ({"confidences": []}, "confidences"),
        ({"confidences": [1.0]}, "confidence"),
        ({"confidences": [0.5]}, "confidence"),
        ({"dwells": [0]}, "min_dwell"),
        ({"dwells": [2.5]}, "min_dwell"),
        ({"dwells": "20"}, "dwells"),
    ],
)
def test_bad_arguments_name_themselves(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        choose_stop_rule(_hand_trace(), **kwargs)


def test_bad_traces_are_refused() -> None:
    good = _hand_trace()
    with pytest.raises(TypeError, match="trace"):
        choose_stop_rule(good.top_belief)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="decision"):
        DecisionTrace(
            good.truth, good.onset_step, good.decision[:3], good.top_belief, good.detected
        )
    with pytest.raises(ValueError, match="truth"):
        DecisionTrace(
            good.truth[:, None], good.onset_step, good.decision, good.top_belief, good.detected
        )
    with pytest.raises(ValueError, match="onset_step"):
        DecisionTrace(
            good.truth, good.onset_step[:2], good.decision, good.top_belief, good.detected
        )
    with pytest.raises(ValueError, match="seeds"):
        record_decisions(KW, POLICY, [])
    with pytest.raises(ValueError, match="detected"):
        DecisionTrace(good.truth, good.onset_step, good.decision, good.top_belief, good.top_belief)
    with pytest.raises(ValueError, match="decision"):
        DecisionTrace(
            good.truth, good.onset_step, good.decision + 0.5, good.top_belief, good.detected
        )
    with pytest.raises(ValueError, match="truth"):
        DecisionTrace(
            good.truth + 0.5, good.onset_step, good.decision, good.top_belief, good.detected
        )


def test_lists_are_accepted_and_traces_have_no_array_equality() -> None:
    g = _hand_trace()
    t = DecisionTrace(
        g.truth.tolist(),
        g.onset_step.tolist(),
        g.decision.tolist(),
        g.top_belief.tolist(),
        g.detected.tolist(),
    )
    np.testing.assert_array_equal(t.first_isolation(0.95, 5)[0], g.first_isolation(0.95, 5)[0])
    assert t != g and t == t  # identity, not an elementwise comparison


def test_confidence_above_the_envs_bound_is_refused() -> None:
    with pytest.raises(ValueError, match="confidence"):
        choose_stop_rule(_hand_trace(), confidences=[1 - 1e-13])


def test_earlier_names_are_aliases_of_the_stop_rule_and_the_belief_map():
    import nhms_env.envs as envs

    assert envs.calibrate_isolation is envs.choose_stop_rule
    assert envs.IsolationCalibration is envs.StopRule
    assert envs.calibrate_belief is envs.fit_belief_map
    assert envs.BeliefCalibration is envs.BeliefMap
    assert {"calibrate_isolation", "calibrate_belief"}.isdisjoint(envs.__all__)
