"""``nhms_env/NHMS-v0``: the hydraulic cylinder, one sensor sample per step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._validate import finite_non_negative, is_integer, number, whole_number
from ..faults import Fault
from ..model import steady_pressure
from ..params import NHMSParameters
from ..simulator import SensorNoise
from ._config import EnvConfig
from ._core import PlantBatch
from ._defaults import NHMS_DEFAULTS
from ._pid import PIDConfig
from ._render import History, render_frame
from .fault_sampler import FaultSampler

__all__ = ["REWARDS", "NHMSEnv", "check_options", "normalizer", "regulation_scale"]

#: Reward choices of NHMS-v0.
REWARDS = ("regulation", "energy")
_UNSET: Any = object()


def build_config(
    *, reward: str, regulation_weight: float, normalize_obs: bool, **kw: Any
) -> tuple[EnvConfig, str, float]:
    """Validated NHMS-v0 configuration; ``fault_sampler`` left unset draws ``FaultSampler()``
    unless a fixed ``faults`` schedule is given (``faults=()``: a fault-free plant)."""
    if kw["fault_sampler"] is _UNSET:
        kw["fault_sampler"] = FaultSampler() if kw["faults"] is None else None
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    rw = number("regulation_weight", regulation_weight, "a finite number >= 0", finite_non_negative)
    if not isinstance(normalize_obs, bool):
        raise ValueError(f"normalize_obs must be True or False, got {normalize_obs!r}")
    return EnvConfig.build(**kw), reward, rw


def plant_rewards(plant: PlantBatch, kind: str, weight: float) -> np.ndarray:
    """Rewards of the last step: the kernel's energy cost, plus (``"regulation"``) the squared
    position error ``-weight ((y - setpoint) / s_y)^2`` of the true position."""
    r = plant.rewards.copy()
    if kind == "regulation":
        cfg = plant.cfg
        err = (plant.stepper.state[:, 0] - cfg.setpoint) / regulation_scale(cfg)
        r -= weight * err * err
    return r


def check_options(options: Any, allowed: tuple[str, ...]) -> None:
    """ValueError for reset options other than ``allowed`` (None and {} always pass)."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    bad = sorted(set(options) - set(allowed))
    if bad:
        what = f"allowed: {list(allowed)}" if allowed else "this env takes no reset options"
        raise ValueError(f"unknown reset option(s) {bad}; {what}")


def vector_reset_args(
    seed: int | Sequence[int | None] | None, options: Any, n: int
) -> tuple[list[int | None], np.ndarray]:
    """The seed of each of ``n`` sub-envs and the rows to reset, from a vector ``reset``'s
    ``seed`` (None, an int ``s`` for ``s + i``, or ``n`` seeds) and ``options``
    (``reset_mask``: a bool array of shape ``(n,)`` with at least one True; default all).
    """
    check_options(options, ("reset_mask",))
    if seed is None:
        seeds: list[int | None] = [None] * n
    elif is_integer(seed):
        seeds = [int(seed) + i for i in range(n)]
    else:
        seeds = list(seed)  # type: ignore[arg-type]
        if len(seeds) != n:
            raise ValueError(f"seed must be None, an int or {n} seeds, got {len(seeds)} seeds")
    mask = np.ones(n, dtype=bool)
    if options is not None and "reset_mask" in options:
        mask = np.asarray(options["reset_mask"])
        if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({n},) with at least "
                f"one True, got {options['reset_mask']!r}"
            )
    return seeds, np.flatnonzero(mask)


def regulation_scale(cfg: EnvConfig) -> float:
    """Position change of a ``supply_range`` change of the load pressure at rest, m."""
    p = cfg.params
    return p.A * max(cfg.supply_range, 1.0) / (10.0 * p.k)


def normalizer(cfg: EnvConfig, on: bool) -> tuple[np.ndarray, np.ndarray]:
    """Offset and scale of the normalised observation (identity when ``on`` is False).

    ``(y1 - y_rest) / s_y``, ``(y2 - pL_rest) / supply_range``, ``(u1 - valve) / valve_range``,
    ``(u2 - supply) / supply_range``, with the nominal rest position and load pressure at the
    operating point and ``s_y`` = :func:`regulation_scale` (a zero range scales by 1).
    """
    if not on:
        return np.zeros(4), np.ones(4)
    p = cfg.params
    pl0 = steady_pressure(cfg.valve, cfg.supply, p.cL, p.flow_gain)
    off = np.array([p.A * pl0 / (10.0 * p.k), pl0, cfg.valve, cfg.supply])
    scale = np.array(
        [
            regulation_scale(cfg),
            cfg.supply_range or 1.0,
            cfg.valve_range or 1.0,
            cfg.supply_range or 1.0,
        ]
    )
    return off, scale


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

    Default `reward="regulation"` (fault-tolerant position holding): *r = -regulation_weight
    ((y - y_ref) / s_y)^2 - energy_weight (a0^2 + a1^2) / 2*, with y the true position,
    y_ref the nominal rest position at the operating point (or the PID setpoint) and
    s_y = A supply_range / (10 k) (the position change of a supply_range change of pL;
    0.083 m by default). A drawn fault (leakage, actuator) moves the rest position; the agent
    has to hold it. `reward="energy"`: the perturbation cost alone. Diagnosis rewards are in
    `nhms_env/NHMSActiveDiagnosis-v0`, or in a wrapper built on the ground truth in `info`.

    ## Starting State

    The rest equilibrium of the operating point with the faults active at t = 0
    (y = A pL / (10 k), ydot = 0, pL from the flow balance, z = 0). With a `fault_sampler`
    the scenario (kind, size, onset) is drawn from `self.np_random` at each reset.

    ## Episode End

    No termination: the plant has no terminal state (a `SimulationError` is raised if the
    integration diverges). Truncated after `horizon` steps (default 2000 = 2 s) by the env
    itself, which then refuses `step()` until `reset()`, as NHMSActiveDiagnosis-v0 does after
    its terminal step (`horizon=None`: never; `gymnasium.make(..., max_episode_steps=m)`
    adds Gymnasium's TimeLimit on top, which does not refuse). Only `reset(options=None)`
    (or `{}`) is accepted.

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
    - `faults`: a fixed schedule of fault objects (`()`: fault-free), or
    - `fault_sampler`: a `FaultSampler` drawing a random fault at every reset (default
      `FaultSampler()` when no `faults` are given; `None` with no faults: fault-free).
    - `noise`: `SensorNoise` (default 1e-5 m, 0.0963 bar).
    - `pid`: `PIDConfig`, `True` (default gains) or `None` (open loop, default).
    - `horizon`: steps after which the env truncates (default 2000; None: never).
    - `energy_weight`: weight of the perturbation cost (default 1).
    - `reward`: "regulation" (default) or "energy"; `regulation_weight` (default 1).
    - `plant_uncertainty`: `PlantUncertainty`, a mapping of relative sds or "NAME=SD,..."
      (e.g. `{"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}`): each
      episode's true plant is drawn log-normally around `params` (and the noise levels), from
      a child of the episode's Generator; `info["plant"]` holds the drawn values.
    - `normalize_obs`: observations as `(obs - offset) / scale` (docs/envs.md: y1 about the
      nominal rest position in units of s_y, y2 about the rest pressure in supply_range
      units, u1, u2 as the applied normalised actions); default False (physical units).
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
        params: NHMSParameters | None = NHMS_DEFAULTS.params,
        dt: float = NHMS_DEFAULTS.dt,
        valve: float = NHMS_DEFAULTS.valve,
        supply: float = NHMS_DEFAULTS.supply,
        valve_range: float = NHMS_DEFAULTS.valve_range,
        supply_range: float = NHMS_DEFAULTS.supply_range,
        faults: Sequence[Fault] | None = None,
        fault_sampler: FaultSampler | None = _UNSET,
        noise: SensorNoise | None = NHMS_DEFAULTS.noise,
        pid: PIDConfig | bool | None = NHMS_DEFAULTS.pid,
        energy_weight: float = NHMS_DEFAULTS.energy_weight,
        reward: str = NHMS_DEFAULTS.reward,
        regulation_weight: float = NHMS_DEFAULTS.regulation_weight,
        plant_uncertainty: Any = NHMS_DEFAULTS.plant_uncertainty,
        normalize_obs: bool = NHMS_DEFAULTS.normalize_obs,
        horizon: int | None = NHMS_DEFAULTS.horizon,
        num_threads: int | None = NHMS_DEFAULTS.num_threads,
        render_mode: str | None = None,
    ) -> None:
        if horizon is not None:
            horizon = whole_number("horizon", horizon, "None or a positive number of steps")
        self.horizon = horizon
        self._k = 0
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config, self.reward_kind, self.regulation_weight = build_config(
            params=params, dt=dt, valve=valve, supply=supply, valve_range=valve_range,
            supply_range=supply_range, faults=faults, fault_sampler=fault_sampler, noise=noise,
            pid=pid, energy_weight=energy_weight, num_threads=num_threads,
            plant_uncertainty=plant_uncertainty, reward=reward,
            regulation_weight=regulation_weight, normalize_obs=normalize_obs,
        )  # fmt: skip
        self.normalize_obs = normalize_obs
        self._off, self._scale = normalizer(self.config, normalize_obs)
        self.render_mode = render_mode
        self.dt = self.config.dt
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(
            (self.config.obs_low - self._off) / self._scale,
            (self.config.obs_high - self._off) / self._scale,
            shape=(4,),
            dtype=np.float64,
        )
        self._plant = PlantBatch(1, self.config)
        self._hist = History() if render_mode is not None else None
        self._ready = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        check_options(options, ())
        super().reset(seed=seed)
        self._plant.reset_plant(0, self.np_random)
        self._ready = True
        self._k = 0
        if self._hist is not None:
            self._hist.restart(self._plant.obs[0])
        return (self._plant.obs[0] - self._off) / self._scale, self._plant.info_one(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step() (the episode has ended)")
        a = check_action(action, (2,))
        pl = self._plant
        pl.step(a[None, :])
        r = float(plant_rewards(pl, self.reward_kind, self.regulation_weight)[0])
        self._k += 1
        truncated = self.horizon is not None and self._k >= self.horizon
        if truncated:
            self._ready = False
        if self._hist is not None:
            self._hist.push(float(pl.stepper.k[0] * self.dt), pl.obs[0])
        obs = (pl.obs[0] - self._off) / self._scale
        return obs, r, False, truncated, pl.info_one(0)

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
