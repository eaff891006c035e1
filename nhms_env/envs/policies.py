"""Baseline perturbation policies for active diagnosis and a cross-entropy-method optimiser."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "CEMResult",
    "PRBSPolicy",
    "PassivePolicy",
    "Policy",
    "SinusoidPolicy",
    "optimise_cem",
    "run_episode",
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


def run_episode(env: object, policy: Policy, seed: int) -> dict[str, object]:
    """Run one episode of an active-diagnosis env; returns return, energy and the final info."""
    obs, info = env.reset(seed=seed)  # type: ignore[attr-defined]
    policy.reset(seed)
    total = 0.0
    energy = 0.0
    k = 0
    done = False
    while not done:
        a = np.clip(policy.act(obs, k), -1.0, 1.0)
        energy += 0.5 * float(a @ a)
        obs, r, term, trunc, info = env.step(a)  # type: ignore[attr-defined]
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


def _decode(x: np.ndarray, dt: float) -> SinusoidPolicy:
    amp = np.clip(x[:2], 0.0, 1.0)
    freq = np.exp(np.clip(x[2:4], math.log(0.2), math.log(0.45 / dt)))
    return SinusoidPolicy(tuple(amp), tuple(freq), (0.0, float(x[4])), dt)


def optimise_cem(
    make_env: Callable[[], object],
    *,
    iterations: int = 4,
    population: int = 12,
    elite: int = 3,
    episodes: int = 4,
    seed: int = 0,
    dt: float = 1e-3,
) -> CEMResult:
    """Cross-entropy method over a two-tone sinusoid perturbation (numpy only).

    Parameters ``x = (amp_valve, amp_supply, log f_valve, log f_supply, phase_supply)``;
    each candidate is scored by its mean episode return over ``episodes`` training scenarios
    (seeds ``10**6 + seed + j``, disjoint from the benchmark's evaluation seeds).

    Returns
    -------
    CEMResult
        ``history`` holds (iteration, best score, mean elite score) rows.
    """
    for name, v in (("iterations", iterations), ("population", population), ("episodes", episodes)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if not 1 <= elite <= population:
        raise ValueError(f"elite must be in [1, population], got {elite!r}")
    rng = np.random.default_rng(seed)
    mean = np.array([0.5, 0.5, math.log(5.0), math.log(5.0), 0.0])
    std = np.array([0.3, 0.3, 1.0, 1.0, 1.5])
    env = make_env()
    best_x, best_s = mean.copy(), -np.inf
    hist = []
    for it in range(iterations):
        xs = mean + std * rng.standard_normal((population, mean.size))
        scores = np.empty(population)
        for j, x in enumerate(xs):
            pol = _decode(x, dt)
            scores[j] = np.mean(
                [float(run_episode(env, pol, 10**6 + seed + e)["return"]) for e in range(episodes)]  # type: ignore[arg-type]
            )
        order = np.argsort(scores)[::-1][:elite]
        mean = xs[order].mean(axis=0)
        std = xs[order].std(axis=0) + 0.05
        if scores[order[0]] > best_s:
            best_s, best_x = float(scores[order[0]]), xs[order[0]].copy()
        hist.append((it, best_s, float(scores[order].mean())))
    return CEMResult(_decode(best_x, dt), best_x, np.array(hist))
