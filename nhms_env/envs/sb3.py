"""Stable-Baselines3 adapter for the native vector envs (optional extra ``nhms[rl]``).

``SB3VecEnv(venv)`` wraps :class:`NHMSVectorEnv` or :class:`NHMSActiveDiagnosisVectorEnv`
as an SB3 ``VecEnv``: SB3 resets a finished sub-env within the same step and keeps the last
observation in ``infos[i]["terminal_observation"]``, where the native envs reset on the next
step (Gymnasium's NEXT_STEP); the adapter resets finished sub-envs at once through
``reset(options={"reset_mask": done})``. Importing this module needs stable-baselines3.

:func:`train_recipe` is the RL recipe that learns within the energy budget (docs/envs.md,
"Learning a policy"): PPO decides every 100 steps when to fire a pulse reserve and how
strong the PRBS carrier is (:class:`PulseScheduleVecEnv`), and the trained model runs as a
:class:`PulseSchedulePolicy`. :func:`train_ppo` (raw commands every step) is kept as the
baseline it improves on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from .._validate import positive_integer, real_number
from ._budget import EnergyBudget
from ._sb3_recipe import PulseSchedulePolicy, PulseScheduleVecEnv
from .policies import Policy

__all__ = [
    "PulseSchedulePolicy",
    "PulseScheduleVecEnv",
    "SB3Policy",
    "SB3VecEnv",
    "evaluate_sb3_policy",
    "train_ppo",
    "train_recipe",
]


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


def _without_log_folder(model: Any) -> Any:
    """Give ``model`` a logger that writes nothing, unless it logs to TensorBoard.

    Without a logger of its own, SB3 makes a fresh ``tempdir/SB3-<date-time>`` folder at every
    ``learn()``, even at ``verbose=0`` with nothing to write: one stray folder per training in
    the user's temporary directory. ``algorithm_kwargs={"tensorboard_log": ...}`` keeps SB3's
    own logger, which writes there.
    """
    if getattr(model, "tensorboard_log", None) is None:
        from stable_baselines3.common.logger import Logger

        model.set_logger(Logger(folder=None, output_formats=[]))
    return model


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
    _without_log_folder(model).learn(total_timesteps=total_timesteps)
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


def train_recipe(
    env_kwargs: Mapping[str, Any],
    *,
    energy: float,
    total_timesteps: int,
    seed: int = 0,
    num_envs: int = 32,
    interval: int = 100,
    algorithm: str = "ppo",
    correct_reward: float = 1.0,
    belief_weight: float = 0.5,
    pulse_share: float = 0.5,
    hold_bias: float = -1.0,
    residual_at: float | None = None,
    algorithm_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    callback: Any = None,
) -> PulseSchedulePolicy:
    """Train the RL recipe on the active env within the energy budget ``energy``.

    The learner decides every ``interval`` steps (``horizon / interval`` decisions per
    episode) when to fire the pulse reserve (``pulse_share`` of the budget, one strong pulse
    on both channels) and how strong the PRBS carrier is until the next decision
    (``2**a1`` times the level that spends the rest evenly); every episode ends within
    ``energy`` (the env's ``energy_budget`` rule; the env enforces it too). Scales, fixed:
    observations are the belief, log10 of the belief (floored at 1e-6) / 6, the elapsed
    fraction and the remaining fractions of budget and reserve (all in [-1, 1], no running
    normalisation); rewards are ``correct_reward`` (1) for a correct final decision plus
    ``belief_weight`` (0.5) times the increase of the belief in the true hypothesis per
    decision (telescoping: potential-based shaping, undiscounted, so the return is
    ``correct_reward 1[correct] + belief_weight (b_T(truth) - b_0(truth))``). Training
    episodes have seeds >= 2**30, drawn from a Generator seeded by ``seed``; the model is
    seeded by ``seed`` too, so the same seed gives the same model (single-threaded torch).

    Parameters
    ----------
    env_kwargs : mapping
        Arguments of the active env (the cell: sampler, mismatch, isolator); ``energy_budget``
        is set to ``energy``.
    energy : float
        Energy budget E > 0, mean 0.5 ||a||^2 per step over the horizon.
    total_timesteps : int
        Decisions to train on (``interval`` env steps each).
    seed : int
        Seed of the training episodes and of the model.
    num_envs : int
        Episodes stepped together (one native vector env).
    interval : int
        Env steps per decision; a divisor of the horizon.
    algorithm : {"ppo", "sac"}
        PPO (default: ``n_steps`` one episode, batch 128, 10 epochs, lr 1e-3, gamma 1,
        GAE 0.95, a 64x64 MLP, initial log-std -0.5) or SAC (gamma 1, 64x64).
    correct_reward, belief_weight : float
        The reward's scales (above).
    pulse_share : float
        Share of the budget in the pulse reserve, in [0, 1].
    hold_bias : float
        Added to the PPO policy's initial mean of ``a0`` (fire if > 0): -1 starts by
        holding the pulse (fired with probability ~5 % per decision), so that its timing is
        explored rather than fired at the first decision. Not used with ``residual_at``.
    residual_at : float, optional
        Residual policy learning: the learner's decision is a correction added to the
        pulsed policy's (one pulse at ``residual_at`` s, the carrier at its level), starting
        at zero correction and an initial log-std of -1.5. None: the plain recipe.
    algorithm_kwargs : mapping, optional
        Overrides of the algorithm's arguments.
    deterministic : bool
        The returned policy's mode (the model's mode action or seeded draws).
    callback : optional
        SB3 callback passed to ``learn``.

    Returns
    -------
    PulseSchedulePolicy
        The trained model (``.model``) as a :class:`Policy` for :func:`run_episodes` and
        ``nhms active`` (a saved ``.model`` keeps the schedule's settings:
        ``sb3:PATH.zip``).

    Raises
    ------
    ValueError
        For an argument out of range (energy, interval not dividing the horizon,
        ``residual_at`` outside the episode, an unknown algorithm).
    """
    e = real_number("energy", energy)
    if not e > 0:
        raise ValueError(f"energy must be > 0 (mean 0.5 ||a||^2 per step), got {energy!r}")
    positive_integer("total_timesteps", total_timesteps)
    positive_integer("num_envs", num_envs)
    positive_integer("interval", interval)
    if algorithm not in ("ppo", "sac"):
        raise ValueError(f"algorithm must be 'ppo' or 'sac', got {algorithm!r}")
    if not 0.0 <= real_number("pulse_share", pulse_share) <= 1.0:
        raise ValueError(f"pulse_share must be in [0, 1], got {pulse_share!r}")
    kw = dict(env_kwargs) | {"energy_budget": e}
    dt = float(kw.get("dt", 1e-3))
    horizon = int(kw.get("horizon", 1000))
    if horizon % interval:
        raise ValueError(f"interval must divide the horizon ({horizon} steps), got {interval}")
    prior = None
    if residual_at is not None:
        prior = round(real_number("residual_at", residual_at) / dt)
        if not 0 <= prior < horizon:
            raise ValueError(
                f"residual_at must be a time within the episode (s), got {residual_at!r}"
            )
    sched = {"energy": e, "interval": interval, "pulse_share": pulse_share, "prior_pulse": prior}
    venv = PulseScheduleVecEnv(
        num_envs, kw, sched, seed=seed, correct_reward=correct_reward, belief_weight=belief_weight
    )
    steps = venv.horizon // interval
    residual = prior is not None
    over = dict(algorithm_kwargs or {})
    common: dict[str, Any] = {"gamma": 1.0, "seed": seed, "device": "cpu", "verbose": 0}
    if algorithm == "ppo":
        from stable_baselines3 import PPO

        std0 = -1.5 if residual else -0.5
        opts = common | {
            "n_steps": steps,
            "batch_size": min(128, steps * num_envs),
            "gae_lambda": 0.95,
            "learning_rate": 1e-3,
            "n_epochs": 10,
            "policy_kwargs": {"net_arch": [64, 64], "log_std_init": std0},
        }
        model: Any = PPO("MlpPolicy", venv, **(opts | over))
    else:
        from stable_baselines3 import SAC

        opts = common | {
            "learning_starts": steps * num_envs,
            "train_freq": 1,
            "gradient_steps": 1,
            "policy_kwargs": {"net_arch": [64, 64]},
        }
        model = SAC("MlpPolicy", venv, **(opts | over))
    if algorithm == "ppo" and not residual:
        import torch

        with torch.no_grad():  # start by holding the pulse: its timing is then explored
            model.policy.action_net.bias[0] += hold_bias
    _without_log_folder(model).learn(total_timesteps=total_timesteps, callback=callback)
    model.nhms_recipe = {k: v for k, v in sched.items() if k != "energy"}  # saved with it
    return PulseSchedulePolicy(
        model, energy=e, horizon=horizon, deterministic=deterministic, **model.nhms_recipe
    )
