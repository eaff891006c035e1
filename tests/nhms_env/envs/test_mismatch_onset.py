"""Issue 12 items 1-2: plant-model mismatch per episode and an unknown fault onset."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

import nhms_env
from nhms_env import FaultSampler, PlantUncertainty
from nhms_env.envs import NHMSActiveDiagnosisEnv, NHMSEnv

FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}


@pytest.mark.parametrize("env_id", ["nhms_env/NHMS-v0", "nhms_env/NHMSActiveDiagnosis-v0"])
def test_plant_drawn_per_episode_and_seeded(env_id: str) -> None:
    kw: dict[str, Any] = {"plant_uncertainty": FULL} | (
        {"horizon": 5} if "Active" in env_id else {}
    )
    env = gym.make(env_id, **kw)
    _, a = env.reset(seed=3)
    _, b = env.reset(seed=3)
    _, c = env.reset(seed=4)
    assert a["plant"] == b["plant"] and a["plant"] != c["plant"]
    assert set(a["plant"]) == set(FULL)
    assert a["cL"] == pytest.approx(a["plant"]["cL"])  # the true plant is the drawn one
    _, d = env.reset()  # continuing the Generator: a new plant
    assert d["plant"] != c["plant"]


def test_fault_and_noise_pair_across_mismatch_settings() -> None:
    """The plant comes from a child Generator: the fault draw and the noise are the same with
    and without plant uncertainty (paired comparisons across mismatch cells)."""
    base = NHMSEnv(fault_sampler=FaultSampler(kinds=("pressure_sensor",)), reward="energy")
    off = NHMSEnv(
        fault_sampler=FaultSampler(kinds=("pressure_sensor",)),
        reward="energy",
        plant_uncertainty=PlantUncertainty(offset={"beta": 0.1}),
    )
    o1, i1 = base.reset(seed=11)
    o2, i2 = off.reset(seed=11)
    assert i1["faults"] == i2["faults"] and i2["plant"]["beta"] == pytest.approx(1.1 * 12665.0)
    # beta does not move the rest equilibrium: same state, same noise -> same measurement
    np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_drawn_log_factors_have_the_requested_spread() -> None:
    """log(c_L / nominal) over 400 seeded episodes: normal with sd sqrt(log(1 + 0.1^2)),
    checked by a chi-square interval on the variance (99.9 %) and a KS test."""
    env = NHMSEnv(plant_uncertainty={"cL": 0.1}, faults=())
    n = 400
    x = np.array([math.log(env.reset(seed=s)[1]["plant"]["cL"] / 0.19) for s in range(n)])
    s2 = math.log1p(0.01)
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], n - 1) / (n - 1)
    assert lo <= x.var(ddof=1) / s2 <= hi
    assert abs(x.mean() + 0.5 * s2) < 3.3 * math.sqrt(s2 / n)
    assert stats.kstest(x, "norm", args=(-0.5 * s2, math.sqrt(s2))).pvalue > 0.001


def test_onset_forms() -> None:
    rng = np.random.default_rng(0)
    assert FaultSampler(kinds=("leakage",), onset=0.25).sample(rng)[1][0].start == 0.25
    t = [FaultSampler(kinds=("leakage",), onset=(0.0, 0.5)).sample(rng)[1][0].start] * 1
    assert 0 <= t[0] <= 0.5
    dist = FaultSampler(kinds=("leakage",), onset=stats.expon(scale=0.1))
    starts = np.array([dist.sample(rng)[1][0].start for _ in range(300)])
    assert np.allclose(starts / 1e-3, np.round(starts / 1e-3))  # on the sample grid
    # mean of an exponential(0.1 s) rounded up to 1 ms: 0.1005 s, se 0.1 / sqrt(300)
    assert abs(starts.mean() - 0.1005) < 3.3 * 0.1 / math.sqrt(300)
    with pytest.raises(ValueError, match="onset"):
        FaultSampler(onset="soon")
    with pytest.raises(ValueError, match="onset"):
        FaultSampler(onset=-1.0)
    assert FaultSampler(onset=0.0).predates_probability() == 1.0
    assert FaultSampler(onset=0.1).predates_probability() == 0.0
    assert FaultSampler(onset=(0.0, 0.5)).predates_probability() == pytest.approx(1 / 501)


def test_plant_starts_fault_free_before_a_later_onset() -> None:
    fs = FaultSampler(kinds=("leakage",), magnitudes={"leakage": (0.08, 0.08)}, onset=0.05)
    env = NHMSEnv(fault_sampler=fs)
    _, info = env.reset(seed=0)
    free = NHMSEnv(faults=())
    _, ref = free.reset(seed=0)
    np.testing.assert_allclose(info["state"], ref["state"])  # fault-free equilibrium
    assert not info["fault_active"].any()
    for _ in range(450):
        _, _, _, _, info = env.step(np.zeros(2))
    # the leak drains the chamber: pL falls (slowly: the spring-loaded piston follows)
    assert info["fault_active"][0] and info["state"][2] < ref["state"][2] - 0.3


def test_isolator_defaults_follow_the_scenario() -> None:
    env = NHMSActiveDiagnosisEnv(horizon=3)
    assert env.isolator.batch.onset_prior == 1.0 and env.isolator.batch.D == 0
    env = NHMSActiveDiagnosisEnv(
        horizon=3, plant_uncertainty=FULL, fault_sampler=FaultSampler(onset=(0.1, 0.5))
    )
    b = env.isolator.batch
    assert b.onset_prior == 0.0 and b.bank.names == ("cL", "flow_gain", "beta")
    np.testing.assert_allclose(b.bank.prior_sd, np.sqrt(np.log1p(np.array([0.1, 0.05, 0.1]) ** 2)))
    with pytest.raises(ValueError, match="nuisance"):
        NHMSActiveDiagnosisEnv(isolator_nuisance={"Vt": 0.1})
    with pytest.raises(ValueError, match="onset_prior"):
        NHMSActiveDiagnosisEnv(onset_prior=1.5)


def test_vector_sub_env_matches_single_env_with_mismatch() -> None:
    kw: dict[str, Any] = {
        "plant_uncertainty": FULL,
        "fault_sampler": FaultSampler(onset=(0.0, 0.05)),
    }
    venv = nhms_env.NHMSVectorEnv(3, num_threads=1, max_episode_steps=None, **kw)
    acts = np.random.default_rng(1).uniform(-1, 1, (80, 3, 2))
    o, info = venv.reset(seed=20)
    V = [o]
    for a in acts:
        V.append(venv.step(a)[0])
    for i in range(3):
        env = NHMSEnv(**kw)
        o, inf1 = env.reset(seed=20 + i)
        assert inf1["plant"] == info["plant"][i]
        S = [o] + [env.step(a)[0] for a in acts[:, i]]
        np.testing.assert_array_equal(np.array(S), np.array(V)[:, i])
