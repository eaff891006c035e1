"""Third-party policies for the ``nhms active`` tests (importable by spawned workers)."""

from __future__ import annotations

import numpy as np

from nhms_env.envs import Policy


class Constant(Policy):
    """A constant valve offset at the budget (energy 0.5 a^2 = E per step)."""

    def __init__(self, energy: float) -> None:
        self.a = float(np.sqrt(2 * energy))

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.array([self.a, 0.0])


class Greedy(Policy):
    """Full amplitude on both channels: 1 per step, far above any small budget."""

    def __init__(self, energy: float) -> None:
        pass

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.ones(2)


class NaNPolicy(Policy):
    def __init__(self, energy: float) -> None:
        pass

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.array([0.0, np.nan]) if k == 3 else np.zeros(2)


class WrongShape(Policy):
    def __init__(self, energy: float) -> None:
        pass

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.zeros(3)


class Raises(Policy):
    def __init__(self, energy: float) -> None:
        pass

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        raise RuntimeError("my policy broke")


class NoEnergy(Policy):
    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        return np.zeros(2)
