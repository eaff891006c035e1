"""Stable-Baselines3 adapter for the native vector envs (optional extra ``nhms[rl]``).

``SB3VecEnv(venv)`` wraps :class:`NHMSVectorEnv` or :class:`NHMSActiveDiagnosisVectorEnv`
as an SB3 ``VecEnv``: SB3 resets a finished sub-env within the same step and keeps the last
observation in ``infos[i]["terminal_observation"]``, where the native envs reset on the next
step (Gymnasium's NEXT_STEP); the adapter resets finished sub-envs at once through
``reset(options={"reset_mask": done})``. Importing this module needs stable-baselines3.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from .._validate import positive_integer, real_number
from ._budget import EnergyBudget
from .policies import Policy

__all__ = ["SB3Policy", "SB3VecEnv", "evaluate_sb3_policy", "train_ppo"]


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a native Gymnasium vector env of this package."""

    def __init__(self, venv: Any) -> None:
        self.venv = venv
        self.render_mode = getattr(venv, "render_mode", None)
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, _ = self.venv.reset(seed=seeds)
        self._reset_seeds()
        return np.asarray(obs, dtype=np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        assert self._actions is not None, "step_async() first"
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        done = np.asarray(term) | np.asarray(trunc)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = np.asarray(obs[i], dtype=np.float32)
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            obs, _ = self.venv.reset(options={"reset_mask": done})
        for key in ("decision", "true_hypothesis"):
            if key in info:
                for j in range(self.num_envs):
                    infos[j][key] = int(info[key][j])
        return np.asarray(obs, dtype=np.float32), np.asarray(rew, dtype=np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kw: Any) -> list:
        return [getattr(self.venv, method_name)(*args, **kw)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


class SB3Policy(Policy):
    """A trained SB3 model as a :class:`Policy`.

    Parameters
    ----------
    model : stable_baselines3 model
        Trained on normalised observations (``normalize_obs=True``, as :func:`train_ppo`);
        ``normalize_obs`` (True) tells a runner to build the env that way.
    deterministic : bool
        The model's mode action (True) or a draw from its action distribution (False). The
        draws are seeded per episode (``reset(seed)``; torch's generator is set from the
        episode's own numpy Generator before each call), so they do not depend on how
        episodes are batched.
    energy : float, optional
        Energy budget, mean 0.5 ||a||^2 per step over ``horizon`` steps: an action that
        would overspend is scaled down to what is left, then zero (the env's
        ``energy_budget`` rule). None: the model's own actions, uncapped.
    horizon : int
        Steps of an episode (the env's ``horizon``).
    """

    normalize_obs = True

    def __init__(
        self,
        model: Any,
        *,
        deterministic: bool = True,
        energy: float | None = None,
        horizon: int = 1000,
    ) -> None:
        if not isinstance(deterministic, bool):
            raise ValueError(f"deterministic must be True or False, got {deterministic!r}")
        self.model = model
        self.deterministic = deterministic
        e = None if energy is None else real_number("energy", energy)
        if e is not None and e < 0:
            raise ValueError(f"energy must be >= 0 (mean 0.5 ||a||^2), got {energy!r}")
        self._budget = None if e is None else EnergyBudget(e, positive_integer("horizon", horizon))
        self._rng = np.random.default_rng(0)

    def __deepcopy__(self, memo: dict) -> SB3Policy:
        # episodes share the (read-only) model; the budget and the draws are per episode
        budget = None if self._budget is None else self._budget.energy
        horizon = 1000 if self._budget is None else self._budget.horizon
        return SB3Policy(
            self.model, deterministic=self.deterministic, energy=budget, horizon=horizon
        )

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(None if seed is None else [int(seed), 0x534233])
        if self._budget is not None:
            self._budget.reset()

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        if not self.deterministic:
            import torch

            torch.manual_seed(int(self._rng.integers(2**62)))
        x = np.asarray(obs, dtype=np.float32)
        a, _ = self.model.predict(x, deterministic=self.deterministic)
        a = np.clip(np.asarray(a, dtype=np.float64).reshape(-1), -1.0, 1.0)
        return a if self._budget is None else self._budget.take(a, k)


def train_ppo(
    env_kwargs: Mapping[str, Any],
    *,
    total_timesteps: int,
    seed: int = 0,
    num_envs: int = 8,
    shaping_gamma: float = 0.99,
) -> Any:
    """PPO on the native active vector env (normalised observations, the potential-based
    shaping for the learner's discount); returns the trained model."""
    from stable_baselines3 import PPO

    from .active_vector import NHMSActiveDiagnosisVectorEnv

    kw = dict(env_kwargs) | {"normalize_obs": True, "shaping_gamma": shaping_gamma}
    venv = SB3VecEnv(NHMSActiveDiagnosisVectorEnv(num_envs, **kw))
    venv.seed(10**7 + seed)
    model = PPO("MlpPolicy", venv, gamma=shaping_gamma, n_steps=256, seed=seed, verbose=0)
    model.learn(total_timesteps=total_timesteps)
    return model


def evaluate_sb3_policy(
    model: Any,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    *,
    deterministic: bool = True,
    energy: float | None = None,
) -> Any:
    """Run a model trained by :func:`train_ppo` on ``seeds`` (same observation scaling).

    ``deterministic`` chooses the mode action or a seeded draw (:class:`SB3Policy`);
    ``energy`` caps every episode at that budget. Returns an :class:`EpisodeBatch`.
    """
    from .evaluation import run_episodes

    kw = dict(env_kwargs) | {"normalize_obs": True}
    pol = SB3Policy(model, deterministic=deterministic, energy=energy)
    return run_episodes(kw, pol, seeds, name="sb3")
