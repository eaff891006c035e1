"""Streaming GLRT with unknown jump time (paper Eq. 40) over a bounded window."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _windowed_kernels as _k
from ._checks import integer, positive, threshold
from .base import Detector
from .glrt import DEFAULT_VAR_FLOOR

__all__ = ["FixedThresholdGLRT", "WindowedGLRT"]

_MODES = ("sliding", "growing")


class WindowedGLRT(Detector):
    """Eq. (40) evaluated at every new sample, over recent candidate jump times.

    At sample k the candidate jump times are the samples ``k - window + 1 + n0``
    for ``n0`` in ``[n0_min, n0_max]`` (offsets into the last ``window``
    samples). MODEL_NOTES note 11 leaves open where the data start; both
    readings are offered:

    ``mode="sliding"``
        the record is the last ``window`` samples: the statistic at sample k
        equals ``glrt_scan(x[k-window+1:k+1], n0_min, n0_max).max``.
    ``mode="growing"``
        the record starts at the first sample since ``reset()``: the pre-jump
        segment also holds every older sample, kept as a running
        (count, mean, squared-deviation) aggregate, so memory stays bounded by
        the window. The statistic equals ``glrt_scan(x[:k+1], n0_min + k + 1 -
        window, n0_max + k + 1 - window).max``.

    Work is O(window) per sample but vectorised: prefix and suffix statistics
    are one Chan merge per candidate of block-level and within-block
    Youngs-Cramer aggregates (see :mod:`detectors._windowed_kernels`), and
    logarithms are taken only for the few candidates whose third-order upper
    bound can beat the running maximum.
    Until ``window`` samples have been seen the statistic is 0 and there is no
    alarm (warm-up).

    Parameters
    ----------
    window : int
        Number of recent samples holding the candidate jump times (>= 4).
    n0_min, n0_max : int
        Candidate offsets, ``2 <= n0_min <= n0_max <= window - 2``;
        ``n0_max`` defaults to ``window - 2``.
    mode : {"sliding", "growing"}
    threshold : float, optional
        Alarm while the statistic exceeds it; None (default) or ``inf`` never alarms.
    var_floor : float
        Relative segment-variance floor (see :mod:`detectors.glrt`).

    Attributes
    ----------
    best_jump : int
        After a sample: the maximising jump time as a sample index counted
        from the first sample since ``reset()`` (-1 during warm-up).
    """

    threshold_param = "threshold"
    threshold_crossing = True

    def __init__(
        self,
        window: int = 1200,
        n0_min: int = 2,
        n0_max: int | None = None,
        mode: str = "sliding",
        threshold: float | None = None,
        var_floor: float = DEFAULT_VAR_FLOOR,
    ) -> None:
        self.window = window
        self.n0_min = n0_min
        self.n0_max = n0_max
        self.mode = mode
        self.threshold = threshold
        self.var_floor = var_floor
        self._validated()

    def _validated(self) -> tuple[int, int, int, bool, float, float]:
        w = integer(self.window, "window", minimum=4)
        lo = integer(self.n0_min, "n0_min")
        hi = w - 2 if self.n0_max is None else integer(self.n0_max, "n0_max")
        if not 2 <= lo <= hi <= w - 2:
            raise ValueError(
                f"the candidate range must satisfy 2 <= n0_min <= n0_max <= window - 2 = {w - 2}, "
                f"got n0_min={lo}, n0_max={hi}"
            )
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {self.mode!r}")
        thr = np.inf if self.threshold is None else threshold(self.threshold, "threshold")
        vf = positive(self.var_floor, "var_floor")
        return w, lo, hi, self.mode == "growing", vf, thr

    @property
    def n_candidates(self) -> int:
        """Number of candidate jump times evaluated per sample."""
        _, lo, hi, *_ = self._validated()
        return hi - lo + 1

    def init_state(self) -> Any:
        w = self._validated()[0]
        return {"buf": np.zeros(2 * w), "meta": np.zeros(_k.META_SIZE)}

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        w, lo, hi, growing, vf, thr = self._validated()
        n = x.shape[0]
        stat = np.empty(n)
        alarm = np.empty(n, dtype=np.bool_)
        best = np.empty(n, dtype=np.int64)
        _k.windowed_process(
            x, state["buf"], state["meta"], w, lo, hi, growing, vf, thr, stat, alarm, best
        )
        return stat, alarm

    @property
    def best_jump(self) -> int:
        """Maximising jump time after the last sample (-1 before a full window)."""
        if self._state is None:
            return -1
        meta = self._state["meta"]
        if meta[_k.BEST] < 0:
            return -1
        return int(meta[_k.N_SEEN]) - self._validated()[0] + int(meta[_k.BEST])


class FixedThresholdGLRT(WindowedGLRT):
    """The windowed GLRT of Eq. (40) against a fixed threshold (the paper's Fig. 8).

    The alarm is on exactly while the statistic exceeds ``threshold`` (the paper
    uses 100); see :func:`detectors.threshold_for_pfa` for a threshold from a
    false-alarm probability. Other parameters as :class:`WindowedGLRT`.
    """

    def __init__(
        self,
        threshold: float,
        window: int = 1200,
        n0_min: int = 2,
        n0_max: int | None = None,
        mode: str = "sliding",
        var_floor: float = DEFAULT_VAR_FLOOR,
    ) -> None:
        if threshold is None:
            raise ValueError("threshold must be a finite number, got None")
        super().__init__(window, n0_min, n0_max, mode, threshold, var_floor)
