"""``nhms_env/NHMSActiveDiagnosis-v0``: choose input perturbations that isolate the fault."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..params import NHMSParameters
from ..simulator import SensorNoise
from ._active_core import ActiveBatch, ActiveSettings, _isolator_ranges, isolator_nuisance
from ._config import EnvConfig
from ._defaults import ACTIVE_DEFAULTS
from ._fused import SingleStep
from ._pid import PIDConfig
from ._render import History, render_frame
from .fault_sampler import HYPOTHESES, FaultSampler
from .isolator import FaultIsolator
from .nhms import check_action, check_options, normalizer

__all__ = ["NHMSActiveDiagnosisEnv", "build_active"]


def build_active(
    n: int, kw: dict[str, Any]
) -> tuple[EnvConfig, ActiveSettings, ActiveBatch, spaces.Box]:
    """Validate the active env's arguments ``kw`` and build its engine for ``n`` episodes
    (an argument not given takes its default from :data:`ACTIVE_DEFAULTS`)."""
    defaults = ACTIVE_DEFAULTS.as_dict()
    unknown = sorted(set(kw) - set(defaults))
    if unknown:
        raise ValueError(
            f"unknown argument(s) {unknown} for NHMSActiveDiagnosis-v0; it takes "
            f"{', '.join(sorted(defaults))} (and render_mode)"
        )
    a = {**defaults, **kw}
    sampler = a["fault_sampler"] or FaultSampler()
    cfg = EnvConfig.build(
        params=a["params"], dt=a["dt"], valve=a["valve"], supply=a["supply"],
        valve_range=a["valve_range"], supply_range=a["supply_range"], faults=None,
        fault_sampler=sampler, noise=a["noise"], pid=a["pid"],
        energy_weight=a["energy_weight"], num_threads=a["num_threads"],
        plant_uncertainty=a["plant_uncertainty"],
    )  # fmt: skip
    st = ActiveSettings.build(
        a["horizon"], a["info_weight"], a["correct_reward"], a["shaping_gamma"],
        a["normalize_obs"], a["energy_budget"],
    )  # fmt: skip
    iso = {
        "magnitudes": _isolator_ranges(sampler, a["isolator_magnitudes"]),
        "prior": a["prior"],
        "nuisance": isolator_nuisance(cfg, a["isolator_nuisance"]),
        "onset_prior": a["onset_prior"],
        "temperature": a["temperature"],
        "confidence": a["confidence"],
        "min_dwell": a["min_dwell"],
        "num_threads": cfg.num_threads,
    }
    if iso["onset_prior"] is None:
        iso["onset_prior"] = sampler.predates_probability(cfg.dt)
    engine = ActiveBatch(n, cfg, st, iso)
    off, scale = normalizer(cfg, st.normalize_obs)
    extra = st.obs_size - 4
    low = np.concatenate([(cfg.obs_low - off) / scale, np.zeros(extra)])
    high = np.concatenate([(cfg.obs_high - off) / scale, np.ones(extra)])
    space = spaces.Box(low, high, shape=(st.obs_size,), dtype=np.float64)
    return cfg, st, engine, space


class NHMSActiveDiagnosisEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Active fault diagnosis on the NHMS. Every episode a `FaultSampler` draws one scenario
    from {no fault, leakage, friction, position sensor, pressure sensor, valve actuator (gain),
    supply actuator (bias)} and its onset, and (with `plant_uncertainty`) the true plant is
    drawn around the nominal model. The agent perturbs the valve opening and the supply
    pressure around the operating point; a built-in `FaultIsolator` (a bank of nominal-model
    copies driven by the applied inputs, the uncertain parameters integrated out as nuisance,
    CUSUM onset detection from the `detectors` package, a quasi-Bayesian posterior) keeps a
    belief over the hypotheses. Passively, leakage and the actuator faults look alike
    (structural analysis); perturbations make their signatures differ. See docs/envs.md.

    ## Action Space

    As `NHMS-v0`: `Box(-1, 1, (2,), float32)` scaled to u1 = valve + valve_range a0 [m] and
    u2 = supply + supply_range a1 [bar]; out-of-range values are clipped, NaN raises.

    **Energy budget** (`energy_budget=E`, a hard constraint): the episode's energy is the mean
    0.5 ||a||^2 of the applied (clipped) actions over the horizon,
    sum_k 0.5 ||a_k||^2 / horizon. An action that would take it past E is scaled down to
    spend exactly what is left, and every later action to zero; the applied action (not the
    requested one) drives the plant and enters the reward. `info["energy"]` is the energy
    so far, with or without a budget.

    ## Observation Space

    `Box((12,), float64)`, `Box((13,), float64)` with an energy budget:

    | Num | Observation | Unit | Min | Max |
    |-----|-------------|------|-----|-----|
    | 0 | y1, measured position | m | as NHMS-v0 | as NHMS-v0 |
    | 1 | y2, measured load pressure | bar | as NHMS-v0 | as NHMS-v0 |
    | 2 | u1, valve command | m | valve - valve_range | valve + valve_range |
    | 3 | u2, supply command | bar | supply - supply_range | supply + supply_range |
    | 4-10 | belief over `HYPOTHESES` (order below) | - | 0 | 1 |
    | 11 | elapsed fraction of the episode k / horizon | - | 0 | 1 |
    | 12 | remaining budget (E - energy) / E (only with `energy_budget`) | - | 0 | 1 |

    With `normalize_obs=True` entries 0-3 are scaled as in NHMS-v0 (docs/envs.md). The bounds
    of entries 0-1 are NHMS-v0's clip envelope (twice the static position and load pressure at
    full supply, plus margins for sensor faults: measurements are clipped to them), a
    guarantee, not a scale: normalised they read [-37.2, 22.9] and [-26.2, 11.8], while
    perturbing the operating point keeps both O(1) (measured: within +-0.32 in the
    benchmark's cell, +-0.86 under full-amplitude 20 Hz square waves on both inputs, with
    faults and mismatch). Scale a network's inputs by the observed range, not by the bounds.
    `HYPOTHESES` = (no_fault, leakage, friction, position_sensor, pressure_sensor,
    valve_actuator, supply_actuator).

    ## Rewards

    Default: per step *r = info_weight (H(b_{k-1}) - H(b_k)) - energy_weight (a0^2 + a1^2) / 2*,
    with H the belief's entropy (nats); on the last step also *+ correct_reward* if the most
    probable hypothesis is the true scenario. The entropy terms telescope to
    info_weight (H(b_0) - H(b_T)), b_0 the belief in the reset observation. A discounted learner
    sees the terminal bonus only as gamma^horizon correct_reward (4e-4 for 10 at gamma 0.99
    over 1000 steps): pass `shaping_gamma=gamma` for the potential-based shaping
    *r = gamma Phi(b_k) - Phi(b_{k-1})* (last step: *correct_reward 1[correct] -
    info_weight H(b_T) - Phi(b_{T-1})*), Phi(b) = -info_weight H(b) + correct_reward max(b),
    whose discounted return is the task's minus Phi(b_0): the optimal policy is the same
    (Ng, Harada & Russell 1999) and the signal is dense.

    ## Starting State

    The plant at the rest equilibrium of the operating point: faulty if the onset is 0 (the
    fault predates the episode), fault-free otherwise. The reset observation already holds
    the belief after scoring that first sample (not the prior).

    ## Episode End

    Terminates after `horizon` steps (default 1000 = 1 s): the elapsed fraction is part of the
    observation and the decision is scored there, so the end is a true terminal state (no
    truncation of its own). `step()` after the terminal step raises until `reset()`, as in
    NHMS-v0 after its truncation. **Do not pass `gym.make(..., max_episode_steps=m)` with
    m < horizon**: Gymnasium's TimeLimit wrapper (which the env cannot see) then truncates
    the episode at step m, before its decision is scored (no `correct_reward`, the belief of
    a partial episode), and lets stepping go on if the caller ignores `truncated`. Shorten
    the episode with `horizon=m` instead; m >= horizon is harmless. The native vector env
    receives the argument itself and refuses m < horizon (ValueError).

    ## Info

    The plant's ground truth as in NHMS-v0 (with `plant`, the drawn true parameters), plus
    `belief`, `hypotheses`, `true_hypothesis`, `decision`, `detected`, `detection_step`,
    `onset_estimate` (s), `isolated`, `isolation_step`, `energy` (mean 0.5 ||a||^2 of the
    applied actions so far over the horizon: the unit of `energy_budget`).

    ## Arguments

    `params`, `dt`, `valve`, `supply`, `valve_range`, `supply_range`, `noise`, `pid`,
    `plant_uncertainty`, `normalize_obs`, `num_threads`, `render_mode` as NHMS-v0;
    `fault_sampler` (default `FaultSampler()`, uniform over the 7 hypotheses), `horizon`
    (steps), `info_weight` (1), `energy_weight` (0.005 per step), `energy_budget` (None: no
    budget; else E > 0, enforced as above), `correct_reward` (10),
    `shaping_gamma` (None), `temperature` (extra isolator temper, 1), `confidence`
    (1 - alpha, 0.95), `min_dwell` (samples, 20), `prior` (isolator prior over `HYPOTHESES`,
    default uniform), `isolator_magnitudes` (the isolator's magnitude ranges, default the
    sampler's), `isolator_nuisance` (relative sds of c_L, flow_gain, beta the isolator
    integrates out; default those of `plant_uncertainty`, none without it), `onset_prior`
    (the isolator's prior probability that a fault predates the episode; default the
    sampler's probability of onset 0).
    Invalid arguments raise `ValueError` at construction.

    ## Version History

    * v0: Initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012

    def __init__(
        self,
        *,
        params: NHMSParameters | None = ACTIVE_DEFAULTS.params,
        dt: float = ACTIVE_DEFAULTS.dt,
        valve: float = ACTIVE_DEFAULTS.valve,
        supply: float = ACTIVE_DEFAULTS.supply,
        valve_range: float = ACTIVE_DEFAULTS.valve_range,
        supply_range: float = ACTIVE_DEFAULTS.supply_range,
        fault_sampler: FaultSampler | None = ACTIVE_DEFAULTS.fault_sampler,
        noise: SensorNoise | None = ACTIVE_DEFAULTS.noise,
        pid: PIDConfig | bool | None = ACTIVE_DEFAULTS.pid,
        horizon: int = ACTIVE_DEFAULTS.horizon,
        info_weight: float = ACTIVE_DEFAULTS.info_weight,
        energy_weight: float = ACTIVE_DEFAULTS.energy_weight,
        energy_budget: float | None = ACTIVE_DEFAULTS.energy_budget,
        correct_reward: float = ACTIVE_DEFAULTS.correct_reward,
        temperature: float = ACTIVE_DEFAULTS.temperature,
        confidence: float = ACTIVE_DEFAULTS.confidence,
        min_dwell: int = ACTIVE_DEFAULTS.min_dwell,
        prior: Mapping[str, float] | None = ACTIVE_DEFAULTS.prior,
        isolator_magnitudes: Mapping[str, tuple[float, float]]
        | None = ACTIVE_DEFAULTS.isolator_magnitudes,
        plant_uncertainty: Any = ACTIVE_DEFAULTS.plant_uncertainty,
        isolator_nuisance: Mapping[str, float] | None = ACTIVE_DEFAULTS.isolator_nuisance,
        onset_prior: float | None = ACTIVE_DEFAULTS.onset_prior,
        shaping_gamma: float | None = ACTIVE_DEFAULTS.shaping_gamma,
        normalize_obs: bool = ACTIVE_DEFAULTS.normalize_obs,
        num_threads: int | None = ACTIVE_DEFAULTS.num_threads,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        kw = {k: v for k, v in locals().items() if k not in ("self", "render_mode", "__class__")}
        self.config, self.settings, self._core, self.observation_space = build_active(1, kw)
        self._off, self._scale = normalizer(self.config, self.settings.normalize_obs)
        self.horizon = self.settings.horizon
        self.info_weight = self.settings.info_weight
        self.correct_reward = self.settings.correct_reward
        self.render_mode = render_mode
        self.dt = self.config.dt
        self.isolator = FaultIsolator.of_batch(self._core.isolator)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._hist = History() if render_mode is not None else None
        self._ready = False
        #: the step in one compiled call (None: the batch's step-by-step path, the same
        #: results; kept for the tests that compare the two)
        self._fast: SingleStep | None = SingleStep(self._core, self._off, self._scale)

    def _observation(self) -> np.ndarray:
        o = self._core.obs[0].copy()
        head = o[:4]
        np.subtract(head, self._off, out=head)
        np.divide(head, self._scale, out=head)  # (o - off) / scale, in place
        return o

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        check_options(options, ())
        super().reset(seed=seed)
        self._core.reset(np.array([0]), [self.np_random])
        if self._fast is not None:
            self._fast.check_binding()  # a reset may grow (rebind) the plant's tables
        self._ready = True
        self._k = 0
        if self._hist is not None:
            self._hist.restart(self._core.plant.obs[0])
        return self._observation(), self._core.info_one(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step() (the episode has ended)")
        if self._fast is not None:
            reward, terminated = self._fast.step(action)
            obs = self._fast.obs.copy()
        else:
            a = check_action(action, (2,))
            r, term = self._core.step(a[None, :])
            reward, terminated = float(r[0]), bool(term[0])
            obs = self._observation()
        self._k += 1
        if terminated:
            self._ready = False
        if self._hist is not None:
            self._hist.push(self._k * self.dt, self._core.plant.obs[0])
        return obs, reward, terminated, False, self._core.info_one(0)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        assert self._hist is not None
        return render_frame(
            self._hist,
            self.config.params,
            "NHMSActiveDiagnosis-v0",
            (HYPOTHESES, self._core.isolator.belief[0]),
        )
