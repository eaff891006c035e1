"""The CUSUM family and Roberts' EWMA chart, on standardised samples z = (x - mu0) / sigma.

All of them restart their statistic after every alarm (``restarts = True``): each alarm
sample is a new alarm event, also when alarms follow each other (a large shift alarms on
consecutive samples, each one a run length of 1 from the restart before it), and
``DetectionResult.alarms`` lists every alarm sample. Run lengths are therefore the
differences of consecutive ``alarms`` (the first one is ``alarms[0] + 1``, counted from a
fresh detector), and they are independent and identically distributed under a constant
input distribution, because the restart returns the detector to its initial state.

Parameters are validated when the streaming state is created (``reset()``, or the
first sample after construction or ``set_params``), not by the constructor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import _cusum_kernels, _kernels  # noqa: F401  (_kernels salts numba's cache stamps before any kernel runs)
from ._checks import as_sample, finite, positive, threshold, window_length
from .base import Detector

__all__ = ["CUSUM", "EWMA", "GLRCUSUM", "VarianceCUSUM"]

# numba dispatchers take the kernels' positional arguments; typed loosely for mypy
_k: Any = _cusum_kernels


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


#: A standardised sample (x - mu0) / sigma must stay within this many standard deviations:
#: beyond it squares and sums of the recursions could overflow (inf - inf = NaN).
_Z_LIMIT = 1e150


def _z_out_of_range(x: NDArray, mu0: float, sigma: float) -> None:
    """Refuse samples whose standardised value is not a number within :data:`_Z_LIMIT`."""
    with np.errstate(over="ignore", invalid="ignore"):
        z = np.abs(x - mu0) / sigma
        ok = z <= _Z_LIMIT
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise ValueError(
            f"x: sample {i} ({float(x[i])!r}) is {z[i]:.3g} standard deviations from mu0 = {mu0} "
            f"(sigma = {sigma}); standardised samples must be within {_Z_LIMIT:g}: "
            "check mu0 and sigma, or rescale x"
        )


def _z_check_one(v: float, mu0: float, sigma: float) -> None:
    z = abs(v - mu0) / sigma
    if not z <= _Z_LIMIT:
        _z_out_of_range(np.array([v]), mu0, sigma)


@dataclass(slots=True)
class _ScalarState:
    """Validated kernel parameters and the two numbers of a CUSUM-like recursion."""

    params: tuple[Any, ...]
    s: NDArray


class _CusumParams(NamedTuple):
    mu0: float
    sigma: float
    k: float
    h: float
    two_sided: bool


class _VarianceParams(NamedTuple):
    mu0: float
    sigma: float
    a_up: float
    b_up: float
    a_down: float
    b_down: float
    h: float
    two_sided: bool


class _EwmaParams(NamedTuple):
    mu0: float
    sigma: float
    lam: float
    L: float
    exact: bool


class _GlrParams(NamedTuple):
    mu0: float
    sigma: float
    window: int
    h: float


class _Scalar2State(Detector):
    """Detectors whose state is two floats and whose step is one compiled call."""

    restarts = True
    threshold_crossing = True

    def _checked_params(self) -> tuple[Any, ...]:
        raise NotImplementedError

    #: Names in ``_cusum_kernels`` of the batch kernel ``(x, s, *params, stat, alarm)`` and
    #: the step ``(s0, s1, v, *params) -> (s0, s1, stat, alarm)``.
    _kernel_names: tuple[str, str]

    def init_state(self) -> _ScalarState:
        return _ScalarState(self._checked_params(), np.zeros(2))

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _z_out_of_range(x, state.params.mu0, state.params.sigma)
        getattr(_k, self._kernel_names[0])(x, state.s, *state.params, stat, alarm)
        return stat, alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        _z_check_one(v, state.params.mu0, state.params.sigma)
        s = state.s
        s[0], s[1], stat, alarm = getattr(_k, self._kernel_names[1])(s[0], s[1], v, *state.params)
        return stat, alarm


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
        Decision interval in sigma units, > 0 (``inf``: never alarm).
    two_sided : bool
        Also detect downward shifts.
    mu0 : float
        In-control mean (unit of x).
    sigma : float
        In-control standard deviation (unit of x), > 0.
    """

    threshold_param = "h"
    _kernel_names = ("cusum_process", "cusum_step")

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

    def _checked_params(self) -> _CusumParams:
        return _CusumParams(
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            positive(self.k, "k", allow_zero=True),
            threshold(self.h, "h"),
            _flag(self.two_sided, "two_sided"),
        )

    def update(self, x: float) -> float:
        """Feed one sample; return max(S+, S-) after it (before a restart)."""
        v = float(x) if type(x) is float else as_sample(x)
        if v - v != 0.0:  # NaN or inf, without a function call on the fast path
            as_sample(v)
        st = self._state
        if st is None:
            st = self.reset()._state
        p = st.params
        if not abs(v - p.mu0) <= _Z_LIMIT * p.sigma:
            _z_check_one(v, p.mu0, p.sigma)
        s = st.s
        sp, sn, stat, alarm = _k.cusum_step(s[0], s[1], v, *p)
        s[0] = sp
        s[1] = sn
        self._alarm_now = alarm
        return stat


class VarianceCUSUM(_Scalar2State):
    """CUSUM of the log-likelihood ratio for a change of variance at known mean.

    With r = ``ratio`` (post-change sigma / in-control sigma) the increment is
    ``-ln r + z**2 (1 - 1/r**2) / 2`` (Page 1954; Hawkins & Olwell 1998,
    Sec. 6.2). ``ratio > 1`` detects an increase, ``ratio < 1`` a decrease;
    ``two_sided=True`` adds the side for ``1/ratio``. The coefficient is computed as
    ``-expm1(-2 ln r) / 2``, accurate for r near 1 and well defined for any positive r
    (for r far from 1 the side of the smaller sigma has a coefficient of ``-inf``: any
    z other than exactly 0 then restarts that side at 0, as the likelihood ratio says).

    Parameters
    ----------
    ratio : float
        Post-change to in-control standard deviation, > 0 and != 1.
    h : float
        Decision interval (log-likelihood units), > 0 (``inf``: never alarm).
    two_sided : bool
    mu0, sigma : float
        In-control mean and standard deviation (unit of x).
    """

    threshold_param = "h"
    _kernel_names = ("variance_process", "variance_step")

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

    def _checked_params(self) -> _VarianceParams:
        r = positive(self.ratio, "ratio")
        if r == 1.0:
            raise ValueError("ratio must differ from 1 (no change of variance to detect), got 1.0")
        lr = math.log(r)
        return _VarianceParams(
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            -lr,
            -0.5 * _expm1(-2.0 * lr),
            lr,
            -0.5 * _expm1(2.0 * lr),
            threshold(self.h, "h"),
            _flag(self.two_sided, "two_sided"),
        )


def _expm1(v: float) -> float:
    """``exp(v) - 1``, ``inf`` where it overflows."""
    return math.expm1(v) if v < 709.0 else math.inf


class EWMA(_Scalar2State):
    """Roberts' (1959) exponentially weighted moving-average chart.

    ``z_k = lam * u_k + (1 - lam) z_{k-1}``, ``u = (x - mu0)/sigma``, z starting
    at 0; the statistic is ``|z_k| / sd(z_k)`` with the exact variance
    ``lam/(2-lam) (1 - (1-lam)^(2k))`` (or its limit when ``exact_limits`` is
    False). An alarm is raised when it exceeds ``L`` and z restarts at 0.

    Computed as ``z = lam * w`` with ``w_k = u_k + (1 - lam) w_{k-1}`` and its variance
    ``sum_j (1 - lam)^(2j)`` accumulated as a sum of positive terms, so the statistic is
    well defined for every 0 < lam <= 1 (``1 - (1-lam)^(2k)`` would cancel to 0 for a tiny
    lam).

    Parameters
    ----------
    lam : float
        Smoothing constant, 0 < lam <= 1 (lam = 1 is a Shewhart chart).
    L : float
        Control-limit width in standard deviations of z, > 0 (``inf``: never alarm).
    mu0, sigma : float
        In-control mean and standard deviation (unit of x).
    exact_limits : bool
    """

    threshold_param = "L"
    _kernel_names = ("ewma_process", "ewma_step")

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

    def _checked_params(self) -> _EwmaParams:
        lam = positive(self.lam, "lam")
        if lam > 1.0:
            raise ValueError(f"lam must satisfy 0 < lam <= 1, got {lam}")
        return _EwmaParams(
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            lam,
            threshold(self.L, "L"),
            _flag(self.exact_limits, "exact_limits"),
        )


@dataclass(slots=True)
class _GlrState:
    params: _GlrParams
    buf: NDArray
    st: NDArray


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
        Threshold on g (log-likelihood units), > 0 (``inf``: never alarm).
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

    def init_state(self) -> _GlrState:
        p = _GlrParams(
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            window_length(self.window),
            threshold(self.h, "h"),
        )
        return _GlrState(p, np.zeros(p.window), np.zeros(2))

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _z_out_of_range(x, state.params.mu0, state.params.sigma)
        _k.glr_mean_process(x, state.buf, state.st, *state.params, stat, alarm)
        return stat, alarm
