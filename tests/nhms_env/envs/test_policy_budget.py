"""Issue 18 part 2, the policy side: every shipped policy ends *every* episode at or below its
energy budget (mean 0.5 ||a||^2 of the normalised action over the horizon), not on average.

The shipped policies are open loop (their actions do not depend on the observation), so an
episode's energy is that of the action sequence ``act(obs, k)``, k < horizon, after
``reset(seed)``: the tests compute it directly over many seeds and budgets (the env run
computes the same sum, checked once through :func:`run_episodes`). Before the fix
``GaussianPolicy(sqrt(E))`` exceeded E in 230 of 420 episodes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nhms_env.envs import (
    GaussianPolicy,
    PassivePolicy,
    PolicyError,
    PRBSPolicy,
    SinusoidPolicy,
    make_policy,
    pulsed_at,
    run_episodes,
    sinusoid_at,
    stratified_seeds,
    training_seeds,
)

TOL = 1e-9  # relative: rounding of a sum of 1000 float steps
OBS = np.zeros(12)


def _energy(policy, seed: int, horizon: int = 1000) -> float:
    policy.reset(seed)
    a = np.array([np.clip(policy.act(OBS, k), -1, 1) for k in range(horizon)])
    return float(0.5 * (a * a).sum() / horizon)


ENERGIES = st.floats(1e-4, 0.2)


def test_gaussian_spends_exactly_its_budget_in_each_of_420_episodes() -> None:
    e = 0.006
    got = np.array([_energy(GaussianPolicy(math.sqrt(e)), s) for s in range(420)])
    assert (got <= e * (1 + TOL)).all()
    np.testing.assert_allclose(got, e, rtol=1e-12)  # 13 sd below the clip: no clipping


def test_gaussian_is_still_white_gaussian_up_to_one_scale_per_episode() -> None:
    # the draws are today's N(0, std^2) stream, scaled by one factor near 1 per episode
    p = GaussianPolicy(0.1)
    p.reset(3)
    a = np.array([p.act(OBS, k) for k in range(1000)])
    raw = 0.1 * np.random.default_rng([3, 0x47415553]).standard_normal((1000, 2))
    c = a / raw
    np.testing.assert_allclose(c, c[0, 0], rtol=1e-12)
    assert abs(c[0, 0] - 1) < 5 / math.sqrt(2000)  # the scale is the sd's sampling error


@settings(max_examples=60, deadline=None)
@given(e=ENERGIES, seed=st.integers(0, 2**31), std2=st.floats(0.0, 1.0))
def test_gaussian_within_budget(e: float, seed: int, std2: float) -> None:
    p = GaussianPolicy((math.sqrt(e), std2 * math.sqrt(e)), horizon=700)
    assert _energy(p, seed, 700) <= 0.5 * e * (1 + std2**2) * (1 + TOL)


@settings(max_examples=60, deadline=None)
@given(
    e=ENERGIES,
    split=st.floats(0, 1),
    f=st.tuples(st.floats(0.05, 40), st.floats(0.05, 40)),
    seed=st.integers(0, 1000),
)
def test_sinusoid_at_within_budget_whatever_the_frequencies(e, split, f, seed) -> None:
    # a low tone over less than a half-period carries more than its average power
    assert _energy(sinusoid_at(e, split, f), seed) <= e * (1 + TOL)


@settings(max_examples=40, deadline=None)
@given(amp=st.floats(0, 1), f=st.floats(0.05, 20), phase=st.floats(-3, 3))
def test_sinusoid_within_its_nominal_power(amp: float, f: float, phase: float) -> None:
    p = SinusoidPolicy(amp, f, phase)
    assert _energy(p, 0) <= 0.25 * 2 * amp**2 * (1 + TOL)


def test_sinusoid_cap_bites_where_it_must_and_only_there() -> None:
    # 0.3 Hz over 1 s: mean sin^2 = 0.58 > 1/2 -> capped exactly at the average power
    p = SinusoidPolicy(0.2, 0.3)
    assert _energy(p, 0) == pytest.approx(0.25 * 2 * 0.04, rel=1e-9)
    # a whole number of periods spends exactly the average power: untouched
    q = SinusoidPolicy(0.2, (3.0, 2.0))
    q.reset(0)
    a = np.array([q.act(OBS, k) for k in range(1000)])
    t = np.arange(1000) * 1e-3
    ref = 0.2 * np.sin(2 * np.pi * np.array([3.0, 2.0]) * t[:, None])
    np.testing.assert_allclose(a, ref, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(e=ENERGIES, seed=st.integers(0, 2**31), period=st.integers(1, 200))
def test_prbs_and_pulsed_within_budget(e: float, seed: int, period: int) -> None:
    assert _energy(PRBSPolicy(min(1.0, math.sqrt(e)), period), seed) <= e * (1 + TOL)
    assert _energy(pulsed_at(e, period=period), seed) <= e * (1 + TOL)


@pytest.mark.parametrize(
    "name", ["passive", "random", "sinusoid", "prbs", "pulsed", "designed", "adaptive"]
)
@pytest.mark.parametrize("e", [0.0025, 0.006, 0.04])
def test_every_built_in_policy_within_budget_over_seeds(name: str, e: float) -> None:
    # only random's energy varies with the seed (420 seeds above); the others' bits do not
    for s in range(0, 420, 30):
        assert _energy(make_policy(name, energy=e), s) <= e * (1 + TOL), (name, s)


def test_run_episodes_caps_an_overspending_policy_and_reports_its_energy() -> None:
    kw = {"horizon": 120}
    r = run_episodes(kw, SinusoidPolicy(1.0, 40.0), [0, 1], energy_budget=0.01)
    np.testing.assert_allclose(r.energy, 0.01, rtol=1e-9)
    free = run_episodes(kw, SinusoidPolicy(1.0, 40.0), [0])
    assert free.energy[0] > 0.2
    assert run_episodes(kw, PassivePolicy(), [0], energy_budget=0.01).energy[0] == 0.0


class _Bad(PassivePolicy):
    def __init__(self, value: object) -> None:
        self.value = value

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        if self.value == "raise":
            raise RuntimeError("boom")
        return self.value  # type: ignore[return-value]


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ([0.0, np.nan], "two finite numbers"),
        (0.1, "two finite numbers"),
        ([0.1, 0.2, 0.3], "two finite numbers"),
        ("text", "two finite numbers"),
        ("raise", "raised RuntimeError in act at step 0 .* seed 5: boom"),
    ],
)
def test_run_episodes_names_a_broken_policy(value: object, match: str) -> None:
    with pytest.raises(PolicyError, match=match):
        run_episodes({"horizon": 5}, _Bad(value), [5], name="mine")


def test_stratified_seeds_is_training_seeds_and_matches_the_env() -> None:
    from nhms_env import FaultSampler, NHMSActiveDiagnosisEnv

    assert training_seeds is stratified_seeds
    s = FaultSampler(onset=(0.0, 0.5))
    by_sampler = stratified_seeds(s, 3, 100)
    by_env = stratified_seeds(lambda: NHMSActiveDiagnosisEnv(fault_sampler=s), 3, 100)
    assert by_sampler == by_env and len(by_sampler) == 21 and by_sampler == sorted(by_sampler)
    with pytest.raises(ValueError, match="per_hypothesis"):
        stratified_seeds(s, 0)
