"""Issue 18 part 6: the active env's papercuts (pickling, spec, checker, ids, episode limit)."""

from __future__ import annotations

import copy
import pickle
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import nhms_env
from nhms_env import FaultSampler, PlantUncertainty
from nhms_env.envs import NHMSActiveDiagnosisEnv, NHMSActiveDiagnosisVectorEnv

FULL = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}
PU = PlantUncertainty(std=FULL, offset={"beta": 0.05})


def _roll(env: gym.Env, seed: int, steps: int = 8) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        out.append(env.step(np.array([0.3 * np.sin(k), -0.2]))[0])
    return out


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda o: pickle.loads(pickle.dumps(o))])
def test_plant_uncertainty_pickles_and_deep_copies(clone: Callable[[Any], Any]) -> None:
    c = clone(PU)
    assert c == PU and dict(c.std) == FULL and dict(c.offset) == {"beta": 0.05}
    with pytest.raises(TypeError):
        c.std["cL"] = 1.0  # still read-only
    draw = PU.draw(np.random.default_rng(0), nhms_env.NHMSParameters(), 0.1, 1e-5)
    d = clone(draw)
    assert d == draw and dict(d.factors) == dict(draw.factors)


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda o: pickle.loads(pickle.dumps(o))])
def test_env_with_mismatch_pickles_and_deep_copies(clone: Callable[[Any], Any]) -> None:
    env = NHMSActiveDiagnosisEnv(plant_uncertainty=FULL, horizon=20)
    env.reset(seed=1)
    twin = clone(env)
    # the copy is an independent env with the same configuration: same episodes
    for a, b in zip(_roll(env, 4), _roll(twin, 4), strict=True):
        np.testing.assert_array_equal(a, b)
    venv = NHMSActiveDiagnosisVectorEnv(num_envs=2, plant_uncertainty=PU, horizon=20)
    assert clone(venv).config.plant_uncertainty == PU


def test_make_with_plant_uncertainty_keeps_the_spec_and_check_env_passes() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(
            "nhms_env/NHMSActiveDiagnosis-v0",
            plant_uncertainty=PU,
            fault_sampler=FaultSampler(onset=(0.0, 0.5)),
            horizon=50,
        )
        assert env.spec is not None and env.spec.kwargs["plant_uncertainty"] == PU
        check_env(env.unwrapped)
        check_env(gym.make("nhms_env/NHMSActiveDiagnosis-v0", plant_uncertainty=FULL).unwrapped)


@pytest.mark.parametrize("env_id", ["NHMSActiveDiagnosis-v0", "NHMS-v0"])
def test_id_without_namespace_makes_the_same_env(env_id: str) -> None:
    kw: dict[str, Any] = {"horizon": 10} if "Active" in env_id else {}
    a = gym.make(env_id, **kw)
    b = gym.make("nhms_env/" + env_id, **kw)
    assert type(a.unwrapped) is type(b.unwrapped)
    for x, y in zip(_roll(a, 2, 5), _roll(b, 2, 5), strict=True):
        np.testing.assert_array_equal(x, y)
    v = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **kw)
    assert type(v).__name__.endswith("VectorEnv")


def test_time_limit_below_horizon_is_refused_by_the_vector_env_and_documented() -> None:
    """The single env cannot see Gymnasium's TimeLimit (documented in its docstring); the
    native vector env gets the argument and refuses a limit below the horizon."""
    doc = NHMSActiveDiagnosisEnv.__doc__ or ""
    assert (
        "**Do not pass `gym.make(..., max_episode_steps=m)` with" in doc
        and "before its decision is scored" in doc
    )
    ok = gym.make("nhms_env/NHMSActiveDiagnosis-v0", horizon=10, max_episode_steps=10)
    ok.reset(seed=0)
    for _ in range(10):
        _, _, term, _, _ = ok.step(np.zeros(2))
    assert term  # the env's own terminal step, where the decision is scored
    with pytest.raises(ValueError, match="max_episode_steps"):
        gym.make_vec(
            "nhms_env/NHMSActiveDiagnosis-v0",
            num_envs=2,
            vectorization_mode="vector_entry_point",
            horizon=100,
            max_episode_steps=50,
        )
