"""The per-episode energy budget a policy (or a runner) keeps by itself.

Energy is the unit of the env's ``energy_budget``: mean 0.5 ||a||^2 of the normalised action
over the horizon. A budget ``E`` over ``horizon`` steps allows a running sum of
``E * max(k + 1, horizon)`` after step ``k`` (so an episode longer than the horizon may spend
``E`` per extra step). An action that would overspend is scaled down to what is left, then
the actions are zero: the rule the env applies with ``energy_budget``.
"""

from __future__ import annotations

import math

import numpy as np

#: Relative slack for rounding: a sum of 1000 float steps can exceed its exact value by ~1e-13.
SLACK = 1e-10


class EnergyBudget:
    """Running energy of one episode, capped at ``energy`` per step over ``horizon`` steps."""

    def __init__(self, energy: float, horizon: int) -> None:
        self.energy = float(energy)
        self.horizon = int(horizon)
        self.spent = 0.0

    def reset(self) -> None:
        """Start a new episode."""
        self.spent = 0.0

    def take(self, a: np.ndarray, k: int) -> np.ndarray:
        """``a`` (shape (2,)) scaled so that the episode stays within the budget at step ``k``."""
        need = 0.5 * float(a @ a)
        left = self.energy * max(k + 1, self.horizon) * (1.0 + SLACK) - self.spent
        if need <= left:
            self.spent += need
            return a
        if left <= 0.0 or need == 0.0:
            return np.zeros_like(a)
        self.spent += left
        return a * math.sqrt(left / need)
