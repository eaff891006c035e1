"""Issue 18 item 4: the isolator re-centres an undetected episode after the probing pulse.

Before, an undetected episode's nuisance linearisation was moved to the no-fault estimate at
samples 100, 200 and 400 only. A probing pulse at 0.6 s drives a mismatched healthy plant
into breakaway, far from that near-rest linearisation, and the no-fault model's
linearisation error was read as friction: on the training seeds 3 000 000 of the headline
cell (full mismatch, onset U(0, 0.5) s, E = 0.006, pulsed policy) 13 of 150 healthy plants,
3 with the late re-centres at 700, 800 and 900 (and no friction plant lost: 150 / 150).
These tests run the same healthy plants with and without the late re-centres (the old
schedule patched in), paired.
On the test's own seeds (4 000 000, chosen after the change, measured once): 11 of 90
healthy plants read as friction without the late re-centres, 2 with them (9 / 0 discordant),
and 60 / 60 friction plants found.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy import stats

from nhms_env import FaultSampler, PlantUncertainty
from nhms_env.envs import (
    HYPOTHESES,
    _fused,
    batch_isolator,
    pulsed_at,
    run_episodes,
    stratified_seeds,
)

FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}
NUISANCE = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1}
E = 0.006
OLD = np.array([100, 200, 400], dtype=np.int64)


def _kwargs() -> dict[str, Any]:
    return {
        "fault_sampler": FaultSampler(onset=(0.0, 0.5)),
        "plant_uncertainty": PlantUncertainty(std=FULL),
        "isolator_nuisance": NUISANCE,
        "energy_budget": E,
    }


def _seeds(kind: str, n: int, start: int) -> list[int]:
    """The first n seeds from ``start`` whose scenario is ``kind`` (stratified seeds)."""
    from nhms_env.envs.policies import _hypothesis

    sampler = FaultSampler(onset=(0.0, 0.5))
    seeds = stratified_seeds(sampler, n, start)
    return [s for s in seeds if _hypothesis(sampler, None, s, 1e-3) == kind]


def _decisions(seeds: list[int], monkeypatch: pytest.MonkeyPatch, old: bool) -> np.ndarray:
    with monkeypatch.context() as m:
        if old:
            m.setattr(batch_isolator, "_RECENTRE", OLD)
            m.setattr(_fused, "_RECENTRE", OLD)
        r = run_episodes(_kwargs(), pulsed_at(E), seeds)
    return np.asarray(r.decision)


def test_the_late_recentres_come_after_the_pulses() -> None:
    """The schedule keeps the early re-centres and adds three after the latest pulse the
    shipped designs fire (0.6 s pulsed, up to 0.85 s adaptive), before the episode ends."""
    at = batch_isolator.RECENTRE_AT
    assert at[:3] == (100, 200, 400)
    assert list(at) == sorted(at) and at[-1] < 1000
    assert min(a for a in at if a > 400) > 605 and max(at) > 855
    np.testing.assert_array_equal(batch_isolator._RECENTRE, at)
    np.testing.assert_array_equal(_fused._RECENTRE, at)


@pytest.mark.slow
def test_fewer_healthy_plants_read_as_friction(monkeypatch: pytest.MonkeyPatch) -> None:
    """90 healthy plants of the headline cell (seeds from 4 000 000, not used to choose the
    change), pulsed policy, with and without the late re-centres on the same seeds.

    The late re-centres may only remove friction misreads: on the discordant pairs (friction
    only without them / only with them) the exact one-sided sign test must reject "no
    change" at 5 %, and the count with them must stay within the 99.9 % binomial quantile
    of the rate measured on the training seeds (3 / 150, taken as 3 %)."""
    seeds = _seeds("no_fault", 90, 4_000_000)
    assert len(seeds) == 90
    fr = HYPOTHESES.index("friction")
    before = _decisions(seeds, monkeypatch, old=True) == fr
    after = _decisions(seeds, monkeypatch, old=False) == fr
    only_before = int((before & ~after).sum())
    only_after = int((after & ~before).sum())
    p = stats.binomtest(only_before, only_before + only_after, 0.5, "greater").pvalue
    assert p < 0.05, (before.sum(), after.sum(), only_before, only_after)
    assert after.sum() <= stats.binom.ppf(0.999, 90, 0.03), after.sum()


@pytest.mark.slow
def test_friction_is_still_found(monkeypatch: pytest.MonkeyPatch) -> None:
    """60 friction plants (seeds from 4 000 000): the late re-centres lose at most what the
    99.9 % binomial quantile allows at a 2 % miss rate (measured 0 of 150 either way)."""
    seeds = _seeds("friction", 60, 4_000_000)
    fr = HYPOTHESES.index("friction")
    found = _decisions(seeds, monkeypatch, old=False) == fr
    assert (~found).sum() <= stats.binom.ppf(0.999, 60, 0.02), (~found).sum()
