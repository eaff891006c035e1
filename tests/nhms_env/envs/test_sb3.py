"""Issue 12 item 5: the envs with Stable-Baselines3 and Gymnasium's tooling (optional extra
``nhms[rl]``; skipped with a reason when stable-baselines3 is not installed)."""

from __future__ import annotations

import pickle
import tempfile
import warnings
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import nhms_env  # noqa: F401  (registers the envs)
from nhms_env import FaultSampler

sb3 = pytest.importorskip("stable_baselines3", reason="optional extra nhms[rl] not installed")

from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.logger import Logger  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from nhms_env.envs.sb3 import SB3VecEnv  # noqa: E402

IDS = ["nhms_env/NHMS-v0", "nhms_env/NHMSActiveDiagnosis-v0"]
SHORT: dict[str, dict[str, Any]] = {
    "nhms_env/NHMS-v0": {"horizon": 60},
    "nhms_env/NHMSActiveDiagnosis-v0": {"horizon": 60},
}


def _array(obs: object) -> np.ndarray:
    """The adapter's observations are one array (SB3 types them as array, dict or tuple)."""
    assert isinstance(obs, np.ndarray), type(obs)
    return obs


@pytest.mark.slow
@pytest.mark.parametrize("env_id", IDS)
def test_checkers_wrappers_pickling_and_seeding(env_id: str) -> None:
    kw = SHORT[env_id] | {"normalize_obs": True}
    env = gym.make(env_id, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    sb3_check_env(gym.make(env_id, **kw).unwrapped, warn=True)
    wrapped = gym.wrappers.ClipAction(
        gym.wrappers.RescaleAction(gym.make(env_id, **kw), np.float64(-2), np.float64(2))
    )
    wrapped.reset(seed=0)
    wrapped.step(wrapped.action_space.sample())
    clone = pickle.loads(pickle.dumps(gym.make(env_id, **kw)))
    a, _ = clone.reset(seed=5)
    b, _ = gym.make(env_id, **kw).reset(seed=5)
    np.testing.assert_array_equal(a, b)
    for venv in (
        DummyVecEnv([lambda: gym.make(env_id, **kw)] * 2),
        make_vec_env(env_id, n_envs=2, seed=3, env_kwargs=kw),
    ):
        venv.seed(3)
        o1 = venv.reset()
        venv.seed(3)
        o2 = venv.reset()
        np.testing.assert_array_equal(o1, o2)
        for _ in range(70):  # across an episode end (auto-reset inside the VecEnv)
            o, _r, _done, _infos = venv.step(np.zeros((2, 2)))
        assert _array(o).shape == (2, *cast(tuple[int, ...], env.observation_space.shape))


@pytest.mark.slow
def test_adapter_resets_in_the_same_step() -> None:
    from nhms_env.envs import NHMSActiveDiagnosisVectorEnv

    venv = SB3VecEnv(NHMSActiveDiagnosisVectorEnv(3, horizon=5))
    venv.seed(10)
    obs = _array(venv.reset())
    assert obs.shape == (3, 12) and obs.dtype == np.float32
    for _k in range(5):
        out, _, done, infos = venv.step(np.zeros((3, 2)))
    obs = _array(out)
    assert done.all() and all("terminal_observation" in i for i in infos)
    assert np.all(obs[:, -1] == 0.0)  # already the next episode's first observation
    assert all(infos[i]["terminal_observation"][-1] == 1.0 for i in range(3))
    out, _rew, done, _ = venv.step(np.zeros((3, 2)))
    obs = _array(out)
    assert not done.any() and np.allclose(obs[:, -1], 0.2)  # the action was not ignored
    assert len(venv.get_images()) == 3


#: The training env of the short PPO run the tests below share.
PPO_KW: dict[str, Any] = {"horizon": 64, "fault_sampler": FaultSampler(onset=(0.0, 0.03))}


@pytest.fixture(scope="module")
def ppo_in_own_tempdir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    """512 PPO timesteps on two envs, trained once for this module's tests, with the
    temporary directory pointed at an empty folder of its own."""
    from nhms_env.envs.sb3 import train_ppo

    tmp = tmp_path_factory.mktemp("tempdir")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tempfile, "tempdir", str(tmp))
        mp.delenv("SB3_LOGDIR", raising=False)
        model = train_ppo(PPO_KW, total_timesteps=512, num_envs=2)
    return model, tmp


@pytest.fixture(scope="module")
def ppo(ppo_in_own_tempdir: tuple[Any, Path]) -> Any:
    return ppo_in_own_tempdir[0]


@pytest.mark.slow
def test_training_leaves_no_folder_in_the_temporary_directory(
    ppo_in_own_tempdir: tuple[Any, Path],
) -> None:
    """SB3's default logger makes a ``tempdir/SB3-<time>`` folder at every ``learn()``; the
    user's temporary directory must not fill up with them."""
    assert list(ppo_in_own_tempdir[1].glob("SB3-*")) == []  # (torch may keep its cache there)


@pytest.mark.slow
def test_ppo_and_sac_train(ppo: Any) -> None:
    from stable_baselines3 import PPO, SAC

    from nhms_env.envs.sb3 import evaluate_sb3_policy

    kw = PPO_KW
    model = ppo
    assert isinstance(model, PPO)
    r = evaluate_sb3_policy(model, kw, [0, 1])
    assert r.truth.size == 2 and np.isfinite(r.returns).all()
    env = gym.make("nhms_env/NHMS-v0", horizon=50)
    sac = SAC("MlpPolicy", env, learning_starts=50, seed=0, verbose=0)
    sac.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-* folder in the tempdir
    sac.learn(120)


@pytest.fixture(scope="module")
def ppo_zip(ppo: Any, tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("sb3") / "ppo.zip"
    ppo.save(path)
    return str(path)


@pytest.mark.slow
def test_saved_model_through_the_registry_within_budget_and_seeded(ppo_zip: str) -> None:
    """Issue 18: ``sb3:PATH.zip`` is a policy spec; the SB3 policy ends every episode within
    its budget; ``deterministic=False`` draws are seeded per episode, whatever the batch."""
    from nhms_env.envs import make_policy, run_episodes
    from nhms_env.envs.sb3 import SB3Policy, evaluate_sb3_policy

    kw = {"horizon": 64, "fault_sampler": FaultSampler(onset=(0.0, 0.03)), "normalize_obs": True}
    e = 0.002
    pol = make_policy(f"sb3:{ppo_zip}", energy=e, horizon=64)  # the budget's horizon: the env's
    assert isinstance(pol, SB3Policy) and pol.deterministic and pol.normalize_obs
    seeds = list(range(6))
    r = run_episodes(kw, pol, seeds)
    assert (r.energy <= e * (1 + 1e-9)).all()
    free = evaluate_sb3_policy(pol.model, kw, seeds)
    assert free.energy.max() > e  # an untrained model spends far more than the budget
    stoch = evaluate_sb3_policy(pol.model, kw, seeds, deterministic=False)
    again = evaluate_sb3_policy(pol.model, kw, seeds[3:], deterministic=False)
    np.testing.assert_array_equal(stoch.energy[3:], again.energy)  # seeded per episode
    np.testing.assert_array_equal(stoch.belief[3:], again.belief)
    assert not np.array_equal(stoch.energy, free.energy)  # the draws are not the mode
    with pytest.raises(ValueError, match="deterministic"):
        SB3Policy(pol.model, deterministic=1)  # type: ignore[arg-type]
