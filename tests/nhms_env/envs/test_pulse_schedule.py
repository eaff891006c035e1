"""Issue 18 part 3: the RL recipe's action parametrisation (numpy only, no SB3 needed)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from nhms_env.envs._pulse_schedule import FEATURES, PulseSchedule


@settings(max_examples=40, deadline=None)
@given(
    decisions=arrays(np.float64, (10, 3, 2), elements=st.floats(-3.0, 3.0)),
    energy=st.floats(1e-4, 0.2),
)
def test_every_episode_within_the_budget_whatever_the_decisions(
    decisions: np.ndarray, energy: float
) -> None:
    """Any decisions (even out of range) keep every episode at or below its budget, and every
    action within [-1, 1]."""
    s = PulseSchedule(3, energy, 200, 20)
    spent = np.zeros(3)
    for k in range(200):
        if k % 20 == 0:
            s.decide(decisions[k // 20], k)
        a = s.actions(k)
        assert np.abs(a).max() <= 1.0
        spent += 0.5 * (a * a).sum(axis=1)
    assert (spent / 200 <= energy * (1 + 1e-9)).all()
    np.testing.assert_allclose(spent, s.spent, rtol=1e-12)


def test_a_full_pulse_spends_the_reserve_and_holding_keeps_it() -> None:
    """Decision (1, 0) fires the whole reserve (half the budget) in one pulse of equal
    amplitude on both channels; (-1, 0) fires nothing and keeps the carrier at its level."""
    e, horizon = 0.006, 1000
    s = PulseSchedule(2, e, horizon, 50)
    s.decide(np.array([[-1.0, 0.0], [1.0, 0.0]]), 0)
    a = np.array([s.actions(k) for k in range(50)])  # (steps, episodes, 2)
    hold, fire = a[:, 0], a[:, 1]
    np.testing.assert_allclose(np.abs(hold), np.sqrt(0.5 * e))  # the carrier, both channels
    pulse = fire[:5]
    np.testing.assert_allclose(pulse[:, 0], pulse[:, 1])
    np.testing.assert_allclose(0.5 * (pulse**2).sum(), 0.5 * e * horizon)
    assert s.reserve[1] < 1e-12 < s.reserve[0]
    f = s.features(np.full((2, 13), 1 / 7), 50)
    assert f.shape == (2, FEATURES) and f.dtype == np.float32
    assert f[0, -1] == 1.0 and f[1, -1] == 0.0  # reserve left
    assert np.abs(f).max() <= 1.0


def test_carrier_bits_follow_the_episode_generator() -> None:
    """The same Generator seed gives the same carrier; another seed another one."""
    runs = []
    for seed in (5, 5, 6):
        s = PulseSchedule(1, 0.01, 300, 50)
        s.reset(np.arange(1), [np.random.default_rng(seed)])
        s.decide(np.zeros((1, 2)), 0)
        runs.append(np.array([s.actions(k) for k in range(300)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
