"""The active-diagnosis isolator on clear cases of each fault."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from nhms_env.envs import (
    HYPOTHESES,
    FaultSampler,
    NHMSActiveDiagnosisEnv,
    PassivePolicy,
    PRBSPolicy,
    SinusoidPolicy,
    run_episode,
)

# Clear cases: the largest magnitude of each kind's range, present from the start.
_CLEAR = {
    "leakage": (0.08, 0.08),
    "friction": (4.0, 4.0),
    "position_sensor": (3e-3, 3e-3),
    "pressure_sensor": (1.5, 1.5),
    "valve_actuator": (0.7, 0.7),
    "supply_actuator": (-7.0, -7.0),
}


def _env(kind: str) -> NHMSActiveDiagnosisEnv:
    mags = {kind: _CLEAR[kind]} if kind in _CLEAR else {}
    return NHMSActiveDiagnosisEnv(fault_sampler=FaultSampler(kinds=(kind,), magnitudes=mags))


@pytest.mark.parametrize(
    "kind", ["no_fault", "friction", "position_sensor", "pressure_sensor", "supply_actuator"]
)
def test_isolates_under_perturbation(kind: str) -> None:
    info = run_episode(_env(kind), SinusoidPolicy(1.0, (3.0, 2.0)), seed=1)["info"]
    assert info["decision"] == kind
    assert info["belief"][HYPOTHESES.index(kind)] > 0.95
    if kind == "no_fault":
        assert not info["detected"] and info["isolated"] is None
    else:
        assert info["detected"]
    if kind in ("friction", "position_sensor", "pressure_sensor"):
        # first confident isolation is right too (for the supply bias it can be premature:
        # before the perturbation has moved p, the shift looks like the valve / leakage pair)
        assert info["isolated"] == kind


@pytest.mark.parametrize("kind", ["leakage", "valve_actuator"])
def test_leakage_and_valve_gain_form_one_class(kind: str) -> None:
    """A valve gain g and a leakage change cL (1/g - 1) have the same equilibrium for every
    input; only the pressure pole differs. The isolator separates the pair from every other
    hypothesis, not (reliably) within it: docs/envs.md."""
    info = run_episode(_env(kind), SinusoidPolicy(1.0, (3.0, 2.0)), seed=1)["info"]
    pair = (
        info["belief"][HYPOTHESES.index("leakage")]
        + info["belief"][HYPOTHESES.index("valve_actuator")]
    )
    assert pair > 0.95 and info["detected"]


def test_passive_cannot_see_friction_or_separate_supply() -> None:
    """At rest friction does not act and a supply bias shifts pL like a leakage or a valve
    gain (structural analysis): passively the friction case stays 'no fault', and the
    calibrated belief splits over the flow trio instead of naming one of them."""
    for seed in (1, 2, 3):
        fr = run_episode(_env("friction"), PassivePolicy(), seed=seed)["info"]
        b = fr["belief"]
        i_nf, i_fr = HYPOTHESES.index("no_fault"), HYPOTHESES.index("friction")
        # no evidence either way: the two beliefs tie, and the tie is named no_fault
        assert abs(b[i_nf] - b[i_fr]) <= 1e-6 * b.max() and b[i_fr] < 0.95
        assert fr["decision"] == "no_fault" and not fr["detected"]
    su = run_episode(_env("supply_actuator"), PassivePolicy(), seed=1)["info"]
    trio = [HYPOTHESES.index(h) for h in ("leakage", "valve_actuator", "supply_actuator")]
    assert su["detected"] and su["isolated"] is None
    assert su["belief"][trio].sum() > 0.95 and su["belief"][trio].max() < 0.8
    active = run_episode(_env("supply_actuator"), PRBSPolicy(1.0, 50), seed=1)["info"]
    assert active["decision"] == "supply_actuator" == active["isolated"]


# Sequential decision error target: the isolator names a hypothesis once its belief has
# stayed >= confidence = 1 - alpha for min_dwell samples; if the belief is calibrated, the
# probability that such an isolation is wrong is <= alpha.
_ALPHA = 0.05


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["passive", "sinusoid"])
def test_false_isolation_rate_within_target(policy: str) -> None:
    """Fault-free and clear-fault episodes (seeded): the number of wrong first isolations is
    compatible with a rate <= alpha (below the 99.9% binomial quantile at alpha)."""
    pol = PassivePolicy() if policy == "passive" else SinusoidPolicy(1.0, (3.0, 2.0))
    kinds = ["no_fault", *_CLEAR]
    n_rep = 3
    wrong = 0
    made = 0
    for kind in kinds:
        env = _env(kind)
        for s in range(n_rep):
            info = run_episode(env, pol, seed=100 + s)["info"]
            if info["isolated"] is not None:
                made += 1
                wrong += info["isolated"] != kind
            if kind == "no_fault":
                assert info["isolated"] is None
    n = len(kinds) * n_rep
    assert wrong <= binom.ppf(0.999, n, _ALPHA), (wrong, made, n)
    if policy == "sinusoid":
        # and the isolator does commit under perturbation (not calibrated by never deciding)
        assert made >= (len(kinds) - 1) * n_rep - 2


def test_belief_is_a_distribution_and_reward_telescopes() -> None:
    env = _env("pressure_sensor")
    obs, info = env.reset(seed=0)
    b0 = info["belief"][info["belief"] > 0]
    h0 = -(b0 * np.log(b0)).sum()
    total = 0.0
    energy = 0.0
    done = False
    k = 0
    pol = SinusoidPolicy(0.5, (5.0, 3.0))
    while not done:
        a = pol.act(obs, k)
        obs, r, done, _, info = env.step(a)
        total += r
        energy += 0.5 * float(a @ a)
        k += 1
        b = obs[4:11]
        assert np.all(b >= 0) and abs(b.sum() - 1) < 1e-12
    q = info["belief"][info["belief"] > 0]
    h1 = -(q * np.log(q)).sum()
    bonus = 10.0 * (info["decision"] == "pressure_sensor")
    expected = (h0 - h1) - env.config.energy_weight * energy + bonus
    assert total == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_ties_are_named_by_the_first_hypothesis() -> None:
    from nhms_env.envs.isolator import _most_probable

    assert _most_probable(np.array([0.4, 0.2, 0.4])) == 0
    assert _most_probable(np.array([0.4 * (1 - 1e-9), 0.2, 0.4])) == 0  # rounding: a tie
    assert _most_probable(np.array([0.399, 0.2, 0.401])) == 2  # evidence: not a tie
