"""The CUSUM family and Roberts' EWMA chart, on standardised samples z = (x - mu0) / sigma.

All of them restart their statistic after an alarm, so an alarm lasts one
sample and run lengths can be read from ``DetectionResult.alarms``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _cusum_kernels
from ._checks import as_sample, finite, integer, positive, threshold
from .base import Detector

__all__ = ["CUSUM", "EWMA", "GLRCUSUM", "VarianceCUSUM"]

# numba dispatchers take the kernels' positional arguments; typed loosely for mypy
_k: Any = _cusum_kernels


class _Scalar2State(Detector):
    """Detectors whose state is two floats and whose step is one compiled call."""

    restarts = True
    threshold_crossing = True

    _p: tuple[Any, ...] = ()

    def _params(self) -> tuple[Any, ...]:
        raise NotImplementedError

    def reset(self) -> Detector:
        # Parameters are validated and frozen for the kernels at each reset.
        self._p = self._params()
        return super().reset()

    def init_state(self) -> Any:
        return self._initial()

    def _initial(self) -> NDArray:
        return np.zeros(2)


class CUSUM(_Scalar2State):
    """Page's tabular CUSUM for a shift of the mean (Page 1954; Montgomery, Ch. 9).

    .. math::
        S^+_k = \\max(0, S^+_{k-1} + z_k - k),\\quad
        S^-_k = \\max(0, S^-_{k-1} - z_k - k),\\quad z_k = (x_k - \\mu_0)/\\sigma.

    The statistic is ``max(S+, S-)`` (``S+`` if one-sided) before the restart;
    an alarm is raised when it exceeds ``h`` and both sums restart at zero.
    See :func:`detectors.cusum_arl` for the average run lengths.

    Parameters
    ----------
    k : float
        Reference value (allowance) in sigma units, >= 0 (0.5 detects a 1-sigma shift).
    h : float
        Decision interval in sigma units, > 0.
    two_sided : bool
        Also detect downward shifts.
    mu0 : float
        In-control mean (unit of x).
    sigma : float
        In-control standard deviation (unit of x), > 0.
    """

    threshold_param = "h"

    def __init__(
        self,
        k: float = 0.5,
        h: float = 4.0,
        two_sided: bool = True,
        mu0: float = 0.0,
        sigma: float = 1.0,
    ) -> None:
        self.k = k
        self.h = h
        self.two_sided = two_sided
        self.mu0 = mu0
        self.sigma = sigma
        self._params()

    def _params(self) -> tuple[Any, ...]:
        if not isinstance(self.two_sided, bool | np.bool_):
            raise ValueError(f"two_sided must be True or False, got {self.two_sided!r}")
        return (
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            positive(self.k, "k", allow_zero=True),
            threshold(self.h, "h"),
            bool(self.two_sided),
        )

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _k.cusum_process(x, state, *self._p, stat, alarm)
        return stat, alarm

    def update(self, x: float) -> float:
        """Feed one sample; return max(S+, S-) after it (before a restart)."""
        v = float(x) if type(x) is float else as_sample(x)
        if v - v != 0.0:  # NaN or inf, without a function call on the fast path
            as_sample(v)
        if self._state is None:
            self.reset()
        st = self._state
        sp, sn, stat, alarm = _k.cusum_step(st[0], st[1], v, *self._p)
        st[0] = sp
        st[1] = sn
        self._alarm_now = alarm
        return stat


class VarianceCUSUM(_Scalar2State):
    """CUSUM of the log-likelihood ratio for a change of variance at known mean.

    With r = ``ratio`` (post-change sigma / in-control sigma) the increment is
    ``-ln r + z**2 (1 - 1/r**2) / 2`` (Page 1954; Hawkins & Olwell 1998,
    Sec. 6.2). ``ratio > 1`` detects an increase, ``ratio < 1`` a decrease;
    ``two_sided=True`` adds the side for ``1/ratio``.

    Parameters
    ----------
    ratio : float
        Post-change to in-control standard deviation, > 0 and != 1.
    h : float
        Decision interval (log-likelihood units), > 0.
    two_sided : bool
    mu0, sigma : float
        In-control mean and standard deviation (unit of x).
    """

    threshold_param = "h"

    def __init__(
        self,
        ratio: float = 1.5,
        h: float = 5.0,
        two_sided: bool = False,
        mu0: float = 0.0,
        sigma: float = 1.0,
    ) -> None:
        self.ratio = ratio
        self.h = h
        self.two_sided = two_sided
        self.mu0 = mu0
        self.sigma = sigma
        self._params()

    def _params(self) -> tuple[Any, ...]:
        r = positive(self.ratio, "ratio")
        if r == 1.0:
            raise ValueError("ratio must differ from 1 (no change of variance to detect), got 1.0")
        if not isinstance(self.two_sided, bool | np.bool_):
            raise ValueError(f"two_sided must be True or False, got {self.two_sided!r}")
        rd = 1.0 / r
        return (
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            -math.log(r),
            0.5 * (1.0 - 1.0 / (r * r)),
            -math.log(rd),
            0.5 * (1.0 - 1.0 / (rd * rd)),
            threshold(self.h, "h"),
            bool(self.two_sided),
        )

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _k.variance_process(x, state, *self._p, stat, alarm)
        return stat, alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        su, sd, stat, alarm = _k.variance_step(state[0], state[1], v, *self._p)
        state[0] = su
        state[1] = sd
        return stat, alarm


class EWMA(_Scalar2State):
    """Roberts' (1959) exponentially weighted moving-average chart.

    ``z_k = lam * u_k + (1 - lam) z_{k-1}``, ``u = (x - mu0)/sigma``, z starting
    at 0; the statistic is ``|z_k| / sd(z_k)`` with the exact variance
    ``lam/(2-lam) (1 - (1-lam)^(2k))`` (or its limit when ``exact_limits`` is
    False). An alarm is raised when it exceeds ``L`` and z restarts at 0.

    Parameters
    ----------
    lam : float
        Smoothing constant, 0 < lam <= 1 (lam = 1 is a Shewhart chart).
    L : float
        Control-limit width in standard deviations of z, > 0.
    mu0, sigma : float
        In-control mean and standard deviation (unit of x).
    exact_limits : bool
    """

    threshold_param = "L"

    def __init__(
        self,
        lam: float = 0.1,
        L: float = 2.7,
        mu0: float = 0.0,
        sigma: float = 1.0,
        exact_limits: bool = True,
    ) -> None:
        self.lam = lam
        self.L = L
        self.mu0 = mu0
        self.sigma = sigma
        self.exact_limits = exact_limits
        self._params()

    def _params(self) -> tuple[Any, ...]:
        lam = positive(self.lam, "lam")
        if lam > 1.0:
            raise ValueError(f"lam must satisfy 0 < lam <= 1, got {lam}")
        if not isinstance(self.exact_limits, bool | np.bool_):
            raise ValueError(f"exact_limits must be True or False, got {self.exact_limits!r}")
        return (
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            lam,
            threshold(self.L, "L"),
            bool(self.exact_limits),
        )

    def _initial(self) -> NDArray:
        return np.array([0.0, 1.0])

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _k.ewma_process(x, state, *self._p, stat, alarm)
        return stat, alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        z, q, stat, alarm = _k.ewma_step(state[0], state[1], v, *self._p)
        state[0] = z
        state[1] = q
        return stat, alarm


class GLRCUSUM(Detector):
    """Windowed GLR (generalised CUSUM) for a mean shift of unknown size and sign.

    Lorden's (1971) GLR stopping rule with the unknown post-change mean replaced
    by its maximum-likelihood estimate, restricted to the last ``window``
    change times as in Willsky & Jones (1976) and Lai (1995); see also
    Siegmund & Venkatraman (1995) for its ARL. With ``z = (x - mu0)/sigma``,

    .. math:: g_k = \\max_{k-M < j \\le k} \\frac{(\\sum_{i=j}^{k} z_i)^2}{2 (k - j + 1)}.

    An alarm is raised when ``g_k > h``; the window then restarts. O(window) per sample.

    Parameters
    ----------
    window : int
        Number M of candidate change times (>= 1).
    h : float
        Threshold on g (log-likelihood units), > 0.
    mu0, sigma : float
        In-control mean and (known) standard deviation (unit of x).
    """

    threshold_param = "h"
    restarts = True
    threshold_crossing = True

    def __init__(
        self, window: int = 200, h: float = 8.0, mu0: float = 0.0, sigma: float = 1.0
    ) -> None:
        self.window = window
        self.h = h
        self.mu0 = mu0
        self.sigma = sigma
        self._params()

    def _params(self) -> tuple[Any, ...]:
        return (
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            integer(self.window, "window", minimum=1),
            threshold(self.h, "h"),
        )

    def init_state(self) -> Any:
        m = self._params()[2]
        return {"buf": np.zeros(m), "st": np.zeros(2)}

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _k.glr_mean_process(x, state["buf"], state["st"], *self._params(), stat, alarm)
        return stat, alarm
