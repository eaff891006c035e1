"""The batched engine of NHMSActiveDiagnosis-v0: plants, isolators, observations, rewards.

One :class:`ActiveBatch` steps ``n`` episodes at once (the single env is a batch of one, the
vector env and the benchmark use larger ones): the plants through :class:`PlantBatch`, the
diagnosers through :class:`BatchFaultIsolator`, both driven by the same applied commands.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from .._validate import finite_non_negative, finite_positive, number, whole_number
from ._config import EnvConfig
from ._core import PlantBatch
from .batch_isolator import BatchFaultIsolator
from .fault_sampler import DEFAULT_MAGNITUDES, HYPOTHESES, FaultSampler

__all__ = ["ActiveBatch", "ActiveSettings", "enforce_budget", "isolator_nuisance"]

_NH = len(HYPOTHESES)


def _isolator_ranges(
    sampler: FaultSampler, given: Mapping[str, tuple[float, float]] | None
) -> dict[str, tuple[float, float]]:
    """The isolator's magnitude prior: ``given``, else the sampler's ranges (a degenerate
    range, e.g. a fixed test magnitude, falls back to the default range of its kind)."""
    if given is not None:
        return dict(given)
    out = {}
    for k, (lo, hi) in sampler.ranges.items():
        out[k] = (lo, hi) if hi > lo else DEFAULT_MAGNITUDES[k]
    return out


def isolator_nuisance(cfg: EnvConfig, given: Mapping[str, float] | None) -> dict[str, float]:
    """The isolator's nuisance prior: ``given``, else the relative sds of the env's
    ``plant_uncertainty`` for the parameters the isolator can marginalise (c_L, flow gain,
    beta); nothing uncertain -> the nominal model is trusted exactly."""
    if given is not None:
        return dict(given)
    pu = cfg.plant_uncertainty
    if pu is None:
        return {}
    return {k: float(pu.std[k]) for k in ("cL", "flow_gain", "beta") if pu.std.get(k, 0.0) > 0}


@numba.njit(cache=True)
def _finish(
    b, dec, truth, rewards, k, horizon, info_weight, correct_reward, gamma, h_prev, phi_prev,
    plant_obs, energy, budget, obs, r,
):  # fmt: skip
    """After the isolator's update: per episode the reward (entropy drop or, with ``gamma``
    > 0, the potential-based shaping; the terminal bonus), the new entropy or potential, and
    the observation row; the numpy code of :meth:`ActiveBatch.step` in its arithmetic order
    (the logarithm is libm's, numpy's may differ by an ulp). ``budget`` <= 0: none."""
    nh = b.shape[1]
    for i in range(b.shape[0]):
        s = 0.0
        top = b[i, 0]
        for h in range(nh):
            p = b[i, h]
            s += p * math.log(p if p > 0 else 1.0)
            if p > top:
                top = p
        ent = -s
        term = k[i] >= horizon
        correct = 1.0 if dec[i] == truth[i] else 0.0
        if gamma <= 0.0:
            x = rewards[i] + info_weight * (h_prev[i] - ent)
            r[i] = x + (correct_reward * correct if term else 0.0)
            h_prev[i] = ent
        else:
            phi = -info_weight * ent + correct_reward * top
            if term:
                r[i] = rewards[i] + ((correct_reward * correct - info_weight * ent) - phi_prev[i])
            else:
                r[i] = rewards[i] + (gamma * phi - phi_prev[i])
            phi_prev[i] = phi
        for c in range(4):
            obs[i, c] = plant_obs[i, c]
        for h in range(nh):
            obs[i, 4 + h] = b[i, h]
        obs[i, 4 + nh] = k[i] / horizon
        if budget > 0.0:
            obs[i, 5 + nh] = max(budget - energy[i], 0.0) / budget


def entropy(p: np.ndarray) -> np.ndarray:
    """Entropy (nats) of each row of ``p`` (entries >= 0; 0 log 0 = 0: the log's argument is
    1 there, so no warning can arise)."""
    t = p * np.log(np.where(p > 0, p, 1.0))
    return np.asarray(-t.sum(axis=-1))


@dataclass(frozen=True)
class ActiveSettings:
    """Reward and episode settings of the active env (validated)."""

    horizon: int
    info_weight: float
    correct_reward: float
    shaping_gamma: float | None
    normalize_obs: bool
    energy_budget: float | None = None

    @property
    def obs_size(self) -> int:
        """Observation length: outputs and commands, belief, elapsed fraction, and with a
        budget the remaining fraction of it."""
        return 4 + _NH + 1 + (self.energy_budget is not None)

    @classmethod
    def build(
        cls,
        horizon: Any,
        info_weight: Any,
        correct_reward: Any,
        shaping_gamma: Any,
        normalize_obs: Any,
        energy_budget: Any = None,
    ) -> ActiveSettings:
        whole_number("horizon", horizon, "a positive integer number of steps")
        for name, v in (("info_weight", info_weight), ("correct_reward", correct_reward)):
            number(name, v, "a finite number >= 0", finite_non_negative)
        if shaping_gamma is not None:
            number(
                "shaping_gamma", shaping_gamma, "None or the learner's discount in (0, 1]",
                lambda g: 0.0 < g <= 1.0,
            )  # fmt: skip
        if not isinstance(normalize_obs, bool):
            raise ValueError(f"normalize_obs must be True or False, got {normalize_obs!r}")
        if energy_budget is not None:
            number(
                "energy_budget", energy_budget,
                "None (no budget) or a finite number > 0, the episode's allowed mean "
                "0.5 ||a||^2 over the horizon", finite_positive,
            )  # fmt: skip
        g = None if shaping_gamma is None else float(shaping_gamma)
        e = None if energy_budget is None else float(energy_budget)
        return cls(int(horizon), float(info_weight), float(correct_reward), g, normalize_obs, e)


def enforce_budget(a: np.ndarray, energy: np.ndarray, budget: float | None, horizon: int) -> None:
    """Clip the actions ``a`` (n, 2) to [-1, 1] and, with a ``budget``, scale down in place
    every action that would take its episode's energy (mean 0.5 ||a||^2 over ``horizon``)
    past the budget, to exactly what is left (then zero); adds the cost to ``energy`` (n,).

    A scaled action sets its episode's energy to the budget itself, so the reported energy
    never exceeds it by rounding; the applied action's cost equals the remainder to rounding.
    """
    _budget_kernel(a, energy, -1.0 if budget is None else float(budget), horizon)


@numba.njit(cache=True)
def _budget_kernel(a, energy, budget, horizon):
    """:func:`enforce_budget` per row (``budget`` < 0: none), in the numpy code's arithmetic:
    clip, cost ``0.5 (a0^2 + a1^2) / horizon``, over budget: scale by ``sqrt(left / cost)``
    and set the energy to the budget itself."""
    for i in range(a.shape[0]):
        for c in range(a.shape[1]):
            a[i, c] = min(max(a[i, c], -1.0), 1.0)
        sq = 0.0
        for c in range(a.shape[1]):
            sq += a[i, c] * a[i, c]
        cost = 0.5 * sq / horizon
        if budget < 0.0:
            energy[i] += cost
            continue
        left = max(budget - energy[i], 0.0)
        if cost > left:
            scale = math.sqrt(left / cost)
            for c in range(a.shape[1]):
                a[i, c] *= scale
            energy[i] = budget
        else:
            energy[i] += cost


class ActiveBatch:
    """``n`` active-diagnosis episodes: reset some, step all, read observations and infos."""

    def __init__(
        self, n: int, cfg: EnvConfig, st: ActiveSettings, isolator_kw: dict[str, Any]
    ) -> None:
        self.n = n
        self.cfg = cfg
        self.st = st
        self.plant = PlantBatch(n, cfg)
        self.isolator = BatchFaultIsolator(
            n, cfg.params, cfg.dt, cfg.valve, cfg.supply, cfg.noise, **isolator_kw
        )
        self.k = np.zeros(n, dtype=np.int64)
        self._phi = np.zeros(n)
        self._h = np.zeros(n)
        #: per episode, the energy spent so far: sum of 0.5 ||a||^2 / horizon (the unit of
        #: the budget), over the clipped and budget-scaled actions
        self.energy = np.zeros(n)
        self._truth = np.full(n, -1, dtype=np.int64)  # truth_index(), set at each reset
        self.obs = np.zeros((n, st.obs_size))

    def potential(self, b: np.ndarray) -> np.ndarray:
        """Shaping potential: -info_weight H(b) + correct_reward max(b)."""
        return -self.st.info_weight * entropy(b) + self.st.correct_reward * b.max(axis=1)

    def reset(self, rows: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Restart the episodes ``rows`` (indices) with their Generators."""
        for i, rng in zip(rows, rngs, strict=True):
            self.plant.reset_plant(int(i), rng)
            kind = self.plant.kind[int(i)]
            self._truth[int(i)] = HYPOTHESES.index(kind) if kind in HYPOTHESES else -1
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        self.isolator.reset(mask)
        # Score sample 0 of the reset episodes (the others are re-scored with their old data
        # at no cost: their sums are not touched, see BatchFaultIsolator.observe_rows).
        b = self.isolator.observe_rows(self.plant.obs[:, :2], mask)
        self.k[rows] = 0
        self.energy[rows] = 0.0
        self._h[rows] = entropy(b[rows])
        self._phi[rows] = self.potential(b[rows])
        self._fill_obs(rows)

    def _fill_obs(self, rows: np.ndarray | slice) -> None:
        o = self.obs
        o[rows, :4] = self.plant.obs[rows]
        o[rows, 4 : 4 + _NH] = self.isolator.belief[rows]
        o[rows, 4 + _NH] = self.k[rows] / self.st.horizon
        E = self.st.energy_budget
        if E is not None:
            o[rows, 5 + _NH] = np.maximum(E - self.energy[rows], 0.0) / E

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step every episode under ``actions`` (n, 2; clipped and, with a budget, scaled in
        place: they are the applied actions afterwards); returns (rewards, terminated)."""
        pl = self.plant
        enforce_budget(actions, self.energy, self.st.energy_budget, self.st.horizon)
        pl.step(actions)
        iso = self.isolator
        iso.step(pl.u[:, 0], pl.u[:, 1])
        b = iso.observe(pl.obs[:, :2])
        self.k += 1
        st = self.st
        r = np.empty(self.n)
        _finish(
            b, iso.decisions, self._truth, pl.rewards, self.k, st.horizon, st.info_weight,
            st.correct_reward, st.shaping_gamma or 0.0, self._h, self._phi, pl.obs,
            self.energy, st.energy_budget or 0.0, self.obs, r,
        )  # fmt: skip
        return r, self.k >= st.horizon

    def truth_index(self) -> np.ndarray:
        """Index into HYPOTHESES of every episode's true scenario (-1 if not a hypothesis)."""
        return self._truth.copy()

    def info_one(self, i: int) -> dict[str, Any]:
        """Episode i's info: :meth:`PlantBatch.info_one`'s ground truth (the same keys and
        values, built here in one dict: this runs every step of the single env), then the
        isolator's state and the energy so far."""
        pl = self.plant
        st = pl.stepper
        iso = self.isolator
        e = pl.eff[i].tolist()
        j = int(iso.isolated[i])
        det, on, iso_k = (
            int(iso.detection_step[i]),
            int(iso.onset_step[i]),
            int(iso.isolation_step[i]),
        )
        dt = float(self.cfg.dt)  # int * float as numpy's int64 * float64 (exact conversion), faster
        return {
            "t": int(st.k[i]) * dt,
            "state": st.state[i].copy(),
            "cL": e[0],
            "Fc": e[1],
            "Fs": e[2],
            "sigma2": e[3],
            "valve_gain": e[4],
            "valve_bias": e[5],
            "supply_gain": e[6],
            "supply_bias": e[7],
            "fault_active": pl.active_kinds[i].copy(),
            "labels": pl.labels[i],
            "faults": pl.active_faults[i],
            "scenario": pl.kind[i],
            "plant": pl.plant_info(i),
            "belief": iso.belief[i].copy(),
            "hypotheses": HYPOTHESES,
            "true_hypothesis": pl.kind[i],
            "decision": HYPOTHESES[iso.decision(i)],
            "detected": bool(iso.detected[i]),
            "detection_step": None if det < 0 else det,
            "onset_estimate": None if on < 0 else on * dt,
            "isolated": None if j < 0 else HYPOTHESES[j],
            "isolation_step": None if iso_k < 0 else iso_k,
            "energy": float(self.energy[i]),
        }

    def info_arrays(self) -> dict[str, Any]:
        info = self.plant.info_arrays()
        iso = self.isolator
        info.update(
            belief=iso.belief.copy(),
            true_hypothesis=self.truth_index(),
            decision=iso.decisions,
            detected=iso.detected.copy(),
            detection_step=iso.detection_step.copy(),
            onset_estimate=np.where(iso.onset_step >= 0, iso.onset_step * self.cfg.dt, np.nan),
            isolated=iso.isolated.copy(),
            isolation_step=iso.isolation_step.copy(),
            energy=self.energy.copy(),
        )
        return info
