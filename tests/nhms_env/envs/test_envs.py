"""NHMS-v0, its native vector env and NHMSActiveDiagnosis-v0 against Gymnasium's API."""

from __future__ import annotations

import warnings
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import nhms_env
from nhms_env import FaultSampler, LeakageFault, PIDConfig, SensorFault
from nhms_env.envs import HYPOTHESES, NHMSEnv, register_envs


def _check_clean(env: gym.Env) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"fault_sampler": FaultSampler()}, {"pid": True, "render_mode": "rgb_array"}],
)
def test_check_env_nhms(kwargs: dict) -> None:
    _check_clean(gym.make("nhms_env/NHMS-v0", **kwargs))


def test_check_env_active() -> None:
    _check_clean(gym.make("nhms_env/NHMSActiveDiagnosis-v0", horizon=50))


def test_registration_idempotent() -> None:
    register_envs()
    register_envs()
    env = cast(NHMSEnv, gym.make("nhms_env/NHMS-v0").unwrapped)
    assert env.horizon == 2000  # the env truncates itself
    assert "nhms_env/NHMSActiveDiagnosis-v0" in gym.registry


def _rollout(env: gym.Env, seed: int, actions: np.ndarray) -> tuple[list, list, list]:
    obs, info = env.reset(seed=seed)
    obs_l, rew_l, inf_l = [obs], [], [info]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        obs_l.append(obs)
        rew_l.append(r)
        inf_l.append(info)
        if term or trunc:
            break
    return obs_l, rew_l, inf_l


def _same_info(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(np.asarray(a[k]), np.asarray(b[k])) if k != "faults" else a[k] == b[k]
        for k in a
    )


@pytest.mark.parametrize("env_id", ["nhms_env/NHMS-v0", "nhms_env/NHMSActiveDiagnosis-v0"])
def test_determinism(env_id: str) -> None:
    acts = np.random.default_rng(3).uniform(-1.5, 1.5, (300, 2))
    kw = {"fault_sampler": FaultSampler()} if env_id.endswith("NHMS-v0") else {"horizon": 300}
    o1, r1, i1 = _rollout(gym.make(env_id, **kw), 7, acts)
    o2, r2, i2 = _rollout(gym.make(env_id, **kw), 7, acts)
    assert all(np.array_equal(a, b) for a, b in zip(o1, o2, strict=True))
    assert r1 == r2
    assert all(_same_info(a, b) for a, b in zip(i1, i2, strict=True))
    o3, _, _ = _rollout(gym.make(env_id, **kw), 8, acts)
    assert not all(np.array_equal(a, b) for a, b in zip(o1, o3, strict=True))


@pytest.mark.parametrize(("pid", "threads"), [(None, None), (True, None), (True, 1)])
def test_vector_matches_single(pid: bool | None, threads: int | None) -> None:
    """Parallel (threads None) and serial (1) drivers both reproduce the single env."""
    n, steps, horizon = 5, 500, 180
    kw: dict[str, Any] = {"fault_sampler": FaultSampler(onset=(0.0, 0.1)), "pid": pid}
    venv = gym.make_vec(
        "nhms_env/NHMS-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        max_episode_steps=horizon,
        num_threads=threads,
        **kw,
    )
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    acts = np.random.default_rng(0).uniform(-1.2, 1.2, (steps, n, 2))
    obs, infos = venv.reset(seed=100)
    assert obs.shape == (n, 4) and venv.observation_space.contains(obs)
    assert infos["_cL"].all() and infos["cL"].shape == (n,)
    VO, VR, VT, VC = [obs], [], [], []
    for a in acts:
        obs, r, te, tr, infos = venv.step(a)
        VO.append(obs)
        VR.append(r)
        VT.append(te)
        VC.append(tr)
    VO_, VR_ = np.array(VO), np.array(VR)
    assert np.array(VC).sum() > 0  # episodes did end and autoreset
    for i in range(n):
        env = gym.make("nhms_env/NHMS-v0", horizon=horizon, **kw)
        o, _ = env.reset(seed=100 + i)
        so, sr, pending = [o], [], False
        for a in acts[:, i]:
            if pending:  # NEXT_STEP autoreset: the action is ignored
                o, _ = env.reset()
                so.append(o)
                sr.append(0.0)
                pending = False
                continue
            o, r, te, tr, _ = env.step(a)
            so.append(o)
            sr.append(float(r))
            pending = te or tr
        np.testing.assert_array_equal(np.array(so), VO_[:, i])
        np.testing.assert_array_equal(np.array(sr), VR_[:, i])


def test_vector_step_commits_all_plants_or_none() -> None:
    venv = nhms_env.NHMSVectorEnv(4, faults=[SensorFault("pressure", 0.0, bias=1.0)])
    venv.reset(seed=0)
    acts = np.full((4, 2), 0.5)
    venv.step(acts)
    plant = venv._plant
    plant.stepper.state[2, 2] = 2e5  # a diverged load pressure in plant 2
    kept = ("obs", "u", "rewards", "pid", "_npos")
    before = [plant.stepper.state.copy(), plant.stepper.k.copy(), plant.stepper._h.copy()]
    before += [getattr(plant, name).copy() for name in kept]
    with pytest.raises(nhms_env.SimulationError, match="in run 2 at t = "):
        venv.step(np.full((4, 2), -0.5))
    after = [plant.stepper.state, plant.stepper.k, plant.stepper._h]
    after += [getattr(plant, name) for name in kept]
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(acts, 0.5)  # the caller's actions are never written


def test_vector_reset_mask_and_seed_list() -> None:
    venv = nhms_env.NHMSVectorEnv(3, fault_sampler=FaultSampler())
    o0, _ = venv.reset(seed=[1, 2, 3])
    o1, _ = venv.reset(seed=1)
    np.testing.assert_array_equal(o0, o1)
    venv.step(np.zeros((3, 2)))
    o2, _ = venv.reset(options={"reset_mask": np.array([True, False, False])})
    assert o2.shape == (3, 4)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([1, 0, 0])})


def test_actions_clipped_and_nan_rejected() -> None:
    env = NHMSEnv(valve=1e-4, valve_range=2e-5, supply=80.0, supply_range=5.0, reward="energy")
    env.reset(seed=0)
    obs, r, *_ = env.step(np.array([5.0, -7.0]))
    assert obs[2] == pytest.approx(1.2e-4) and obs[3] == pytest.approx(75.0)
    assert r == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


def test_info_ground_truth() -> None:
    env = NHMSEnv(faults=[LeakageFault(0.01, 0.1), SensorFault("pressure", 0.02, bias=1.0)])
    _, info = env.reset(seed=0)
    assert info["cL"] == pytest.approx(0.19) and info["labels"] == ()
    for _ in range(25):
        _, _, _, _, info = env.step(np.zeros(2))
    assert info["cL"] == pytest.approx(0.29)
    assert info["labels"] == ("leakage", "pressure_sensor")
    assert info["fault_active"].tolist() == [True, False, False, True, False, False]
    assert info["state"].shape == (4,) and info["t"] == pytest.approx(0.025)


def test_pid_holds_position() -> None:
    """Paper Fig. 10: with the PID on, a small leakage is compensated by the valve."""
    fault = [LeakageFault(0.2, 0.03)]
    env = NHMSEnv(pid=PIDConfig(), faults=fault, horizon=None)
    env.reset(seed=0)
    y_ref = env.config.setpoint
    for _ in range(3000):
        obs, _, _, _, info = env.step(np.zeros(2))
    open_loop = NHMSEnv(faults=fault, horizon=None)
    open_loop.reset(seed=0)
    for _ in range(3000):
        _, _, _, _, info_ol = open_loop.step(np.zeros(2))
    assert abs(info["state"][0] - y_ref) < 0.2 * abs(info_ol["state"][0] - y_ref)
    assert obs[2] > 1e-4  # the valve opened to compensate


@pytest.mark.filterwarnings("ignore:.*render_mode")
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"valve": 0.02}, "valve"),
        ({"valve": 1e-4, "valve_range": 2e-4}, "cross"),
        ({"supply": 5.0, "supply_range": 10.0}, "supply"),
        ({"dt": -1e-3}, "dt"),
        ({"dt": 1.0}, "dt"),
        ({"faults": [LeakageFault(0, 0.1)], "fault_sampler": FaultSampler()}, "not both"),
        ({"faults": [LeakageFault(0, -1.0)]}, "negative"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"pid": "yes"}, "pid"),
        ({"num_threads": 0}, "num_threads"),
        ({"params": nhms_env.NHMSParameters(k=0.0)}, "spring"),
        ({"noise": 0.1}, "noise"),
        ({"energy_weight": -1.0}, "energy_weight"),
    ],
)
def test_invalid_configuration(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("nhms_env/NHMS-v0", **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"horizon": 0}, "horizon"),
        ({"temperature": 0.0}, "temperature"),
        ({"confidence": 1.5}, "confidence"),
        ({"min_dwell": 0}, "min_dwell"),
        ({"correct_reward": -1.0}, "correct_reward"),
        ({"prior": {"gremlins": 1.0}}, "prior"),
    ],
)
def test_invalid_active_configuration(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("nhms_env/NHMSActiveDiagnosis-v0", **kwargs)


def test_invalid_vector_configuration() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        nhms_env.NHMSVectorEnv(0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        nhms_env.NHMSVectorEnv(2, max_episode_steps=0)


def test_fault_sampler() -> None:
    with pytest.raises(ValueError, match="kinds"):
        FaultSampler(kinds=("gremlins",))
    with pytest.raises(ValueError, match="probabilities"):
        FaultSampler(kinds=("leakage",), probabilities=(0.5,))
    with pytest.raises(ValueError, match="onset"):
        FaultSampler(onset=(1.0, 0.5))
    s = FaultSampler(onset=(0.1, 0.2))
    rng = np.random.default_rng(0)
    kinds = [s.sample(rng)[0] for _ in range(700)]
    # uniform over 7 kinds: each count ~ Binomial(700, 1/7), 99.9% interval ~ 100 +- 31
    counts = [kinds.count(k) for k in HYPOTHESES]
    assert all(69 <= c <= 131 for c in counts), counts
    _, fl = FaultSampler(kinds=("leakage",), onset=(0.1, 0.2)).sample(rng)
    assert 0.1 - 1e-12 <= fl[0].start <= 0.2 + 1e-12
    assert abs(fl[0].start / 1e-3 - round(fl[0].start / 1e-3)) < 1e-6


@pytest.mark.parametrize("env_id", ["nhms_env/NHMS-v0", "nhms_env/NHMSActiveDiagnosis-v0"])
def test_render_headless(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(env.action_space.sample())
    frame = np.asarray(env.render())
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0
