"""AdaptiveDesignPolicy: budget, determinism, arguments, and its belief-driven choices."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nhms_env.envs import HYPOTHESES, AdaptiveDesignPolicy, FaultSampler, run_episodes

NF = 4 + HYPOTHESES.index("no_fault")
LEAK = 4 + HYPOTHESES.index("leakage")


def _obs(belief_index: int) -> np.ndarray:
    o = np.zeros(13)
    o[belief_index] = 1.0
    return o


def _roll(pol: AdaptiveDesignPolicy, beliefs, seed: int = 0) -> np.ndarray:
    """The policy's actions over an episode against a belief sequence (index per step)."""
    pol.reset(seed)
    return np.array([pol.act(_obs(int(beliefs(k))), k) for k in range(pol.horizon)])


def _energy(a: np.ndarray, horizon: int) -> float:
    return float(0.5 * (a * a).sum() / horizon)


@settings(max_examples=40, deadline=None)
@given(
    energy=st.floats(1e-4, 0.01),
    seed=st.integers(0, 2**31 - 1),
    switches=st.lists(st.integers(0, 999), max_size=6),
    reserve=st.booleans(),
)
def test_never_over_budget_whatever_the_belief(energy, seed, switches, reserve):
    # reserve: a first pulse at 0.6 s before the latest onset, so the reserve pulse is planned
    pol = AdaptiveDesignPolicy(
        energy,
        pulse_width=max(5, int(np.ceil(0.5 * energy * 1000))),
        latest_onset=0.8,
        pulse_start=0.6 if reserve else None,
    )
    flips = sorted(switches)
    a = _roll(pol, lambda k: LEAK if sum(k >= s for s in flips) % 2 else NF, seed)
    assert np.all(np.abs(a) <= 1.0)
    assert _energy(a, pol.horizon) <= energy * (1 + 1e-12)
    assert pol.spent <= energy * (1 + 1e-12)


def test_spends_its_budget_and_is_deterministic():
    pol = AdaptiveDesignPolicy(0.006)
    a1 = _roll(pol, lambda k: NF, seed=3)
    a2 = _roll(pol, lambda k: NF, seed=3)
    a3 = _roll(pol, lambda k: NF, seed=4)
    np.testing.assert_array_equal(a1, a2)
    assert not np.array_equal(a1, a3)
    # re-planned carrier: the whole budget is used (to the carrier's last bit), never more
    assert 0.95 * 0.006 <= _energy(a1, 1000) <= 0.006


def test_the_pulse_waits_for_the_latest_onset():
    # one pulse, at max(0.6 s, latest_onset + onset_margin): after every onset the policy
    # covers, so a fault is active when it fires, and no second pulse on a healthy plant
    w = AdaptiveDesignPolicy(0.006).pulse_width
    early = _roll(AdaptiveDesignPolicy(0.006, latest_onset=0.5), lambda k: NF)
    late = _roll(AdaptiveDesignPolicy(0.006, latest_onset=0.8), lambda k: NF)
    later = _roll(AdaptiveDesignPolicy(0.006, latest_onset=0.8, onset_margin=0.1), lambda k: NF)
    assert np.abs(early[600 : 600 + w]).min() > 0.5
    assert np.abs(late[850 : 850 + w]).min() > 0.5
    assert np.abs(later[900 : 900 + w]).min() > 0.5
    # outside the pulse, only the carrier (a PRBS at a level far below the pulse's)
    for a, k in ((early, 600), (late, 850), (later, 900)):
        rest = np.delete(np.abs(a), np.s_[k : k + w], axis=0)
        assert rest.max() < 0.2
        assert 0.95 * 0.006 <= _energy(a, 1000) <= 0.006


def test_pulses_fire_only_while_friction_is_in_play():
    # an explicit first pulse at 0.6 s before the latest onset (0.8 s): a reserve at 0.85 s
    pol = AdaptiveDesignPolicy(0.006, latest_onset=0.8, pulse_start=0.6)
    quiet = _roll(pol, lambda k: NF)  # belief on no_fault: both pulses fire
    found = _roll(pol, lambda k: LEAK)  # settled on leakage: no pulse, the carrier gets it
    k1, k2, w = 600, 850, pol.pulse_width
    assert np.abs(quiet[k1 : k1 + w]).min() > 0.5
    assert np.abs(quiet[k2 : k2 + w]).min() > 0.3
    assert np.abs(found[k1 : k1 + w]).max() < 0.2
    assert np.abs(found[k2 : k2 + w]).max() < 0.3
    # the energy not pulsed goes to the carrier after the decision, not before
    np.testing.assert_array_equal(quiet[:k1], found[:k1])
    assert np.abs(found[k1 + w : k2]).mean() > np.abs(quiet[k1 + w : k2]).mean()
    assert _energy(found, 1000) <= 0.006


def test_late_pulse_waits_for_the_belief_after_the_first():
    # no_fault until 0.7 s, then leakage: the first pulse fires, the reserve does not
    pol = AdaptiveDesignPolicy(0.006, latest_onset=0.8, pulse_start=0.6)
    a = _roll(pol, lambda k: NF if k < 700 else LEAK)
    assert np.abs(a[600:605]).min() > 0.5
    assert np.abs(a[850:855]).max() < 0.3


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"energy": 0.0}, "energy"),
        ({"energy": float("nan")}, "energy"),
        ({"energy": 0.006, "pulse_share": 1.5}, "pulse_share"),
        ({"energy": 0.006, "late_share": -0.1}, "late_share"),
        ({"energy": 0.006, "pulse_share": 0.7, "late_share": 0.5}, "late_share"),
        ({"energy": 0.006, "in_play": 2.0}, "in_play"),
        ({"energy": 0.006, "period": 0}, "period"),
        ({"energy": 0.006, "pulse_width": 1}, "pulse_share"),
        ({"energy": 0.006, "late_pulse": 0.5}, "late_pulse"),
        ({"energy": 0.006, "late_pulse": 0.999}, "late_pulse"),
        ({"energy": 0.006, "dt": 0.0}, "dt"),
        ({"energy": 0.006, "latest_onset": -0.1}, "latest_onset"),
        ({"energy": 0.006, "latest_onset": float("inf")}, "latest_onset"),
        ({"energy": 0.006, "latest_onset": 0.99}, "latest_onset"),
        ({"energy": 0.006, "onset_margin": -0.01}, "onset_margin"),
        ({"energy": 0.006, "pulse_start": -0.1}, "pulse_start"),
        (
            {"energy": 0.006, "latest_onset": 0.8, "pulse_start": 0.6, "late_pulse": 0.6},
            "late_pulse",
        ),
    ],
)
def test_bad_arguments_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name):
        AdaptiveDesignPolicy(**kwargs)


def test_within_budget_and_bit_identical_in_env_episodes():
    kw = {"fault_sampler": FaultSampler(onset=(0.0, 0.8)), "energy_budget": 0.006}
    pol = AdaptiveDesignPolicy(0.006, latest_onset=0.8)
    r = run_episodes(kw, pol, list(range(7)))
    assert np.all(r.energy <= 0.006 * (1 + 1e-12))
    assert np.all(r.energy > 0.9 * 0.006)
    # the same seeds again (other batching): the same episodes, bit for bit
    again = run_episodes(kw, pol, list(range(7)), batch=3)
    for field in ("decision", "belief", "energy", "isolation_step"):
        np.testing.assert_array_equal(getattr(r, field), getattr(again, field))


@pytest.mark.slow
def test_waiting_for_the_latest_onset_finds_friction_that_starts_after_0_6_s():
    # friction starting U(0.6, 0.8) s, 30 seeded episodes: measured 30 / 30 isolated with the
    # pulse at 0.85 s (latest_onset=0.8), 2 / 30 with it at 0.6 s (latest_onset=0.5: before
    # the fault, friction at rest is invisible). Bounds from the measured rates' 95 %
    # Clopper-Pearson ends (0.884, 0.221): P(<= 22 of 30) = 0.018, P(>= 13 of 30) = 0.008.
    kw = {
        "fault_sampler": FaultSampler(kinds=("friction",), onset=(0.6, 0.8)),
        "energy_budget": 0.006,
    }
    seeds = list(range(500, 530))
    waits = run_episodes(kw, AdaptiveDesignPolicy(0.006, latest_onset=0.8), seeds)
    early = run_episodes(kw, AdaptiveDesignPolicy(0.006, latest_onset=0.5), seeds)
    assert int(waits.correct.sum()) >= 23
    assert int(early.correct.sum()) <= 12
    assert np.all(waits.energy <= 0.006 * (1 + 1e-12))


def test_registry_builds_it_for_the_onset_range():
    from nhms_env.envs import make_policy

    assert make_policy("adaptive", energy=0.006).pulse_start is None
    for latest, k in ((0.5, 600), (0.8, 850)):
        pol = make_policy("adaptive", energy=0.006, latest_onset=latest)
        assert pol.latest_onset == latest
        a = _roll(pol, lambda k: NF)
        assert np.abs(a[k : k + pol.pulse_width]).min() > 0.5
    with pytest.raises(ValueError, match="latest_onset"):
        make_policy("adaptive", energy=0.006, latest_onset=-1.0)
