"""Many NHMSActiveDiagnosis-v0 episodes at once, for benchmarks and statistical tests.

:func:`run_episodes` steps a batch of episodes in lockstep through the env's own engine (the
plants and the isolators of all episodes in one stepper call each per sample), so episode i
is exactly ``run_episode(NHMSActiveDiagnosisEnv(**env_kwargs), policy, seeds[i])``.

Every action is checked: a policy whose ``act`` raises, or returns anything but two finite
numbers, stops the run with a :class:`PolicyError` (a ``ValueError``) that names the policy,
the episode's seed and the step. ``energy_budget=E`` keeps every episode within E (mean
0.5 ||a||^2 over the horizon) by the env's rule: an action that would overspend is scaled
down to what is left, then zero (the env applies the same rule when it takes
``energy_budget`` itself).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from .._validate import positive_integer, real_number
from ._budget import EnergyBudget
from .active_diagnosis import build_active
from .fault_sampler import HYPOTHESES
from .policies import Policy

__all__ = ["EpisodeBatch", "PolicyError", "run_episodes"]


class PolicyError(ValueError):
    """A policy raised, or returned an action that is not two finite numbers."""


@dataclass(frozen=True)
class EpisodeBatch:
    """Outcome of :func:`run_episodes`, one entry per episode.

    Attributes
    ----------
    seeds : ndarray of int
    truth, decision : ndarray of int
        Index into :data:`HYPOTHESES` of the true scenario and of the final decision.
    belief : ndarray, shape (episodes, 7)
        Final belief.
    detection_step, isolation_step, isolated, onset_step : ndarray of int
        -1 where there was none; ``onset_step`` is the true onset sample (-1: no fault).
    energy : ndarray
        Mean per-step 0.5 ||a||^2 of the applied (clipped) perturbation.
    returns : ndarray
        Episode return.
    """

    seeds: np.ndarray
    truth: np.ndarray
    decision: np.ndarray
    belief: np.ndarray
    detection_step: np.ndarray
    isolation_step: np.ndarray
    isolated: np.ndarray
    onset_step: np.ndarray
    energy: np.ndarray
    returns: np.ndarray

    @property
    def correct(self) -> np.ndarray:
        """Final decision equals the truth."""
        return np.asarray(self.decision == self.truth)

    @property
    def confidence(self) -> np.ndarray:
        """Belief of the final decision."""
        return np.asarray(self.belief[np.arange(self.truth.size), self.decision])

    def to_frame(self) -> Any:
        import pandas as pd

        return pd.DataFrame(
            {
                "seed": self.seeds,
                "truth": [HYPOTHESES[i] for i in self.truth],
                "decision": [HYPOTHESES[i] for i in self.decision],
                "correct": self.correct,
                "confidence": self.confidence,
                "detection_step": self.detection_step,
                "isolation_step": self.isolation_step,
                "isolated": [HYPOTHESES[i] if i >= 0 else "" for i in self.isolated],
                "onset_step": self.onset_step,
                "energy": self.energy,
                "return": self.returns,
            }
        )

    def summary(self) -> str:
        n = self.truth.size
        return (
            f"{n} episodes: accuracy {self.correct.mean():.3f}, mean confidence "
            f"{self.confidence.mean():.3f}, energy {self.energy.mean():.4g}"
        )


def _onset_step(faults: tuple, dt: float) -> int:
    if not faults:
        return -1
    return round(min(f.start for f in faults) / dt)


def run_episodes(
    env_kwargs: Mapping[str, Any],
    policy: Policy,
    seeds: Sequence[int],
    *,
    batch: int = 256,
    energy_budget: float | None = None,
    name: str | None = None,
) -> EpisodeBatch:
    """Run one episode per seed with ``policy`` (copied per episode, ``reset(seed)``).

    Parameters
    ----------
    env_kwargs : mapping
        Arguments of :class:`NHMSActiveDiagnosisEnv`.
    policy : Policy
        Perturbation policy; each episode gets a deep copy reset with its seed.
    seeds : sequence of int
        Episode seeds (as ``env.reset(seed=s)``).
    batch : int
        Episodes stepped together.
    energy_budget : float, optional
        Keep every episode within this energy (see the module docstring); None: no cap.
    name : str, optional
        The policy's name in error messages (default its class name).

    Raises
    ------
    PolicyError
        If the policy raises or returns an action that is not two finite numbers.
    """
    seeds = _check_run_args(seeds, batch)
    if energy_budget is not None and real_number("energy_budget", energy_budget) < 0:
        raise ValueError(f"energy_budget must be >= 0 (mean 0.5 ||a||^2), got {energy_budget!r}")
    label = type(policy).__name__ if name is None else name
    parts = [
        _run_chunk(env_kwargs, policy, seeds[i : i + batch], budget=energy_budget, name=label)
        for i in range(0, len(seeds), batch)
    ]
    return _concat(parts)


def _check_run_args(seeds: Sequence[int], batch: int) -> list[int]:
    out = [int(s) for s in seeds]
    if not out:
        raise ValueError("seeds must hold at least one episode seed")
    positive_integer("batch", batch)
    return out


def _concat(parts: Sequence[EpisodeBatch]) -> EpisodeBatch:
    return EpisodeBatch(
        **{k: np.concatenate([getattr(p, k) for p in parts]) for k in EpisodeBatch.__annotations__}
    )


def _run_chunk(
    env_kwargs: Mapping[str, Any],
    policy: Policy,
    seeds: list[int],
    on_step: Callable[[int, Any], None] | None = None,
    *,
    budget: float | None = None,
    name: str = "policy",
) -> EpisodeBatch:
    """Run ``seeds`` in lockstep; ``on_step(k, core)`` sees the engine once the isolator has
    scored sample k (0 at the reset, k + 1 after step k)."""
    n = len(seeds)
    cfg, st, core, _ = build_active(n, dict(env_kwargs))
    rngs = [seeding.np_random(s)[0] for s in seeds]
    core.reset(np.arange(n), rngs)
    if on_step is not None:
        on_step(0, core)
    pols = [copy.deepcopy(policy) for _ in range(n)]
    for p, s in zip(pols, seeds, strict=True):
        if callable(getattr(p, "reset", None)):
            _call(name, s, "reset", p.reset, s)
    caps = [None if budget is None else EnergyBudget(budget, st.horizon) for _ in range(n)]
    total = np.zeros(n)
    energy = np.zeros(n)
    a = np.zeros((n, 2))
    for k in range(st.horizon):
        obs = core.obs
        for i, p in enumerate(pols):
            a[i] = _action(name, seeds[i], k, _call(name, seeds[i], k, p.act, obs[i], k))
        np.clip(a, -1.0, 1.0, out=a)
        for i, cap in enumerate(caps):
            if cap is not None:
                a[i] = cap.take(a[i], k)
        energy += 0.5 * (a * a).sum(axis=1)
        r, _ = core.step(a)
        total += r
        if on_step is not None:
            on_step(k + 1, core)
    iso = core.isolator
    return EpisodeBatch(
        seeds=np.array(seeds),
        truth=core.truth_index(),
        decision=iso.decisions.copy(),
        belief=iso.belief.copy(),
        detection_step=iso.detection_step.copy(),
        isolation_step=iso.isolation_step.copy(),
        isolated=iso.isolated.copy(),
        onset_step=np.array([_onset_step(f, cfg.dt) for f in core.plant.faults]),
        energy=energy / st.horizon,
        returns=total,
    )


def _call(name: str, seed: int, where: int | str, fn: Callable[..., Any], *args: Any) -> Any:
    try:
        return fn(*args)
    except Exception as exc:
        at = where if isinstance(where, str) else f"act at step {where}"
        text = " ".join(str(exc).split())[:300]
        raise PolicyError(
            f"policy {name!r} raised {type(exc).__name__} in {at} of the episode with seed "
            f"{seed}: {text}"
        ) from None


def _action(name: str, seed: int, k: int, value: Any) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        a = np.full(0, np.nan)
    if a.shape != (2,) or not np.isfinite(a).all():
        shown = " ".join(repr(value).split())[:80]
        raise PolicyError(
            f"policy {name!r} returned {shown} at step {k} of the episode with seed {seed}; "
            "an action must be two finite numbers (valve, supply), shape (2,)"
        )
    return a
