"""Streaming GLRT with unknown jump time (paper Eq. 40) over a bounded window."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import _kernels, _window_blocks, _window_stream  # noqa: F401  (_kernels salts numba's cache stamps before any kernel runs)
from ._checks import as_sample, integer, positive, threshold, window_length
from .base import Detector
from .glrt import DEFAULT_VAR_FLOOR

__all__ = ["FixedThresholdGLRT", "WindowedGLRT"]

_MODES = ("sliding", "growing")
# numba dispatchers take the kernels' positional arguments; typed loosely for mypy
_stream: Any = _window_stream
_blocks: Any = _window_blocks


class WindowParams(NamedTuple):
    """Validated parameters of a windowed GLRT (private to the package)."""

    window: int
    n0_min: int
    n0_max: int
    growing: bool
    var_floor: float
    threshold: float


def window_params(
    window: Any, n0_min: Any, n0_max: Any, mode: Any, thr: Any, var_floor: Any
) -> WindowParams:
    """Validate the windowed GLRT's parameters; ValueError naming the first bad one."""
    w = window_length(window, minimum=4)
    lo = integer(n0_min, "n0_min")
    hi = w - 2 if n0_max is None else integer(n0_max, "n0_max")
    if not 2 <= lo <= hi <= w - 2:
        raise ValueError(
            f"the candidate range must satisfy 2 <= n0_min <= n0_max <= window - 2 = {w - 2}, "
            f"got n0_min={lo}, n0_max={hi}"
        )
    if not isinstance(mode, str) or mode not in _MODES:
        raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
    t = np.inf if thr is None else threshold(thr, "threshold")
    return WindowParams(w, lo, hi, mode == "growing", positive(var_floor, "var_floor"), t)


@dataclass(slots=True)
class WindowState:
    """Streaming state of a windowed GLRT: its parameters and engine arrays (private).

    The arrays (see :mod:`detectors._window_blocks`) are O(window) and persist between
    calls, so ``update`` costs one sample of ``run`` plus one compiled call from Python
    (about 1 us). ``args`` are the compiled step's arguments after the sample (built once:
    they are the same objects every call).
    """

    params: WindowParams
    raw: NDArray
    meta: NDArray
    scr: NDArray
    blk: NDArray
    tab: NDArray
    args: tuple[Any, ...]
    #: ``_window_stream.update``'s arguments: the arrays, then the scalars in one array
    fast: tuple[Any, ...]

    @classmethod
    def fresh(cls, params: WindowParams) -> WindowState:
        raw, meta, scr, blk, tab = _blocks.new_stream(params.window)
        p = params
        args = (raw, meta, scr, blk, tab, p.window, p.n0_min, p.n0_max, p.growing, p.var_floor)
        packed = np.array([float(p.window), p.n0_min, p.n0_max, float(p.growing), p.var_floor])
        return cls(params, raw, meta, scr, blk, tab, args, (raw, meta, scr, blk, tab, packed))

    @property
    def nbytes(self) -> int:
        """Memory held by the arrays [bytes]."""
        return sum(a.nbytes for a in (self.raw, self.meta, self.scr, self.blk, self.tab))


class WindowedGLRT(Detector):
    """Eq. (40) evaluated at every new sample, over recent candidate jump times.

    At sample k the candidate jump times are the samples ``k - window + 1 + n0``
    for ``n0`` in ``[n0_min, n0_max]`` (offsets into the last ``window``
    samples). The paper leaves open where the data of Eq. (40) start at a given sample;
    both readings are offered:

    ``mode="sliding"``
        the record is the last ``window`` samples: the statistic at sample k
        equals ``glrt_scan(x[k-window+1:k+1], n0_min, n0_max).max``.
    ``mode="growing"``
        the record starts at the first sample since ``reset()``: the pre-jump
        segment also holds every older sample, kept as a running
        (count, mean, squared-deviation) aggregate, so memory stays bounded by
        the window. The statistic equals ``glrt_scan(x[:k+1], n0_min + k + 1 -
        window, n0_max + k + 1 - window).max``.

    Work is O(window) per sample but vectorised: prefix and suffix statistics are one
    Chan merge per candidate of block-level and within-block Youngs-Cramer aggregates
    (see :mod:`detectors._window_eval`), and logarithms are taken only for the few
    candidates whose third-order upper bound can beat the running maximum. The engine
    lives in the streaming state, so ``update`` costs one sample of ``run`` plus one
    compiled call (about 1 us, benchmarks/bench_detectors.py),
    and ``update``, ``run`` and any chunking give the same statistic bit for bit.
    Samples enter scaled by a power of two that follows the data (exact, see
    :mod:`detectors._window_blocks`), so any finite stream, at any scale, gives the
    statistic of ``glrt_scan`` of the same samples.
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

    Notes
    -----
    Parameters are validated when the streaming state is created (``reset()``, or the
    first sample after construction or ``set_params``), not by the constructor.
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

    def _checked_params(self) -> WindowParams:
        return window_params(
            self.window, self.n0_min, self.n0_max, self.mode, self.threshold, self.var_floor
        )

    @property
    def n_candidates(self) -> int:
        """Number of candidate jump times evaluated per sample."""
        p = self._checked_params()
        return p.n0_max - p.n0_min + 1

    def init_state(self) -> WindowState:
        return WindowState.fresh(self._checked_params())

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        n = x.shape[0]
        stat = np.empty(n)
        alarm = np.empty(n, dtype=np.bool_)
        _stream.windowed_process(x, *state.args, state.params.threshold, stat, alarm)
        return stat, alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        s, _ = _stream.step(v, *state.args)
        return s, s > state.params.threshold

    def update(self, x: float) -> float:
        """Feed one sample; return the statistic after it (one compiled call)."""
        v = x if type(x) is float else as_sample(x)
        if v - v != 0.0:  # NaN or inf
            as_sample(v)
        st = self._state
        if st is None:
            st = self.reset()._state
        s = _stream.update(v, *st.fast)
        self._alarm_now = s > st.params.threshold
        return s

    @property
    def best_jump(self) -> int:
        """Maximising jump time after the last sample (-1 before a full window)."""
        st = self._state
        if st is None:
            return -1
        best = int(st.meta[_window_blocks.BEST])
        if best < 0:
            return -1
        return int(st.meta[_window_blocks.N_SEEN]) - st.params.window + best


class FixedThresholdGLRT(WindowedGLRT):
    """The windowed GLRT of Eq. (40) against a fixed threshold (the paper's Fig. 8).

    The alarm is on exactly while the statistic exceeds ``threshold`` (the paper
    uses 100); see :func:`detectors.threshold_for_pfa` for a threshold from a
    false-alarm probability. Other parameters as :class:`WindowedGLRT`; ``threshold``
    is required (a positive number, or ``inf`` to never alarm).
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
        self.threshold = threshold
        self.window = window
        self.n0_min = n0_min
        self.n0_max = n0_max
        self.mode = mode
        self.var_floor = var_floor

    def _checked_params(self) -> WindowParams:
        if self.threshold is None:
            raise ValueError(
                "threshold must be a positive number or inf (never alarm), got None; "
                "use WindowedGLRT for a detector without a threshold"
            )
        return super()._checked_params()
