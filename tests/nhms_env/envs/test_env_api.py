"""Issue 12 items 5-6: episode ends, reset options, normalised observations, NHMS-v0's task,
the active env's vector entry point and the potential-based shaping."""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest

import nhms_env
from nhms_env import FaultSampler
from nhms_env.envs import HYPOTHESES, NHMSActiveDiagnosisEnv, NHMSEnv, SinusoidPolicy
from nhms_env.envs._active_core import entropy

FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}


@pytest.mark.parametrize("env_id", ["nhms_env/NHMS-v0", "nhms_env/NHMSActiveDiagnosis-v0"])
def test_unknown_reset_options_are_refused(env_id: str) -> None:
    env = gym.make(env_id)
    with pytest.raises(ValueError, match="foo"):
        env.reset(options={"foo": 1})
    env.reset(options={})
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="foo"):
        venv.reset(options={"foo": 1})
    venv.reset(options={"reset_mask": np.array([True, False])})


def test_no_step_after_the_end() -> None:
    env = gym.make("nhms_env/NHMS-v0", horizon=5)
    env.reset(seed=0)
    out = [env.step(np.zeros(2)) for _ in range(5)]
    assert [o[3] for o in out] == [False] * 4 + [True] and not any(o[2] for o in out)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(2))
    act = gym.make("nhms_env/NHMSActiveDiagnosis-v0", horizon=4)
    act.reset(seed=0)
    out = [act.step(np.zeros(2)) for _ in range(4)]
    assert [o[2] for o in out] == [False] * 3 + [True] and not any(o[3] for o in out)
    with pytest.raises(RuntimeError, match="reset"):
        act.unwrapped.step(np.zeros(2))
    assert cast(NHMSEnv, gym.make("nhms_env/NHMS-v0").unwrapped).horizon == 2000


def test_nhms_defaults_pose_a_task() -> None:
    """Faults are drawn by default (6 of 7 hypotheses are faults: at least 40 of 70 seeds have
    one, the 99.99 % binomial bound is 45) and the reward is not the energy alone."""
    env = NHMSEnv()
    kinds = [env.reset(seed=s)[1]["scenario"] for s in range(70)]
    assert sum(k != "no_fault" for k in kinds) >= 45
    env = NHMSEnv(fault_sampler=FaultSampler(kinds=("leakage",)))
    env.reset(seed=1)
    rs = [env.step(np.zeros(2))[1] for _ in range(300)]
    assert rs[-1] < 0.0  # a leak moves the rest position: regulation error at zero action
    assert NHMSEnv(faults=()).reset(seed=0)[1]["scenario"] == "no_fault"
    with pytest.raises(ValueError, match="reward"):
        NHMSEnv(reward="fun")


@pytest.mark.parametrize("cls", [NHMSEnv, NHMSActiveDiagnosisEnv])
def test_normalised_observations(cls: type) -> None:
    env = cls(normalize_obs=True, plant_uncertainty=FULL)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    a = np.array([0.3, -0.6])
    for _ in range(20):
        obs, *_ = env.step(a)
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs[2:4], a, atol=1e-9)  # commands read as the actions
    assert np.all(np.abs(obs[:2]) < 5.0)  # y1, y2 of order one


def test_reset_observation_holds_the_first_posterior() -> None:
    fs = FaultSampler(kinds=("pressure_sensor",), magnitudes={"pressure_sensor": (1.5, 1.5)})
    env = NHMSActiveDiagnosisEnv(fault_sampler=fs, horizon=5)
    obs, info = env.reset(seed=0)
    prior = np.full(len(HYPOTHESES), 1 / len(HYPOTHESES))
    assert not np.allclose(obs[4:11], prior)  # sample 0 is already scored
    np.testing.assert_array_equal(obs[4:11], info["belief"])


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_potential_shaping_keeps_the_discounted_task_return(gamma: float) -> None:
    """With shaping_gamma = gamma, sum gamma^k r_k = (task return) - Phi(b_0), the task being
    -energy per step plus, at the end, correct_reward 1[correct] - info_weight H(b_T)."""
    fs = FaultSampler(kinds=("supply_actuator",))
    env = NHMSActiveDiagnosisEnv(fault_sampler=fs, horizon=120, shaping_gamma=gamma)
    obs, info = env.reset(seed=2)
    b0 = info["belief"]
    phi0 = -entropy(b0[None])[0] + 10.0 * b0.max()
    pol = SinusoidPolicy(0.8, (5.0, 4.0))
    shaped = task = 0.0
    for k in range(120):
        a = pol.act(obs, k)
        obs, r, term, _, info = env.step(a)
        shaped += gamma**k * r
        task += gamma**k * (-0.005 * 0.5 * float(a @ a))
    b = info["belief"]
    right = info["decision"] == info["true_hypothesis"]
    task += gamma**119 * (10.0 * right - entropy(b[None])[0])
    assert term and shaped == pytest.approx(task - phi0, rel=1e-9, abs=1e-9)


def test_active_vector_env_matches_single_env() -> None:
    kw: dict[str, Any] = {
        "plant_uncertainty": FULL,
        "fault_sampler": FaultSampler(onset=(0.0, 0.05)),
    }
    kw["horizon"] = 40
    venv = gym.make_vec(
        "nhms_env/NHMSActiveDiagnosis-v0", num_envs=3, vectorization_mode="vector_entry_point",
        **kw,
    )  # fmt: skip
    assert isinstance(venv.unwrapped, nhms_env.envs.NHMSActiveDiagnosisVectorEnv)
    acts = np.random.default_rng(0).uniform(-1, 1, (90, 3, 2))
    o, _ = venv.reset(seed=7)
    V, R = [o], []
    for a in acts:
        o, r, te, tr, _ = venv.step(a)
        V.append(o)
        R.append(r)
    for i in range(3):
        env = NHMSActiveDiagnosisEnv(**kw)
        o, _ = env.reset(seed=7 + i)
        S, SR, pending = [o], [], False
        for a in acts[:, i]:
            if pending:
                o, _ = env.reset()
                S.append(o)
                SR.append(0.0)
                pending = False
                continue
            o, r, te, tr, _ = env.step(a)
            S.append(o)
            SR.append(r)
            pending = te or tr
        np.testing.assert_array_equal(np.array(S), np.array(V)[:, i])
        np.testing.assert_array_equal(np.array(SR), np.array(R)[:, i])


@pytest.mark.parametrize(
    "cls", [nhms_env.NHMSVectorEnv, nhms_env.envs.NHMSActiveDiagnosisVectorEnv]
)
def test_vector_envs_render(cls: type) -> None:
    venv = cls(2, render_mode="rgb_array")
    venv.reset(seed=0)
    for _ in range(5):
        venv.step(np.zeros((2, 2)))
    frames = venv.render()
    assert len(frames) == 2 and all(f.dtype == np.uint8 and f.ndim == 3 for f in frames)
    assert cls(2).render() is None
