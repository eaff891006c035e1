"""The RL recipe's SB3 pieces: the decision-level VecEnv and the trained model as a Policy.

:class:`PulseScheduleVecEnv` steps the native active vector env ``interval`` steps per SB3
step through a :class:`~._pulse_schedule.PulseSchedule`; its reward is the belief-shaped
score below. :class:`PulseSchedulePolicy` replays a trained model through the same schedule,
one episode at a time, so that it runs under :func:`~.evaluation.run_episodes` (paired with
any other policy on the same seeds) and ``nhms active``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from ._pulse_schedule import FEATURES, PulseSchedule
from .policies import Policy

#: Training episode seeds are drawn from [TRAIN_SEED_BASE, 2 TRAIN_SEED_BASE): disjoint from
#: evaluation seeds below TRAIN_SEED_BASE (stratified_seeds starting anywhere below 1e9).
TRAIN_SEED_BASE = 2**30


def schedule_spaces() -> tuple[spaces.Box, spaces.Box]:
    """The learner's observation and action spaces."""
    obs = spaces.Box(-1.0, 1.0, shape=(FEATURES,), dtype=np.float32)
    return obs, spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class PulseScheduleVecEnv(VecEnv):
    """``num_envs`` episodes of the active env, one SB3 step per ``interval`` env steps.

    Reward of a decision: ``belief_weight`` times the increase of the belief in the true
    hypothesis over its ``interval`` steps (known in training only), plus ``correct_reward``
    on the last decision if the env's final decision is right. The belief terms telescope
    (potential-based shaping, undiscounted): an episode's return is
    ``correct_reward 1[correct] + belief_weight (b_T(truth) - b_0(truth))``, b_0 fixed by
    the episode. (Not the log belief: measured, a smaller perturbation often gives a better
    log score at a worse accuracy, and a learner shaped by it learned to spend less.)
    Episodes all start together; their seeds come from a Generator seeded by ``seed``.
    """

    def __init__(
        self,
        num_envs: int,
        env_kwargs: Mapping[str, Any],
        schedule: Mapping[str, Any],
        *,
        seed: int,
        correct_reward: float = 1.0,
        belief_weight: float = 0.5,
    ) -> None:
        from .active_vector import NHMSActiveDiagnosisVectorEnv

        self.venv = NHMSActiveDiagnosisVectorEnv(num_envs, **dict(env_kwargs))
        self.horizon = self.venv.settings.horizon
        self.sched = PulseSchedule(num_envs, horizon=self.horizon, **dict(schedule))
        self.correct_reward, self.belief_weight = float(correct_reward), float(belief_weight)
        self._seeds_rng = np.random.default_rng([int(seed), 0x52454349])
        obs_space, act_space = schedule_spaces()
        self.render_mode = None
        super().__init__(num_envs, obs_space, act_space)
        self._actions: np.ndarray | None = None
        self._raw = np.zeros((num_envs, self.venv.settings.obs_size))
        self._k = 0
        self._truth = np.zeros(num_envs, np.int64)

    def _new_episodes(self) -> np.ndarray:
        n = self.num_envs
        draws = np.asarray(self._seeds_rng.integers(TRAIN_SEED_BASE, size=n), dtype=np.int64)
        seeds = [TRAIN_SEED_BASE + int(s) for s in draws]
        self._raw, info = self.venv.reset(seed=seeds)
        self._truth = np.asarray(info["true_hypothesis"], dtype=np.int64)
        rngs = [np.random.default_rng([s, 0x5053]) for s in seeds]
        self.sched.reset(np.arange(n), rngs)
        self._k = 0
        return self.sched.features(self._raw, 0)

    def _truth_belief(self) -> np.ndarray:
        return np.asarray(self._raw[np.arange(self.num_envs), 4 + self._truth], dtype=np.float64)

    def reset(self) -> np.ndarray:
        return self._new_episodes()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        assert self._actions is not None, "step_async() first"
        before = self._truth_belief()
        self.sched.decide(self._actions, self._k)
        info: dict[str, Any] = {}
        for _ in range(self.sched.interval):
            a = self.sched.actions(self._k)
            self._raw, _, _, _, info = self.venv.step(a)
            self._k += 1
        rew = self.belief_weight * (self._truth_belief() - before)
        n = self.num_envs
        done = np.full(n, self._k >= self.horizon)
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        obs = self.sched.features(self._raw, self._k)
        if done[0]:
            correct = np.asarray(info["decision"]) == self._truth
            rew = rew + self.correct_reward * correct
            for i in range(n):
                infos[i] = {
                    "terminal_observation": obs[i],
                    "TimeLimit.truncated": False,
                    "correct": bool(correct[i]),
                    "true_hypothesis": int(self._truth[i]),
                    "energy": float(info["energy"][i]),
                }
            obs = self._new_episodes()
        return obs, rew.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kw: Any) -> list:
        return [getattr(self, method_name)(*args, **kw)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


class PulseSchedulePolicy(Policy):
    """A model trained by :func:`~nhms_env.envs.sb3.train_recipe`, as a :class:`Policy`.

    Every ``interval`` steps the model's decision (its mode action, ``deterministic=True``,
    or a draw seeded per episode) sets the next steps' actions through the recipe's
    :class:`~._pulse_schedule.PulseSchedule`; every episode ends within ``energy``.
    The observation it reads is the env's (entries 4-10, the belief), raw or normalised.
    """

    def __init__(
        self,
        model: Any,
        *,
        energy: float,
        horizon: int = 1000,
        interval: int = 100,
        pulse_share: float = 0.5,
        pulse_width: int = 5,
        period: int = 50,
        prior_pulse: int | None = None,
        deterministic: bool = True,
    ) -> None:
        self.model, self.deterministic = model, deterministic
        self.config: dict[str, Any] = {
            "energy": float(energy),
            "interval": interval,
            "pulse_share": pulse_share,
            "pulse_width": pulse_width,
            "period": period,
            "prior_pulse": prior_pulse,
        }
        self.horizon = horizon
        self._sched = PulseSchedule(1, horizon=horizon, **self.config)
        self._draws = np.random.default_rng(0)

    def __deepcopy__(self, memo: dict) -> PulseSchedulePolicy:
        c = self.config
        return PulseSchedulePolicy(
            self.model, horizon=self.horizon, deterministic=self.deterministic, **c
        )

    def reset(self, seed: int | None = None) -> None:
        s = 0 if seed is None else int(seed)
        self._sched.reset(np.arange(1), [np.random.default_rng([s, 0x5053])])
        self._draws = np.random.default_rng([s, 0x534233])

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        if k % self._sched.interval == 0:
            if not self.deterministic:
                import torch

                torch.manual_seed(int(self._draws.integers(2**62)))
            x = self._sched.features(np.asarray(obs)[None, :], k)
            d, _ = self.model.predict(x, deterministic=self.deterministic)
            self._sched.decide(np.asarray(d, dtype=np.float64).reshape(1, 2), k)
        return self._sched.actions(k)[0]
