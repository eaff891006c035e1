"""The paper's recursive cumulative GLRT with adaptive threshold and reversion (Eq. 41).

Eq. (41) as printed uses ``g_k`` for two quantities (the adaptive threshold and the
cumulative sum); it is read as

.. math::
    e_k = x_k - \\gamma_{k-1},\\quad
    \\gamma_k = x_k - \\mathrm{sign}(e_k)\\min(|e_k|, \\Delta),\\quad
    g_k = \\min(h, \\max(0, g_{k-1} + e_k)),

with :math:`\\gamma_{-1} = \\gamma_0` and :math:`g_{-1} = 0`. The threshold
:math:`\\gamma` follows the GLRT statistic :math:`x` inside a dead band of
half-width :math:`\\Delta`, and :math:`g` is a CUSUM of :math:`x - \\gamma`
clipped to :math:`[0, h]`. A two-threshold (hysteresis) alarm rises when
:math:`g > h_1` and falls when :math:`g < h_2` (default :math:`h_1/2`), so the
disappearance of a fault is detected too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _adaptive_kernels, _kernels  # noqa: F401  (_kernels salts numba's cache stamps before any kernel runs)
from ._checks import as_sample, as_signal, finite, positive, threshold
from .base import Detector
from .glrt import DEFAULT_VAR_FLOOR
from .windowed import WindowedGLRT, WindowParams, WindowState, window_params

# numba dispatchers take the kernels' positional arguments; typed loosely for mypy
_k: Any = _adaptive_kernels

__all__ = ["AdaptiveGLRT", "HysteresisAlarm", "adaptive_cusum"]


def _check_eq41(delta: Any, h: Any, gamma0: Any) -> tuple[float, float, float]:
    return (
        positive(delta, "delta"),
        positive(h, "h"),
        finite(gamma0, "gamma0"),
    )


class _Eq41Params(NamedTuple):
    delta: float
    h: float
    h1: float
    h2: float


def _check_h1h2(h1: Any, h2: Any) -> tuple[float, float]:
    a = threshold(h1, "h1")
    b = a / 2.0 if h2 is None else positive(h2, "h2", allow_zero=True)
    if b > a and a != float("inf"):
        raise ValueError(f"h2 (falling threshold) must not exceed h1 = {a}, got {b}")
    return a, b


def adaptive_cusum(
    statistic: ArrayLike, *, delta: float = 50.0, h: float = 90.0, gamma0: float = 30.0
) -> NDArray:
    """Eq. (41) on a given statistic sequence; returns g per sample.

    Parameters
    ----------
    statistic : array_like, shape (samples,) or (runs, samples)
        The test statistic x_k (e.g. Eq. 40 per sample), dimensionless.
    delta : float
        Dead-band half-width Delta of the adaptive threshold (> 0).
    h : float
        Upper bound of g (> 0).
    gamma0 : float
        Initial threshold.

    Returns
    -------
    ndarray
        g_k, shaped like ``statistic`` (each row of a 2-D input independently).
    """
    x = as_signal(statistic, "statistic")
    d, hh, g0 = _check_eq41(delta, h, gamma0)
    if x.ndim == 1:
        return _k.adaptive_cusum_kernel(x, d, hh, g0)
    return np.stack([_k.adaptive_cusum_kernel(row, d, hh, g0) for row in x])


class _HysteresisParams(NamedTuple):
    h1: float
    h2: float


@dataclass(slots=True)
class _HysteresisState:
    params: _HysteresisParams
    st: NDArray


class HysteresisAlarm(Detector):
    """Two-threshold alarm on a statistic stream: rises above h1, falls below h2.

    ``update(g)`` returns ``g`` itself; ``alarm`` switches on when g > h1 and
    off when g < h2 (default h1/2), and holds its state in between.

    Parameters
    ----------
    h1 : float
        Rising threshold (> 0; ``inf`` never alarms).
    h2 : float, optional
        Falling threshold, 0 <= h2 <= h1; default h1 / 2.
    """

    threshold_param = "h1"
    threshold_crossing = True

    def __init__(self, h1: float = 30.0, h2: float | None = None) -> None:
        self.h1 = h1
        self.h2 = h2

    def init_state(self) -> _HysteresisState:
        p = _HysteresisParams(*_check_h1h2(self.h1, self.h2))
        return _HysteresisState(p, np.array([0.0, p.h1, p.h2]))

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _k.hysteresis_process(x, state.st, *state.params, alarm)
        return x.copy(), alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        return v, _k.hysteresis_update(v, state.st)

    def update(self, x: float) -> float:
        """Feed one statistic value; return it (the alarm state follows the thresholds)."""
        v = x if type(x) is float else as_sample(x)
        if v - v != 0.0:  # NaN or inf
            as_sample(v)
        st = self._state
        if st is None:
            st = self.reset()._state
        self._alarm_now = _k.hysteresis_update(v, st.st)
        return v


@dataclass(slots=True)
class _AdaptiveState:
    """The feeding windowed GLRT's state, Eq. (41)'s parameters and ``[gamma, g, alarm]``."""

    window: WindowState
    eq41: _Eq41Params
    ad: NDArray
    args: tuple[Any, ...]
    #: ``adaptive_update``'s arguments after the sample: the arrays, then the scalars packed
    #: in one array (fewer arguments make a cheaper call from Python)
    fast: tuple[Any, ...]

    @classmethod
    def fresh(cls, win: WindowParams, eq41: _Eq41Params, gamma0: float) -> _AdaptiveState:
        w = WindowState.fresh(win)
        ad = np.array([gamma0, 0.0, 0.0])
        args = (*w.args[:5], ad, *w.args[5:], *eq41)
        return cls(w, eq41, ad, args, (*args[:6], np.array([float(v) for v in args[6:]])))


class AdaptiveGLRT(Detector):
    """Windowed GLRT (Eq. 40) -> Eq. (41) -> hysteresis alarm: the paper's Fig. 9 detector.

    The statistic is g_k of Eq. (41) (see the module docstring); the alarm is
    the hysteresis state. During the windowed GLRT's warm-up (the first
    ``window - 1`` samples) Eq. (41) is not advanced: g stays 0 and gamma
    stays gamma0. The engine lives in the streaming state, so ``update`` costs one sample
    of ``run`` plus one compiled call (about 1 us), with the same result bit for bit.

    Parameters
    ----------
    delta, h, gamma0 : float
        Eq. (41) parameters (paper: 50, 90, 30).
    h1, h2 : float
        Rising and falling alarm thresholds on g (paper: 30 and 15; h2 defaults to h1/2);
        ``h1 = inf`` never alarms (g itself is unchanged).
    window, n0_min, n0_max, mode, var_floor
        Parameters of the feeding :class:`WindowedGLRT` (default: 1200 samples,
        candidates over the whole window, as in the paper's Fig. 7).

    Attributes
    ----------
    glrt : WindowedGLRT
        A detector built from the window parameters (for inspection).

    Notes
    -----
    Parameters are validated when the streaming state is created (``reset()``, or the
    first sample after construction or ``set_params``), not by the constructor.
    """

    threshold_param = "h1"
    threshold_crossing = True

    _last_glrt: Any = None

    def __init__(
        self,
        delta: float = 50.0,
        h: float = 90.0,
        gamma0: float = 30.0,
        h1: float = 30.0,
        h2: float | None = None,
        window: int = 1200,
        n0_min: int = 2,
        n0_max: int | None = None,
        mode: str = "sliding",
        var_floor: float = DEFAULT_VAR_FLOOR,
    ) -> None:
        self.delta = delta
        self.h = h
        self.gamma0 = gamma0
        self.h1 = h1
        self.h2 = h2
        self.window = window
        self.n0_min = n0_min
        self.n0_max = n0_max
        self.mode = mode
        self.var_floor = var_floor

    @property
    def glrt(self) -> WindowedGLRT:
        """The feeding windowed GLRT's configuration (a fresh detector)."""
        return WindowedGLRT(self.window, self.n0_min, self.n0_max, self.mode, None, self.var_floor)

    def _checked_params(self) -> tuple[WindowParams, _Eq41Params, float]:
        win = window_params(self.window, self.n0_min, self.n0_max, self.mode, None, self.var_floor)
        d, hh, g0 = _check_eq41(self.delta, self.h, self.gamma0)
        h1, h2 = _check_h1h2(self.h1, self.h2)
        if hh < h1 < float("inf"):
            # g is clipped to [0, h] by Eq. (41): a rising threshold above h can never be crossed
            raise ValueError(
                f"h1 (rising threshold, {h1}) must not exceed the upper bound h = {hh}"
            )
        return win, _Eq41Params(d, hh, h1, h2), g0

    def init_state(self) -> _AdaptiveState:
        return _AdaptiveState.fresh(*self._checked_params())

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        n = x.shape[0]
        stat = np.empty(n)
        alarm = np.empty(n, dtype=np.bool_)
        glrt = np.empty(n)
        _k.adaptive_process(x, *state.args, stat, alarm, glrt)
        self._last_glrt = glrt
        return stat, alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        g, alarm, _ = _k.adaptive_sample(v, *state.args)
        return g, alarm

    def update(self, x: float) -> float:
        """Feed one sample; return g of Eq. (41) after it (one compiled call)."""
        v = x if type(x) is float else as_sample(x)
        if v - v != 0.0:  # NaN or inf
            as_sample(v)
        st = self._state
        if st is None:
            st = self.reset()._state
        g = _k.adaptive_update(v, *st.fast)
        self._alarm_now = st.ad[2] != 0.0
        return g

    def run_with_glrt(self, x: ArrayLike) -> tuple[Any, NDArray]:
        """Like ``run`` for a 1-D stream, also returning the Eq. (40) statistic per sample."""
        arr = as_signal(x, allow_2d=False)
        res = self.run(arr)
        glrt, self._last_glrt = self._last_glrt, None
        return res, glrt
