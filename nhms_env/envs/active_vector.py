"""Native batched vector env of ``nhms_env/NHMSActiveDiagnosis-v0``.

Made by ``gymnasium.make_vec("nhms_env/NHMSActiveDiagnosis-v0", num_envs=n,
vectorization_mode="vector_entry_point")``: the plants and the isolators of all sub-envs are
stepped by one stepper call each per step (:class:`~nhms_env.envs._active_core.ActiveBatch`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._validate import is_integer, whole_number
from ._render import History, render_frame
from .active_diagnosis import build_active
from .fault_sampler import HYPOTHESES
from .nhms import check_action, normalizer, vector_reset_args

__all__ = ["NHMSActiveDiagnosisVectorEnv"]


class NHMSActiveDiagnosisVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` active-diagnosis episodes stepped at once.

    Same arguments as :class:`nhms_env.envs.NHMSActiveDiagnosisEnv` (plus ``num_envs``);
    sub-env i reset with seed ``s`` behaves like a single env reset with seed ``s + i`` under
    the same actions. Gymnasium 1.x vector API as :class:`NHMSVectorEnv`: batched spaces,
    ``AutoresetMode.NEXT_STEP``, ``reset(seed=int | list, options={"reset_mask": m})``, infos
    as dicts of arrays with ``_key`` masks (``decision``, ``true_hypothesis`` and
    ``isolated`` are indices into :data:`HYPOTHESES`, -1 for none). Sub-envs terminate after
    ``horizon`` steps (``max_episode_steps``, passed by ``gymnasium.make_vec``, must be None or
    >= ``horizon`` and changes nothing); ``render_mode="rgb_array"`` renders one frame per
    sub-env.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": 25,
    }

    def __init__(self, num_envs: int = 1, *, render_mode: str | None = None, **kwargs: Any) -> None:
        whole_number("num_envs", num_envs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        n = self.num_envs = int(num_envs)
        limit = kwargs.pop("max_episode_steps", None)
        self.config, self.settings, self._core, single = build_active(n, kwargs)
        if limit is not None and not (is_integer(limit) and limit >= self.settings.horizon):
            raise ValueError(
                f"max_episode_steps must be None or >= horizon={self.settings.horizon} (the "
                f"sub-envs terminate after horizon steps; a shorter limit would truncate before "
                f"the decision is scored), got {limit!r}"
            )
        self._off, self._scale = normalizer(self.config, self.settings.normalize_obs)
        self.render_mode = render_mode
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.single_observation_space = single
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(single, n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._autoreset = np.zeros(n, dtype=bool)
        self._ready = False
        self._hists = [History() for _ in range(n)] if render_mode is not None else None

    def _obs(self) -> np.ndarray:
        o = self._core.obs.copy()
        o[:, :4] = (o[:, :4] - self._off) / self._scale
        return o

    def _infos(self) -> dict[str, Any]:
        info = self._core.info_arrays()
        mask = np.ones(self.num_envs, dtype=bool)
        mask.flags.writeable = False
        info.update({"_" + k: mask for k in list(info)})
        return info

    def _reset_rows(self, rows: np.ndarray, seeds: Sequence[int | None]) -> None:
        for i, s in zip(rows, seeds, strict=True):
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(s)
        self._core.reset(rows, [self._rngs[int(i)] for i in rows])  # type: ignore[misc]
        self._autoreset[rows] = False
        if self._hists is not None:
            for i in rows:
                self._hists[int(i)].restart(self._core.plant.obs[int(i)])

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds, rows = vector_reset_args(seed, options, self.num_envs)
        if is_integer(seed):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        self._reset_rows(rows, [seeds[int(i)] for i in rows])
        self._ready = True
        return self._obs(), self._infos()

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        n = self.num_envs
        a = check_action(actions, (n, 2))
        ended = self._autoreset.copy()
        a[ended] = 0.0
        r, term = self._core.step(a)
        if ended.any():
            # NEXT_STEP autoreset: these sub-envs restart now; their action is ignored.
            rows = np.flatnonzero(ended)
            self._reset_rows(rows, [None] * rows.size)
            r[ended] = 0.0
            term[ended] = False
        truncated = np.zeros(n, dtype=bool)
        self._autoreset = term.copy()
        if self._hists is not None:
            t = self._core.k * self.config.dt
            for i, h in enumerate(self._hists):
                if not ended[i]:
                    h.push(float(t[i]), self._core.plant.obs[i])
        return self._obs(), r, term, truncated, self._infos()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One rgb_array frame per sub-env, or None without a render mode."""
        if self._hists is None:
            return None
        b = self._core.isolator.belief
        return tuple(
            render_frame(h, self.config.params, "NHMSActiveDiagnosis-v0", (HYPOTHESES, b[i]))
            for i, h in enumerate(self._hists)
        )
