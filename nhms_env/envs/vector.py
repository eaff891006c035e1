"""Native batched vector env of ``nhms_env/NHMS-v0``.

Made by ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._validate import positive_integer, whole_number
from ..faults import Fault
from ..params import NHMSParameters
from ..simulator import SensorNoise
from ._core import PlantBatch
from ._defaults import VECTOR_DEFAULTS
from ._pid import PIDConfig
from ._render import History, render_frame
from .fault_sampler import FaultSampler
from .nhms import _UNSET, build_config, check_action, normalizer, plant_rewards, vector_reset_args

__all__ = ["NHMSVectorEnv"]


class NHMSVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` NHMS plants stepped at once by one compiled call per step.

    Same arguments and semantics as :class:`nhms_env.envs.NHMSEnv` (plus ``num_envs`` and
    ``max_episode_steps``); sub-env i reset with seed ``s`` behaves bit for bit like a single
    ``NHMSEnv`` reset with seed ``s + i`` under the same actions.

    Vector API (Gymnasium 1.x): batched spaces; ``reset(seed=s)`` seeds sub-env i with
    ``s + i`` (or a list of seeds); ``options={"reset_mask": mask}`` resets only some sub-envs;
    autoreset is ``AutoresetMode.NEXT_STEP`` (a sub-env that ended is reset by the next
    ``step``, whose action for it is ignored, reward 0, not terminated/truncated); infos are
    dicts of arrays with ``_key`` masks (all True: every key is present for every sub-env).
    Truncation after ``max_episode_steps`` (default 2000, the single env's ``horizon``).

    Parameters
    ----------
    num_envs : int
        Number of sub-envs.
    max_episode_steps : int or None
        Truncate each sub-env after this many steps (None: never).
    num_threads : int or None
        Threads of the compiled step. None (default): numba's thread count where numba runs
        on its TBB threading layer (2.2x one thread for 256 sub-envs on a 2-core machine, and
        still faster than one beside a competing OpenMP process), else 1 (on GNU OpenMP a
        parallel step waits for descheduled threads on a busy machine, resets other
        libraries' OpenMP thread count and breaks fork; see :mod:`nhms_env._threads`). An
        int is obeyed; 1 runs a serial kernel. ``benchmarks/env.py`` reports both.
    render_mode : None or "rgb_array"
        ``render()`` returns one frame per sub-env (a tuple, as ``SyncVectorEnv``).
    **others
        As :class:`nhms_env.envs.NHMSEnv`.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 25,
    }

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = VECTOR_DEFAULTS.horizon,
        params: NHMSParameters | None = VECTOR_DEFAULTS.params,
        dt: float = VECTOR_DEFAULTS.dt,
        valve: float = VECTOR_DEFAULTS.valve,
        supply: float = VECTOR_DEFAULTS.supply,
        valve_range: float = VECTOR_DEFAULTS.valve_range,
        supply_range: float = VECTOR_DEFAULTS.supply_range,
        faults: Sequence[Fault] | None = None,
        fault_sampler: FaultSampler | None = _UNSET,
        noise: SensorNoise | None = VECTOR_DEFAULTS.noise,
        pid: PIDConfig | bool | None = VECTOR_DEFAULTS.pid,
        energy_weight: float = VECTOR_DEFAULTS.energy_weight,
        reward: str = VECTOR_DEFAULTS.reward,
        regulation_weight: float = VECTOR_DEFAULTS.regulation_weight,
        plant_uncertainty: Any = VECTOR_DEFAULTS.plant_uncertainty,
        normalize_obs: bool = VECTOR_DEFAULTS.normalize_obs,
        num_threads: int | None = VECTOR_DEFAULTS.num_threads,
        render_mode: str | None = None,
    ) -> None:
        positive_integer("num_envs", num_envs)
        if max_episode_steps is not None:
            whole_number("max_episode_steps", max_episode_steps, "a positive integer or None")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config, self.reward_kind, self.regulation_weight = build_config(
            params=params, dt=dt, valve=valve, supply=supply, valve_range=valve_range,
            supply_range=supply_range, faults=faults, fault_sampler=fault_sampler, noise=noise,
            pid=pid, energy_weight=energy_weight, num_threads=num_threads,
            plant_uncertainty=plant_uncertainty, reward=reward,
            regulation_weight=regulation_weight, normalize_obs=normalize_obs,
        )  # fmt: skip
        self.render_mode = render_mode
        self._off, self._scale = normalizer(self.config, normalize_obs)
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.single_observation_space = spaces.Box(
            (self.config.obs_low - self._off) / self._scale,
            (self.config.obs_high - self._off) / self._scale,
            shape=(4,),
            dtype=np.float64,
        )
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._plant = PlantBatch(self.num_envs, self.config)
        n = self.num_envs
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._ready = False
        self._masks: dict[str, np.ndarray] | None = None
        self._hists = [History() for _ in range(n)] if render_mode is not None else None

    def _infos(self) -> dict[str, Any]:
        info = self._plant.info_arrays()
        if self._masks is None:
            # every key is present for every sub-env: one read-only all-True mask, shared
            mask = np.ones(self.num_envs, dtype=bool)
            mask.flags.writeable = False
            self._masks = {"_" + key: mask for key in info}
        info.update(self._masks)
        return info

    def _reset_one(self, i: int, seed: int | None) -> None:
        if seed is not None or self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(seed)
        rng = self._rngs[i]
        assert rng is not None
        self._plant.reset_plant(i, rng)
        self._steps[i] = 0
        self._autoreset[i] = False
        if self._hists is not None:
            self._hists[i].restart(self._plant.obs[i])

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds, rows = vector_reset_args(seed, options, self.num_envs)
        if seed is not None:
            # VectorEnv.np_random is for the vector env itself (e.g. user sampling).
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        for i in rows:
            # An explicit seed (or a first reset) starts a new Generator; otherwise it continues.
            self._reset_one(int(i), seeds[int(i)] if not (seed is None and self._rngs[i]) else None)
        self._ready = True
        return (self._plant.obs - self._off) / self._scale, self._infos()

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        n = self.num_envs
        a = check_action(actions, (n, 2))
        pl = self._plant
        ended = self._autoreset.copy()  # _reset_one clears the flags in place
        if ended.any():
            # NEXT_STEP autoreset: these sub-envs restart now and their action is ignored.
            a[ended] = 0.0
        pl.step(a)
        self._steps += 1
        reward = plant_rewards(pl, self.reward_kind, self.regulation_weight)
        if ended.any():
            for i in np.flatnonzero(ended):
                self._reset_one(int(i), None)
            reward[ended] = 0.0
        terminated = np.zeros(n, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = self._steps >= self.max_episode_steps
        else:
            truncated = np.zeros(n, dtype=bool)
        self._autoreset = terminated | truncated
        if self._hists is not None:
            t = pl.stepper.k * self.config.dt
            for j, h in enumerate(self._hists):
                h.push(float(t[j]), pl.obs[j])
        obs = (pl.obs - self._off) / self._scale
        return obs, reward, terminated, truncated, self._infos()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One rgb_array frame per sub-env (as ``SyncVectorEnv``), or None without a mode."""
        if self._hists is None:
            return None
        return tuple(render_frame(h, self.config.params, "NHMS-v0") for h in self._hists)
