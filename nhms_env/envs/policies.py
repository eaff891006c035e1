"""Baseline perturbation policies for active diagnosis and a cross-entropy-method optimiser.

Every policy here ends every episode of ``horizon`` steps at or below its energy budget (mean
0.5 ||a||^2 of the normalised action over the horizon, the unit of the env's
``energy_budget``), to a relative 1e-10 of rounding: not just on average.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import finite_non_negative, number, positive_integer, whole_number
from ._budget import EnergyBudget

__all__ = [
    "CEMResult",
    "GaussianPolicy",
    "PRBSPolicy",
    "PassivePolicy",
    "Policy",
    "SinusoidPolicy",
    "optimise_cem",
    "run_episode",
    "stratified_seeds",
    "training_seeds",
]


class Policy:
    """Open-loop perturbation policy: ``act(obs, k) -> action`` in [-1, 1]^2; ``reset(seed)``."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode."""

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class PassivePolicy(Policy):
    """No perturbation (passive diagnosis)."""

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.zeros(2)


def _energy(v: float) -> float:
    what = "a finite number >= 0 (mean 0.5 ||a||^2)"
    return number("energy", v, what, finite_non_negative)


#: Longest horizon a policy takes (GaussianPolicy holds an episode's draws: 160 MB at 1e7).
MAX_HORIZON = 10**7


def _horizon(v: int) -> int:
    what = "an integer number of steps in [1, 1e7]"
    return whole_number("horizon", v, what, lambda x: 1 <= x <= MAX_HORIZON)


def _pair(name: str, v: float | Sequence[float], lo: float, hi: float) -> np.ndarray:
    a = np.broadcast_to(np.asarray(v, dtype=np.float64), (2,)).copy()
    if not (np.isfinite(a).all() and (a >= lo).all() and (a <= hi).all()):
        raise ValueError(f"{name} must be one or two numbers in [{lo}, {hi}], got {v!r}")
    return a


@dataclass
class SinusoidPolicy(Policy):
    """``a_i = amplitude_i sin(2 pi frequency_i k dt + phase_i)`` on valve (0) and supply (1).

    Parameters
    ----------
    amplitude : float or (float, float)
        Normalised amplitudes in [0, 1].
    frequency : float or (float, float)
        Frequencies, Hz (< Nyquist of dt).
    phase : float or (float, float)
        Phases, rad.
    dt : float
        Env sample interval, s.
    energy : float, optional
        Energy budget, mean 0.5 ||a||^2 per step over ``horizon``; default the sinusoid's
        average power ``(amplitude_0^2 + amplitude_1^2) / 4``. Over a horizon that is not a
        whole number of half-periods a sinusoid can spend more: once the budget is spent the
        action is scaled down to what is left, then zero.
    horizon : int
        Steps the budget is spread over (the env's ``horizon``).
    """

    amplitude: float | Sequence[float] = 1.0
    frequency: float | Sequence[float] = (3.0, 2.0)
    phase: float | Sequence[float] = 0.0
    dt: float = 1e-3
    energy: float | None = None
    horizon: int = 1000

    def __post_init__(self) -> None:
        self._a = _pair("amplitude", self.amplitude, 0.0, 1.0)
        self._f = _pair("frequency", self.frequency, 0.0, 0.5 / self.dt)
        self._p = _pair("phase", self.phase, -1e3, 1e3)
        nominal = 0.25 * float(self._a @ self._a)
        budget = nominal if self.energy is None else _energy(self.energy)
        self._budget = EnergyBudget(budget, _horizon(self.horizon))

    def reset(self, seed: int | None = None) -> None:
        self._budget.reset()

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        a = self._a * np.sin(2.0 * math.pi * self._f * (k * self.dt) + self._p)
        return self._budget.take(np.asarray(a), k)


@dataclass
class PRBSPolicy(Policy):
    """Pseudo-random binary sequence: each channel holds +-amplitude for ``period`` steps.

    Every step spends exactly ``(amplitude_0^2 + amplitude_1^2) / 2``, its budget, over any
    horizon.

    Parameters
    ----------
    amplitude : float or (float, float)
        Normalised levels in [0, 1].
    period : int
        Steps per bit (>= 1).
    seed : int, optional
        Seed of the bit sequence (numpy Generator); ``reset(seed)`` overrides it.
    """

    amplitude: float | Sequence[float] = 1.0
    period: int = 50
    seed: int | None = 0

    def __post_init__(self) -> None:
        self._a = _pair("amplitude", self.amplitude, 0.0, 1.0)
        positive_integer("period", self.period, "a positive integer number of steps")
        self.reset(self.seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(self.seed if seed is None else seed)
        self._bits = np.ones(2)

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        if k % self.period == 0:
            self._bits = np.where(self._rng.random(2) < 0.5, -1.0, 1.0)
        return np.asarray(self._a * self._bits)


@dataclass
class GaussianPolicy(Policy):
    """White Gaussian perturbation of exactly its energy budget in every episode.

    At ``reset(seed)`` the policy draws ``horizon`` steps of ``N(0, std^2)`` per channel
    (numpy Generator) and scales the whole episode by one factor so that its energy, mean
    0.5 ||a||^2 over the horizon, is exactly the budget ``(std_0^2 + std_1^2) / 2``; it
    then clips the actions to [-1, 1] (which only lowers the energy). The unscaled draw
    would exceed the budget in about half the episodes (by a relative sd of about
    ``1/sqrt(horizon)``). After the horizon each step is a fresh draw, within the same
    budget per extra step.

    Parameters
    ----------
    std : float or (float, float)
        Standard deviation per channel (normalised units), in [0, 10].
    seed : int, optional
        Default seed of the draws; ``reset(seed)`` overrides it.
    horizon : int
        Steps of an episode (the env's ``horizon``).
    """

    std: float | Sequence[float] = 1.0
    seed: int | None = 0
    horizon: int = 1000

    def __post_init__(self) -> None:
        self._s = _pair("std", self.std, 0.0, 10.0)
        self._budget = EnergyBudget(0.5 * float(self._s @ self._s), _horizon(self.horizon))
        self.reset(self.seed)

    def reset(self, seed: int | None = None) -> None:
        s = self.seed if seed is None else seed
        # a stream apart from the env's own (the same integer seeds both)
        self._rng = np.random.default_rng(None if s is None else [int(s), 0x47415553])
        a = self._s * self._rng.standard_normal((self.horizon, 2))
        spent = 0.5 * float(np.einsum("ij,ij->", a, a)) / self.horizon
        if spent > 0.0:
            a *= math.sqrt(self._budget.energy / spent)
        self._episode = np.clip(a, -1.0, 1.0)
        self._budget.reset()

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        a = self._episode[k] if k < self.horizon else self._s * self._rng.standard_normal(2)
        return self._budget.take(np.array(a), k)


def run_episode(env: Any, policy: Policy, seed: int) -> dict[str, Any]:
    """Run one episode of an active-diagnosis env; returns return, energy and the final info."""
    obs, info = env.reset(seed=seed)
    policy.reset(seed)
    total = 0.0
    energy = 0.0
    k = 0
    done = False
    while not done:
        a = np.clip(policy.act(obs, k), -1.0, 1.0)
        energy += 0.5 * float(a @ a)
        obs, r, term, trunc, info = env.step(a)
        total += float(r)
        k += 1
        done = bool(term or trunc)
    return {"return": total, "energy": energy / k, "steps": k, "info": info}


@dataclass(frozen=True)
class CEMResult:
    """Outcome of :func:`optimise_cem`: the best policy, its parameters and the score history."""

    policy: SinusoidPolicy
    params: np.ndarray
    history: np.ndarray
    seeds: tuple[int, ...] = ()


def _decode(x: np.ndarray, dt: float) -> SinusoidPolicy:
    amp = np.clip(x[:2], 0.0, 1.0)
    freq = np.exp(np.clip(x[2:4], math.log(0.2), math.log(0.45 / dt)))
    return SinusoidPolicy(tuple(amp), tuple(freq), 0.0, dt)


def stratified_seeds(
    source: Any, per_hypothesis: int, start: int = 0, *, dt: float = 1e-3
) -> list[int]:
    """Seeds ``start, start + 1, ...`` chosen so that every hypothesis the fault sampler draws
    appears ``per_hypothesis`` times, in seed order (stratified scenarios: a uniform draw of a
    few seeds often misses the hypotheses that only a perturbation can isolate).

    Parameters
    ----------
    source : FaultSampler or callable
        The sampler (its first draw after seeding, as in the env's reset), or a function
        returning an env whose ``reset(seed=s)`` reports ``info["true_hypothesis"]``.
    per_hypothesis : int
        Episodes of each hypothesis (>= 1).
    start : int
        First seed tried.
    dt : float
        Env sample interval, s (with a sampler).

    Raises
    ------
    ValueError
        If ``per_hypothesis`` is not a positive integer, or 100000 seeds do not cover every
        hypothesis.
    """
    from .fault_sampler import FaultSampler

    positive_integer("per_hypothesis", per_hypothesis)
    if isinstance(source, FaultSampler):
        sampler, env = source, None
    elif callable(source):
        env = source()
        sampler = env.unwrapped.config.fault_sampler
    else:
        raise ValueError(f"source must be a FaultSampler or an env factory, got {source!r}")
    probs = sampler.probabilities or [1.0] * len(sampler.kinds)
    kinds = [k for k, p in zip(sampler.kinds, probs, strict=True) if p > 0]
    seen = dict.fromkeys(kinds, 0)
    out: list[int] = []
    for s in range(start, start + 100_000):
        if min(seen.values()) >= per_hypothesis:
            return out
        h = _hypothesis(sampler, env, s, dt)
        if seen[h] < per_hypothesis:
            seen[h] += 1
            out.append(s)
    raise ValueError(f"no {per_hypothesis} scenarios of each of {kinds} in 100000 seeds")


def _hypothesis(sampler: Any, env: Any, seed: int, dt: float) -> str:
    if env is not None:
        return str(env.reset(seed=seed)[1]["true_hypothesis"])
    from gymnasium.utils import seeding

    return str(sampler.sample(seeding.np_random(seed)[0], dt)[0])


#: The name an earlier release gave :func:`stratified_seeds` (kept for existing code).
training_seeds = stratified_seeds


def optimise_cem(
    make_env: Callable[[], Any],
    *,
    iterations: int = 5,
    population: int = 8,
    elite: int = 3,
    per_hypothesis: int = 1,
    seed: int = 0,
    dt: float = 1e-3,
) -> CEMResult:
    """Cross-entropy method over a two-tone sinusoid perturbation (numpy only).

    Parameters ``x = (amp_valve, amp_supply, log f_valve, log f_supply)`` (amplitudes
    normalised to [0, 1], frequencies in Hz); the env's return carries the energy penalty.
    Every candidate is scored by its mean episode return on the same stratified training
    scenarios (:func:`stratified_seeds`, ``per_hypothesis`` per hypothesis, seeds from
    ``10**6 + 1000 seed``, disjoint from the benchmark's evaluation seeds), so candidates
    are compared under common random numbers.

    Returns
    -------
    CEMResult
        ``history`` holds (iteration, best score, mean elite score) rows; ``seeds`` the
        training seeds.
    """
    for name, v in (
        ("iterations", iterations),
        ("population", population),
        ("per_hypothesis", per_hypothesis),
    ):
        positive_integer(name, v)
    if not 1 <= elite <= population:
        raise ValueError(f"elite must be in [1, population], got {elite!r}")
    rng = np.random.default_rng(seed)
    seeds = stratified_seeds(make_env, per_hypothesis, 10**6 + 1000 * seed)
    mean = np.array([0.6, 0.6, math.log(4.0), math.log(4.0)])
    std = np.array([0.3, 0.3, 0.7, 0.7])
    env = make_env()
    best_x, best_s = mean.copy(), -np.inf
    hist = []
    for it in range(iterations):
        xs = mean + std * rng.standard_normal((population, mean.size))
        scores = np.empty(population)
        for j, x in enumerate(xs):
            pol = _decode(x, dt)
            scores[j] = np.mean([float(run_episode(env, pol, s)["return"]) for s in seeds])
        order = np.argsort(scores)[::-1][:elite]
        mean = xs[order].mean(axis=0)
        std = xs[order].std(axis=0) + 0.05
        if scores[order[0]] > best_s:
            best_s, best_x = float(scores[order[0]]), xs[order[0]].copy()
        hist.append((it, best_s, float(scores[order].mean())))
    return CEMResult(_decode(best_x, dt), best_x, np.array(hist), tuple(seeds))
