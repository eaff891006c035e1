"""Third-party detectors for the Monte Carlo benchmark's tests (importable by workers).

Not a test module: spawned worker processes, the ``nhms`` subprocess and a Dask cluster
process import it by name (``mc_plugins:Shewhart``), so it holds no pytest code.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from detectors import DetectionResult, Detector


class Shewhart(Detector):
    """Alarm while |x| > h; the statistic |x| does not depend on h."""

    threshold_param: ClassVar[str | None] = "h"
    threshold_crossing = True

    def __init__(self, h: float = 3.0) -> None:
        self.h = h

    def init_state(self) -> Any:
        return None

    def process(self, x: np.ndarray, state: Any) -> tuple[np.ndarray, np.ndarray]:
        return np.abs(x), np.abs(x) > self.h


class ShewhartPerThreshold(Shewhart):
    """The same detector, not claiming threshold_crossing: run once per grid threshold."""

    threshold_crossing = False


class NoThreshold(Shewhart):
    """A detector that names no threshold parameter."""

    threshold_param = None


class WithInControl(Detector):
    """Records what it is given: its input and its mu0/sigma parameters."""

    threshold_param = "h"
    threshold_crossing = True
    seen: ClassVar[list[tuple[float, float, np.ndarray]]] = []

    def __init__(self, h: float = 3.0, mu0: float = 0.0, sigma: float = 1.0) -> None:
        self.h = h
        self.mu0 = mu0
        self.sigma = sigma

    def init_state(self) -> Any:
        return None

    def process(self, x: np.ndarray, state: Any) -> tuple[np.ndarray, np.ndarray]:
        WithInControl.seen.append((self.mu0, self.sigma, x.copy()))
        z = np.abs(x - self.mu0) / self.sigma
        return z, z > self.h


class DuckShewhart:
    """Shewhart without subclassing Detector: only the protocol and the contract attributes."""

    threshold_param = "h"
    threshold_crossing = True
    restarts = False

    def __init__(self, h: float = 3.0) -> None:
        self.h = h
        self.alarm = False

    def update(self, x: float) -> float:
        self.alarm = abs(x) > self.h
        return abs(x)

    def reset(self) -> DuckShewhart:
        self.alarm = False
        return self

    def run(self, x: Any) -> DetectionResult:
        s = np.abs(np.asarray(x, dtype=float))
        return DetectionResult(s, s > self.h, False)


_PASSES = 0


class Gate(Shewhart):
    """Shewhart that stops its worker after some passes (set by ``NHMS_MC_GATE``).

    ``NHMS_MC_GATE="MODE:DIR:K"``: after ``K`` passes in this process, unless ``DIR/open``
    exists, touch ``DIR/reached`` and then either block (``block``, for a Dask worker the
    test kills with its cluster) or kill this process (``kill``, a dying local worker).
    """

    def process(self, x: np.ndarray, state: Any) -> tuple[np.ndarray, np.ndarray]:
        global _PASSES
        gate = os.environ.get("NHMS_MC_GATE")
        if gate:
            mode, where, after = gate.split(":")
            d = Path(where)
            _PASSES += 1
            if _PASSES > int(after) and not (d / "open").exists():
                (d / "reached").touch()
                if mode == "kill":
                    os.kill(os.getpid(), signal.SIGKILL)
                while not (d / "open").exists():
                    time.sleep(0.05)
        return super().process(x, state)


class Latch(Detector):
    """Alarm from the first |x| > h on, never clearing: the statistic is the running maximum
    of |x| (as River ADWIN's grid statistic is at h = inf), a level alarm without restart."""

    threshold_param: ClassVar[str | None] = "h"
    threshold_crossing = True

    def __init__(self, h: float = 3.0) -> None:
        self.h = h

    def init_state(self) -> Any:
        return np.zeros(1)

    def process(self, x: np.ndarray, state: Any) -> tuple[np.ndarray, np.ndarray]:
        stat = np.maximum.accumulate(np.maximum(np.abs(x), state[0])) if x.size else x.copy()
        if x.size:
            state[0] = stat[-1]
        return stat, stat > self.h


class RestartingLatch(Detector):
    """The running maximum of |x| since the last alarm, alarming above h and restarting.

    At h = inf it is :class:`Latch`; at a finite h it alarms exactly on the samples with
    |x| > h (after a restart the maximum starts afresh), which is how the tests check the
    benchmark's restart after a false alarm.
    """

    threshold_param: ClassVar[str | None] = "h"
    threshold_crossing = True
    restarts = True

    def __init__(self, h: float = 3.0) -> None:
        self.h = h

    def init_state(self) -> Any:
        return np.zeros(1)

    def process(self, x: np.ndarray, state: Any) -> tuple[np.ndarray, np.ndarray]:
        stat = np.empty(x.shape[0])
        alarm = np.zeros(x.shape[0], dtype=bool)
        m = float(state[0])
        for i, v in enumerate(np.abs(x).tolist()):
            m = max(m, v)
            stat[i] = m
            if m > self.h:
                alarm[i] = True
                m = 0.0
        state[0] = m
        return stat, alarm


class RestartingLatchPerThreshold(RestartingLatch):
    """The same detector, not claiming threshold_crossing: run once per grid threshold."""

    threshold_crossing = False
