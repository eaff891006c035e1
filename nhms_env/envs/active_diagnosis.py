"""``nhms_env/NHMSActiveDiagnosis-v0``: choose input perturbations that isolate the fault."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..params import NHMSParameters
from ..simulator import SensorNoise
from ._core import EnvConfig, PlantBatch
from ._pid import PIDConfig
from ._render import History, render_frame
from .fault_sampler import DEFAULT_MAGNITUDES, HYPOTHESES, FaultSampler
from .isolator import FaultIsolator
from .nhms import check_action

__all__ = ["NHMSActiveDiagnosisEnv"]


def _isolator_ranges(
    sampler: FaultSampler, given: Mapping[str, tuple[float, float]] | None
) -> dict[str, tuple[float, float]]:
    """The isolator's magnitude prior: ``given``, else the sampler's ranges (a degenerate
    range, e.g. a fixed test magnitude, falls back to the default range of its kind)."""
    if given is not None:
        return dict(given)
    out = {}
    for k, (lo, hi) in sampler.magnitudes.items():
        out[k] = (lo, hi) if hi > lo else DEFAULT_MAGNITUDES[k]
    return out


def _entropy(p: np.ndarray) -> float:
    q = p[p > 0]
    return float(-(q * np.log(q)).sum())


class NHMSActiveDiagnosisEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Active fault diagnosis on the NHMS. Every episode a `FaultSampler` draws one scenario
    from {no fault, leakage, friction, position sensor, pressure sensor, valve actuator (gain),
    supply actuator (bias)}, present from the start by default. The agent perturbs the valve
    opening and the supply pressure around the operating point; a built-in `FaultIsolator` (a
    bank of plant models driven by the applied inputs, a Bayesian score of the measured outputs
    against each hypothesis' predicted response, CUSUM detection from the `detectors` package)
    keeps a belief over the hypotheses. Passively, leakage and the actuator faults look alike
    (structural analysis); perturbations make their signatures differ. See docs/envs.md.

    ## Action Space

    As `NHMS-v0`: `Box(-1, 1, (2,), float32)` scaled to u1 = valve + valve_range a0 [m] and
    u2 = supply + supply_range a1 [bar]; out-of-range values are clipped, NaN raises.

    ## Observation Space

    `Box((12,), float64)`:

    | Num | Observation | Unit | Min | Max |
    |-----|-------------|------|-----|-----|
    | 0 | y1, measured position | m | as NHMS-v0 | as NHMS-v0 |
    | 1 | y2, measured load pressure | bar | as NHMS-v0 | as NHMS-v0 |
    | 2 | u1, valve command | m | valve - valve_range | valve + valve_range |
    | 3 | u2, supply command | bar | supply - supply_range | supply + supply_range |
    | 4-10 | belief over `HYPOTHESES` (order below) | - | 0 | 1 |
    | 11 | elapsed fraction of the episode k / horizon | - | 0 | 1 |

    `HYPOTHESES` = (no_fault, leakage, friction, position_sensor, pressure_sensor,
    valve_actuator, supply_actuator).

    ## Rewards

    Per step *r = info_weight (H(b_{k-1}) - H(b_k)) - energy_weight (a0^2 + a1^2) / 2*, with H the
    belief's entropy (nats); on the last step also *+ correct_reward* if the most probable
    hypothesis is the true scenario. The entropy terms telescope: an episode earns
    info_weight (H(prior) - H(final belief)).

    ## Starting State

    The faulty plant at the rest equilibrium of the operating point; belief = prior.

    ## Episode End

    Terminates after `horizon` steps (default 1000 = 1 s); no truncation of its own.

    ## Info

    The plant's ground truth as in NHMS-v0, plus `belief`, `hypotheses`, `true_hypothesis`,
    `decision`, `detected`, `detection_step`, `isolated`, `isolation_step`.

    ## Arguments

    `params`, `dt`, `valve`, `supply`, `valve_range`, `supply_range`, `noise`, `pid`,
    `num_threads`, `render_mode` as NHMS-v0; `fault_sampler` (default `FaultSampler()`, uniform
    over the 7 hypotheses), `horizon` (steps), `info_weight` (1), `energy_weight` (0.005 per
    step), `correct_reward` (10), `temperature` (extra isolator temper, 1), `confidence`
    (1 - alpha, 0.95), `min_dwell` (samples, 20),
    `prior` (isolator prior over `HYPOTHESES`, default uniform), `isolator_magnitudes` (the
    isolator's magnitude ranges, default the sampler's).
    Invalid arguments raise `ValueError` at construction.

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
        fault_sampler: FaultSampler | None = None,
        noise: SensorNoise | None = None,
        pid: PIDConfig | bool | None = None,
        horizon: int = 1000,
        info_weight: float = 1.0,
        energy_weight: float = 0.005,
        correct_reward: float = 10.0,
        temperature: float = 1.0,
        confidence: float = 0.95,
        min_dwell: int = 20,
        prior: Mapping[str, float] | None = None,
        isolator_magnitudes: Mapping[str, tuple[float, float]] | None = None,
        num_threads: int | None = 1,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        sampler = FaultSampler() if fault_sampler is None else fault_sampler
        self.config = EnvConfig.build(
            params=params,
            dt=dt,
            valve=valve,
            supply=supply,
            valve_range=valve_range,
            supply_range=supply_range,
            faults=None,
            fault_sampler=sampler,
            noise=noise,
            pid=pid,
            energy_weight=energy_weight,
            num_threads=num_threads,
        )
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer number of steps, got {horizon!r}")
        for name, v in (("info_weight", info_weight), ("correct_reward", correct_reward)):
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v < 0
            ):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        self.horizon = int(horizon)
        self.info_weight = float(info_weight)
        self.correct_reward = float(correct_reward)
        self.render_mode = render_mode
        self.dt = self.config.dt
        self.isolator = FaultIsolator(
            self.config.params,
            self.config.dt,
            self.config.valve,
            self.config.supply,
            self.config.noise,
            magnitudes=_isolator_ranges(sampler, isolator_magnitudes),
            prior=prior,
            temperature=temperature,
            confidence=confidence,
            min_dwell=min_dwell,
            num_threads=num_threads,
        )
        nh = len(HYPOTHESES)
        low = np.concatenate([self.config.obs_low, np.zeros(nh + 1)])
        high = np.concatenate([self.config.obs_high, np.ones(nh + 1)])
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(low, high, shape=(4 + nh + 1,), dtype=np.float64)
        self._plant = PlantBatch(1, self.config)
        self._hist = History() if render_mode is not None else None
        self._obs = np.zeros(4 + nh + 1)
        self._h = 0.0
        self._k = 0
        self._ready = False

    def _observation(self, belief: np.ndarray) -> np.ndarray:
        o = self._obs
        o[:4] = self._plant.obs[0]
        o[4:-1] = belief
        o[-1] = self._k / self.horizon
        return o.copy()

    def _info(self, belief: np.ndarray) -> dict[str, Any]:
        info = self._plant.info_one(0)
        iso = self.isolator
        info.update(
            belief=belief.copy(),
            hypotheses=HYPOTHESES,
            true_hypothesis=self._plant.kind[0],
            decision=iso.decision,
            detected=iso.detected,
            detection_step=iso.detection_step,
            isolated=iso.isolated,
            isolation_step=iso.isolation_step,
        )
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._plant.reset_plant(0, self.np_random)
        self.isolator.reset()
        o = self._plant.obs[0]
        b = self.isolator.observe(o[0], o[1])
        self._h = _entropy(b)
        self._k = 0
        self._ready = True
        if self._hist is not None:
            self._hist.clear()
            self._hist.push(0.0, o)
        return self._observation(b), self._info(b)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step() (the episode has ended)")
        a = check_action(action, (2,))
        pl = self._plant
        pl.step(a[None, :])
        self.isolator.step(pl.u[0, 0], pl.u[0, 1])
        o = pl.obs[0]
        b = self.isolator.observe(o[0], o[1])
        self._k += 1
        h = _entropy(b)
        r = self.info_weight * (self._h - h) + float(pl.rewards[0])
        self._h = h
        terminated = self._k >= self.horizon
        if terminated:
            self._ready = False
            if self.isolator.decision == pl.kind[0]:
                r += self.correct_reward
        if self._hist is not None:
            self._hist.push(self._k * self.dt, o)
        return self._observation(b), r, terminated, False, self._info(b)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        assert self._hist is not None
        return render_frame(
            self._hist,
            self.config.params,
            "NHMSActiveDiagnosis-v0",
            (HYPOTHESES, self.isolator.belief),
        )
