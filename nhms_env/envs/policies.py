"""Baseline perturbation policies for active diagnosis and a cross-entropy-method optimiser."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "CEMResult",
    "GaussianPolicy",
    "PRBSPolicy",
    "PassivePolicy",
    "Policy",
    "SinusoidPolicy",
    "optimise_cem",
    "run_episode",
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
    """

    amplitude: float | Sequence[float] = 1.0
    frequency: float | Sequence[float] = (3.0, 2.0)
    phase: float | Sequence[float] = 0.0
    dt: float = 1e-3

    def __post_init__(self) -> None:
        self._a = _pair("amplitude", self.amplitude, 0.0, 1.0)
        self._f = _pair("frequency", self.frequency, 0.0, 0.5 / self.dt)
        self._p = _pair("phase", self.phase, -1e3, 1e3)

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.asarray(self._a * np.sin(2.0 * math.pi * self._f * (k * self.dt) + self._p))


@dataclass
class PRBSPolicy(Policy):
    """Pseudo-random binary sequence: each channel holds +-amplitude for ``period`` steps.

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
        if isinstance(self.period, bool) or not isinstance(self.period, int) or self.period < 1:
            raise ValueError(
                f"period must be a positive integer number of steps, got {self.period!r}"
            )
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
    """White Gaussian perturbation: ``a ~ N(0, std^2)`` per channel and step (clipped to
    [-1, 1] by the env), from a numpy Generator seeded by ``reset(seed)``.

    Parameters
    ----------
    std : float or (float, float)
        Standard deviation per channel (normalised units), in [0, 10].
    seed : int, optional
        Default seed of the draws; ``reset(seed)`` overrides it.
    """

    std: float | Sequence[float] = 1.0
    seed: int | None = 0

    def __post_init__(self) -> None:
        self._s = _pair("std", self.std, 0.0, 10.0)
        self.reset(self.seed)

    def reset(self, seed: int | None = None) -> None:
        s = self.seed if seed is None else seed
        # a stream apart from the env's own (the same integer seeds both)
        self._rng = np.random.default_rng(None if s is None else [int(s), 0x47415553])

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.asarray(self._s * self._rng.standard_normal(2))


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


def training_seeds(make_env: Callable[[], Any], per_hypothesis: int, start: int) -> list[int]:
    """Seeds ``start, start + 1, ...`` chosen so that every hypothesis the env's sampler draws
    appears ``per_hypothesis`` times (stratified training scenarios; a uniform draw of a few
    seeds often misses the hypotheses that only a perturbation can isolate)."""
    env = make_env()
    sampler = env.unwrapped.config.fault_sampler
    probs = sampler.probabilities or [1.0] * len(sampler.kinds)
    kinds = [k for k, p in zip(sampler.kinds, probs, strict=True) if p > 0]
    seen = dict.fromkeys(kinds, 0)
    out: list[int] = []
    for s in range(start, start + 100_000):
        if min(seen.values()) >= per_hypothesis:
            return out
        _, info = env.reset(seed=s)
        h = info["true_hypothesis"]
        if seen[h] < per_hypothesis:
            seen[h] += 1
            out.append(s)
    raise ValueError(f"no {per_hypothesis} scenarios of each of {kinds} in 100000 seeds")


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
    scenarios (:func:`training_seeds`, ``per_hypothesis`` per hypothesis, seeds from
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
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if not 1 <= elite <= population:
        raise ValueError(f"elite must be in [1, population], got {elite!r}")
    rng = np.random.default_rng(seed)
    seeds = training_seeds(make_env, per_hypothesis, 10**6 + 1000 * seed)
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
