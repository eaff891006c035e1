"""Issue 12 item 4: the pulsed PRBS perturbation (energy concentrated in time)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from nhms_env import FaultSampler
from nhms_env.envs import PRBSPolicy, PulsedPRBSPolicy, pulsed_at, run_episodes

FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}
NUISANCE = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1}


def _actions(policy: PulsedPRBSPolicy, seed: int, steps: int = 1000) -> np.ndarray:
    policy.reset(seed)
    return np.array([policy.act(np.zeros(12), k) for k in range(steps)])


@pytest.mark.parametrize("energy", [0.001, 0.0025, 0.004, 0.01, 0.04, 0.2])
def test_mean_energy_is_the_budget(energy: float) -> None:
    pol = pulsed_at(energy)
    a = _actions(pol, 7)
    assert np.abs(a).max() <= 1.0 + 1e-12
    assert 0.5 * (a * a).sum(axis=1).mean() == pytest.approx(energy, rel=1e-12)


def test_pulse_placed_after_the_latest_onset_and_carrier_elsewhere() -> None:
    pol = PulsedPRBSPolicy(0.0025, pulses=2, pulse_start=0.6, pulse_end=0.8)
    a = _actions(pol, 3)
    strong = np.flatnonzero(np.abs(a[:, 0]) > 2 * pol.carrier_amplitude)
    assert strong.tolist() == [*range(600, 605), *range(800, 805)]
    assert np.all(a[600:605] > 0) and np.all(a[800:805] < 0)  # alternating sign
    np.testing.assert_allclose(np.abs(a[600]), pol.pulse_amplitude)
    rest = np.delete(a, strong, axis=0)
    np.testing.assert_allclose(np.abs(rest), pol.carrier_amplitude)
    # the bits count carrier steps only: a 50-step bit spans the pulse untouched
    bits = np.sign(rest[:, 0])
    changes = np.flatnonzero(np.diff(bits)) + 1
    assert np.all(changes % 50 == 0)


def test_seeded_and_reset_reproduces() -> None:
    pol = pulsed_at(0.004, seed=1)
    np.testing.assert_array_equal(_actions(pol, 11), _actions(pol, 11))
    assert not np.array_equal(_actions(pol, 11), _actions(pol, 12))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"energy": 0.0}, "energy"),
        ({"energy": float("nan")}, "energy"),
        ({"energy": 0.01, "pulse_share": 1.5}, "pulse_share"),
        ({"energy": 0.01, "split": -0.1}, "split"),
        ({"energy": 0.01, "pulses": 0}, "pulses"),
        ({"energy": 0.01, "pulse_width": 2.5}, "pulse_width"),
        ({"energy": 0.01, "pulse_start": 0.7, "pulse_end": 0.6}, "pulse_start"),
        ({"energy": 0.01, "pulse_start": 0.999, "pulse_end": 0.999}, "horizon"),
        ({"energy": 0.01, "pulses": 3, "pulse_start": 0.6, "pulse_end": 0.602}, "overlap"),
        ({"energy": 0.1}, "amplitude"),
    ],
)
def test_bad_arguments_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PulsedPRBSPolicy(**kwargs)


def test_pulsed_at_widens_the_pulse_to_stay_within_amplitude_one() -> None:
    assert pulsed_at(0.0025).pulse_width == 5
    wide = pulsed_at(0.04)
    assert wide.pulse_width == 20 and wide.pulse_amplitude.max() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="min_width"):
        pulsed_at(0.01, min_width=0)
    with pytest.raises(ValueError, match="energy"):
        pulsed_at(-1.0)


@pytest.mark.slow
def test_pulse_reveals_friction_at_low_energy() -> None:
    """At E = 0.0025 under full mismatch and a random onset, PRBS leaves friction in the
    pre-sliding regime (about half of the friction episodes decided no_fault in the
    benchmark); the pulsed policy isolates it. With 12 seeded friction episodes the bound
    of 9 correct fails with probability < 0.03 for a policy right 90 % of the time, and
    passes with probability < 0.08 for one right 50 % of the time (PRBS measured 0.5-0.7)."""
    assert binom.sf(8, 12, 0.9) > 0.97 and binom.sf(8, 12, 0.5) < 0.08
    kw = {
        "fault_sampler": FaultSampler(kinds=("friction",), onset=(0.0, 0.5)),
        "plant_uncertainty": FULL,
        "isolator_nuisance": NUISANCE,
    }
    seeds = list(range(4000, 4012))
    pulsed = run_episodes(kw, pulsed_at(0.0025), seeds)
    prbs = run_episodes(kw, PRBSPolicy(0.05, 50), seeds)
    assert pulsed.energy.mean() == pytest.approx(0.0025, rel=1e-9)
    assert prbs.energy.mean() == pytest.approx(0.0025, rel=1e-9)
    assert int(pulsed.correct.sum()) >= 9
    assert int(pulsed.correct.sum()) > int(prbs.correct.sum())
