"""The RL recipe's action parametrisation: a decision every few steps spends a pulse reserve.

A learner producing raw valve and supply commands at every step has to discover, from a few
thousand episodes, that the energy budget is best spent in one strong pulse after the fault
has started (:mod:`.pulsed`). :class:`PulseSchedule` gives it that structure and leaves the
choices to it: every ``interval`` steps it reads a decision ``(a0, a1)`` in [-1, 1]^2 for
each of ``n`` episodes and turns it into the per-step actions of the next ``interval`` steps:

- ``a0``: if ``a0 > 0``, fire a pulse now that spends what is left of the pulse reserve
  (``pulse_share`` of the episode's energy at the start), on both channels at equal
  amplitude, ``pulse_width`` steps (wider if the amplitude would exceed 1); else hold it;
- ``a1``: the PRBS carrier's amplitude for the interval, ``2**a1`` times the level that
  spends the rest of the budget evenly over the episode (bits of ``period`` steps from each
  episode's seeded Generator).

Every action passes the env's budget rule (mean 0.5 ||a||^2 over the horizon at most
``energy``: an overspending action is scaled down to what is left, then zero), applied here
so that the schedule's accounting is exact; the env's own ``energy_budget`` then changes
nothing. :func:`features` is what the learner observes (fixed scales, all in [-1, 1]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._budget import SLACK

#: Floor of a belief before its logarithm (log10 1e-6 = -6: the features' scale).
BELIEF_FLOOR = 1e-6

#: Length of :func:`features`: belief (7), scaled log-belief (7), time, budget, reserve.
FEATURES = 17


class PulseSchedule:
    """Per-step actions of ``n`` episodes from a decision every ``interval`` steps.

    Parameters
    ----------
    n : int
        Episodes stepped together.
    energy : float
        Energy budget E > 0, mean 0.5 ||a||^2 per step over ``horizon`` steps.
    horizon : int
        Episode length, steps.
    interval : int
        Steps between decisions (a divisor of ``horizon``).
    pulse_share : float
        Share of the budget in the pulse reserve, in [0, 1].
    pulse_width : int
        Narrowest pulse, steps.
    period : int
        Steps per carrier bit.
    """

    def __init__(
        self,
        n: int,
        energy: float,
        horizon: int,
        interval: int,
        *,
        pulse_share: float = 0.5,
        pulse_width: int = 5,
        period: int = 50,
        prior_pulse: int | None = None,
        prior_level: float = 0.5,
    ) -> None:
        self.n, self.energy, self.horizon, self.interval = n, float(energy), horizon, interval
        self.prior_pulse, self.prior_level = prior_pulse, float(prior_level)
        self.period, self.pulse_width = period, pulse_width
        self.reserve0 = pulse_share * self.energy * horizon  # sum of 0.5 ||a||^2 over pulses
        self.carrier0 = math.sqrt((1.0 - pulse_share) * self.energy)
        self.spent, self.reserve = np.zeros(n), np.zeros(n)
        self.fired, self.pulse_left = np.zeros(n, np.int64), np.zeros(n, np.int64)
        self.pulse_amp, self.gain = np.zeros(n), np.ones(n)
        self.bits = np.ones((n, 2))
        self.rngs = [np.random.default_rng([i, 0x5053]) for i in range(n)]
        self.reset(np.arange(n), self.rngs)

    def reset(self, rows: np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Start new episodes in ``rows``, their carrier bits drawn from ``rngs``."""
        for i, g in zip(rows, rngs, strict=True):
            self.rngs[int(i)] = g
        self.spent[rows], self.reserve[rows] = 0.0, self.reserve0
        self.fired[rows], self.pulse_left[rows] = 0, 0
        self.pulse_amp[rows], self.gain[rows] = 0.0, 1.0

    def decide(self, decision: np.ndarray, k: int) -> None:
        """Take the decisions (shape (n, 2), in [-1, 1]) made at step ``k`` for the next
        ``interval`` steps. With ``prior_pulse`` (residual mode) the decision is a correction
        added to the prior's: ``a0`` of ``+prior_level`` at the decision of step
        ``prior_pulse``, ``-prior_level`` at every other, ``a1`` of 0 (the zero correction
        is the pulsed policy: one pulse there, the carrier at its level)."""
        d = np.clip(np.asarray(decision, dtype=np.float64).reshape(self.n, 2), -1.0, 1.0)
        if self.prior_pulse is not None:
            here = self.prior_pulse // self.interval == k // self.interval
            d = d + np.array([self.prior_level if here else -self.prior_level, 0.0])
        self.gain = 2.0 ** d[:, 1]
        e = np.where(d[:, 0] > 0.0, self.reserve, 0.0)
        fire = e > 1e-12
        width = np.clip(np.ceil(e - 1e-9), self.pulse_width, self.interval).astype(np.int64)
        per_step = np.minimum(e / width, 1.0)  # 0.5 ||a||^2 with equal amplitude on both
        self.pulse_left = np.where(fire, width, 0)
        sign = np.where(self.fired % 2 == 1, -1.0, 1.0)
        self.pulse_amp = np.where(fire, sign * np.sqrt(np.maximum(per_step, 0.0)), 0.0)
        self.reserve = np.where(fire, self.reserve - per_step * width, self.reserve)
        self.fired += fire

    def actions(self, k: int) -> np.ndarray:
        """The actions of step ``k`` (shape (n, 2)), within the budget."""
        if k % self.period == 0:
            for i, g in enumerate(self.rngs):
                self.bits[i] = np.where(g.random(2) < 0.5, -1.0, 1.0)
        a = (self.carrier0 * self.gain)[:, None] * self.bits
        pulse = self.pulse_left > 0
        a[pulse] = self.pulse_amp[pulse, None]
        self.pulse_left[pulse] -= 1
        np.clip(a, -1.0, 1.0, out=a)
        need = 0.5 * (a * a).sum(axis=1)
        left = self.energy * max(k + 1, self.horizon) * (1.0 + SLACK) - self.spent
        over = need > left
        scale = np.sqrt(np.clip(left, 0.0, None) / np.where(over, need, 1.0))
        a[over] *= scale[over, None]
        self.spent += np.where(over, np.clip(left, 0.0, None), need)
        return a

    def features(self, obs: np.ndarray, k: int) -> np.ndarray:
        """What the learner sees at step ``k`` (shape (n, FEATURES), float32): the belief
        (env observation entries 4-10), log10 of the belief (floored at 1e-6) / 6, the elapsed
        fraction, and the remaining fractions of the budget and of the pulse reserve."""
        b = np.asarray(obs, dtype=np.float64)[:, 4:11]
        logb = np.log10(np.maximum(b, BELIEF_FLOOR)) / 6.0
        total = self.energy * self.horizon
        cols = [
            np.full(self.n, k / self.horizon),
            np.clip(1.0 - self.spent / total, 0.0, 1.0) if total > 0 else np.zeros(self.n),
            self.reserve / self.reserve0 if self.reserve0 > 0 else np.zeros(self.n),
        ]
        return np.column_stack([b, logb, *cols]).astype(np.float32)
