"""``nhms_env/NHMS-v0``: the hydraulic cylinder, one sensor sample per step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..faults import Fault
from ..params import NHMSParameters
from ..simulator import SensorNoise
from ._core import EnvConfig, PlantBatch
from ._pid import PIDConfig
from ._render import History, render_frame
from .fault_sampler import FaultSampler

__all__ = ["NHMSEnv"]


def check_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Float64 copy of ``action``; ValueError on a wrong shape or a NaN."""
    a = np.array(action, dtype=np.float64)  # a copy: autoreset zeroes rows in place
    if a.shape != shape:
        try:
            a = a.reshape(shape)
        except ValueError:
            raise ValueError(f"action must have shape {shape}, got {np.shape(action)}") from None
    if np.isnan(a).any():
        raise ValueError(f"action must not contain NaN, got {action!r}")
    return a


class NHMSEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    The nonlinear hydraulic-mechanical system (NHMS) of Choux & Blanke: a servo valve feeds a
    cylinder that pushes a mass against a spring, with LuGre friction and internal leakage
    (paper Eqs. 1-14, integrated by the project's stiff Rosenbrock integrator). The plant sits at
    an operating point (valve opening `valve`, supply pressure `supply`); the agent perturbs
    both inputs within bounded ranges. One step is one sensor sample (`dt` = 1 ms by default);
    faults follow a fixed schedule or are drawn by a `FaultSampler` at every reset. An optional
    PID position loop (paper Fig. 10) holds the mass while the perturbation rides on top.

    ## Action Space

    `Box(-1, 1, (2,), float32)`, scaled to perturbations around the operating point. Values
    outside [-1, 1] are clipped (the clipped action is what is applied and what the reward
    uses); NaN raises `ValueError`.

    | Num | Action | Min | Max | Applied |
    |-----|--------|-----|-----|---------|
    | 0 | valve perturbation | -1 | 1 | u1 = valve + valve_range * a0 (+ PID correction) [m] |
    | 1 | supply perturbation | -1 | 1 | u2 = supply + supply_range * a1 [bar] |

    ## Observation Space

    `Box((4,), float64)`: the noisy measurements and the commands applied during the step that
    led to them. Bounds depend on the configuration (`env.observation_space`); measurements are
    clipped to them (only reachable with extreme sensor faults).

    | Num | Observation | Unit | Min | Max |
    |-----|-------------|------|-----|-----|
    | 0 | y1, measured position | m | -(2 A p_max / (10 k) + 1) | +(2 A p_max / (10 k) + 1) |
    | 1 | y2, measured load pressure | bar | -(2 p_max + 10) | 2 p_max + 10 |
    | 2 | u1, valve command | m | valve - valve_range - lim | valve + valve_range + lim |
    | 3 | u2, supply command | bar | supply - supply_range | supply + supply_range |

    with `p_max = supply + supply_range` and `lim` the PID limit (0 without PID). Noise: white
    Gaussian, `noise.position_std` (1e-5 m) and `noise.pressure_std` (0.0963 bar), drawn from
    `self.np_random`.

    ## Rewards

    The plant itself has no diagnosis goal; the reward is the perturbation cost
    *r = -energy_weight * (a0^2 + a1^2) / 2* (0 for no perturbation). Diagnosis rewards are in
    `nhms_env/NHMSActiveDiagnosis-v0`, or in a wrapper built on the ground truth in `info`.

    ## Starting State

    The rest equilibrium of the operating point with the faults active at t = 0
    (y = A pL / (10 k), ydot = 0, pL from the flow balance, z = 0). With a `fault_sampler`
    the scenario (kind, size, onset) is drawn from `self.np_random` at each reset.

    ## Episode End

    No termination (a `SimulationError` is raised if the integration diverges). Truncation
    after `max_episode_steps` steps (default 2000 = 2 s) through `gymnasium.make`'s TimeLimit.

    ## Info

    `t` (s), `state` (y [m], ydot [m/s], pL [bar], z [m]), the active `cL` (cm^3/s/bar), `Fc`,
    `Fs` (N), `sigma2` (N s/m), the actuator `valve_gain`, `valve_bias` (m), `supply_gain`,
    `supply_bias` (bar), `fault_active` (bool per kind of `FAULT_KINDS`), `labels` (labels of
    the active faults), `faults` (the active fault objects) and `scenario` (the episode's kind).

    ## Arguments

    - `params`: `NHMSParameters` (default Table I with the test rig's base leakage 0.19).
    - `dt`: sample interval, s (default 1e-3).
    - `valve`, `supply`: operating point, m and bar (default 1e-4 m, 80 bar).
    - `valve_range`, `supply_range`: perturbation half-ranges, m and bar (5e-5 m, 10 bar).
    - `faults`: a fixed schedule of fault objects, or
    - `fault_sampler`: a `FaultSampler` drawing a random fault at every reset.
    - `noise`: `SensorNoise` (default 1e-5 m, 0.0963 bar).
    - `pid`: `PIDConfig`, `True` (default gains) or `None` (open loop, default).
    - `energy_weight`: weight of the perturbation cost (default 1).
    - `num_threads`: numba threads for the stepper (default 1: a single plant gains nothing
      from threads, and parallel launches are slow on a loaded machine); None keeps numba's.
    - `render_mode`: None or "rgb_array" (matplotlib Agg, headless): the last second of
      y1, y2 and the leakage residual.

    Invalid arguments raise `ValueError` at construction.

    ```python
    >>> import gymnasium as gym, nhms_env
    >>> env = gym.make("nhms_env/NHMS-v0", fault_sampler=nhms_env.FaultSampler())
    >>> obs, info = env.reset(seed=1)
    ```

    ## Version History

    * v0: Initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012

    def __init__(
        self,
        *,
        params: NHMSParameters | None = None,
        dt: float = 1e-3,
        valve: float = 1e-4,
        supply: float = 80.0,
        valve_range: float = 5e-5,
        supply_range: float = 10.0,
        faults: Sequence[Fault] | None = None,
        fault_sampler: FaultSampler | None = None,
        noise: SensorNoise | None = None,
        pid: PIDConfig | bool | None = None,
        energy_weight: float = 1.0,
        num_threads: int | None = 1,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = EnvConfig.build(
            params=params,
            dt=dt,
            valve=valve,
            supply=supply,
            valve_range=valve_range,
            supply_range=supply_range,
            faults=faults,
            fault_sampler=fault_sampler,
            noise=noise,
            pid=pid,
            energy_weight=energy_weight,
            num_threads=num_threads,
        )
        self.render_mode = render_mode
        self.dt = self.config.dt
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(
            self.config.obs_low, self.config.obs_high, shape=(4,), dtype=np.float64
        )
        self._plant = PlantBatch(1, self.config)
        self._hist = History() if render_mode is not None else None
        self._ready = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._plant.reset_plant(0, self.np_random)
        self._ready = True
        if self._hist is not None:
            self._hist.clear()
            self._hist.push(0.0, self._plant.obs[0])
        return self._plant.obs[0].copy(), self._plant.info_one(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        a = check_action(action, (2,))
        pl = self._plant
        pl.step(a[None, :])
        r = float(pl.rewards[0])
        obs = pl.obs[0].copy()
        if self._hist is not None:
            self._hist.push(float(pl.stepper.k[0] * self.dt), obs)
        return obs, r, False, False, pl.info_one(0)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        assert self._hist is not None
        return render_frame(self._hist, self.config.params, "NHMS-v0")

    @property
    def scenario(self) -> str:
        """Kind of the current episode's fault scenario ("no_fault" if none)."""
        return self._plant.kind[0]
