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

from . import _cusum_kernels, _glr_hull, _kernels  # noqa: F401  (_kernels salts numba's cache stamps before any kernel runs)
from ._checks import as_sample, finite, positive, threshold, window_length
from ._kernel_state import SharesKernels
from .base import Detector

__all__ = ["CUSUM", "EWMA", "GLRCUSUM", "VarianceCUSUM"]

# numba dispatchers take the kernels' positional arguments; typed loosely for mypy
_k: Any = _cusum_kernels
_h: Any = _glr_hull


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


#: A standardised sample (x - mu0) / sigma must stay within this many standard deviations:
#: beyond it squares and sums of the recursions could overflow (inf - inf = NaN).
_Z_LIMIT = _cusum_kernels.Z_LIMIT


def _z_out_of_range(x: NDArray, mu0: float, sigma: float) -> None:
    """Refuse samples whose standardised value is not a number within :data:`_Z_LIMIT`."""
    if _k.first_refused(x, mu0, sigma) < 0:  # one compiled pass, no temporaries
        return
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


def _refused(v: float, mu0: float, sigma: float) -> None:
    """Raise the ValueError for a sample a compiled ``*_update`` kernel refused (NaN)."""
    as_sample(v)
    _z_check_one(v, mu0, sigma)
    raise ValueError(f"x: sample {v!r} is not accepted (mu0 = {mu0}, sigma = {sigma})")


@dataclass(slots=True)
class _ScalarState(SharesKernels):
    """Validated parameters and the compiled engine's array ``a = [s0, s1, *params]``.

    ``update`` is one call of the compiled ``*_update(v, a)`` kernel: the recursion's two
    numbers and its parameters stay in ``a`` between calls, and ``thr`` (the threshold)
    gives the alarm, ``stat > thr``, exactly as the kernel decides its restart.
    """

    params: Any
    a: NDArray
    step: Any
    thr: float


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
    window: int | None
    h: float


class _Scalar2State(Detector):
    """Detectors whose state is two floats and whose step is one compiled call."""

    restarts = True
    threshold_crossing = True

    def _checked_params(self) -> tuple[Any, ...]:
        raise NotImplementedError

    #: Names in ``_cusum_kernels`` of the batch kernel ``(x, a, stat, alarm)`` and the
    #: single-sample kernel ``(v, a) -> stat`` (NaN for a refused sample).
    _kernel_names: tuple[str, str]

    def init_state(self) -> _ScalarState:
        p = self._checked_params()
        a = np.array([0.0, 0.0, *(float(v) for v in p)])
        step = getattr(_k, self._kernel_names[1])
        return _ScalarState(p, a, step, float(getattr(p, self.threshold_param or "")))

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _z_out_of_range(x, state.params.mu0, state.params.sigma)
        getattr(_k, self._kernel_names[0])(x, state.a, stat, alarm)
        return stat, alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        stat = state.step(v, state.a)
        if stat != stat:
            _refused(v, state.params.mu0, state.params.sigma)
        return stat, stat > state.thr

    def update(self, x: float) -> float:
        """Feed one sample; return the statistic after it (before a restart)."""
        v = x if type(x) is float else as_sample(x)
        st = self._state
        if st is None:
            st = self.reset()._state
        stat = st.step(v, st.a)
        if stat != stat:  # NaN: a sample the kernel refused (NaN, inf, or beyond _Z_LIMIT)
            _refused(v, st.params.mu0, st.params.sigma)
        self._alarm_now = stat > st.thr
        return stat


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
    _kernel_names = ("cusum_process", "cusum_update")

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
    _kernel_names = ("variance_process", "variance_update")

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
    _kernel_names = ("ewma_process", "ewma_update")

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
class _GlrState(SharesKernels):
    """Parameters and the compiled engine's arrays: ``buf`` (the window's standardised
    samples, or the two convex hulls when ``window`` is None) and ``a`` (scalars and
    parameters, see :mod:`detectors._glr_hull` and ``_cusum_kernels.glr_window_step``)."""

    params: _GlrParams
    buf: NDArray
    a: NDArray
    step: Any
    batch: Any


class GLRCUSUM(Detector):
    """GLR (generalised CUSUM) for a mean shift of unknown size and sign, known variance.

    Lorden's (1971) GLR stopping rule with the unknown post-change mean replaced
    by its maximum-likelihood estimate; see Siegmund & Venkatraman (1995) for its ARL.
    With ``z = (x - mu0)/sigma`` and the change times ``j`` since the last restart,

    .. math:: g_k = \\max_{j} \\frac{(\\sum_{i=j}^{k} z_i)^2}{2 (k - j + 1)}.

    ``window=M`` restricts ``j`` to the last M change times (Willsky & Jones 1976; Lai
    1995), O(M) per sample. ``window=None`` takes every change time since the restart,
    exactly, by functional pruning (Romano, Eckley, Fearnhead & Rigaill 2023): only change
    times on the convex hulls of the partial sums can be maximal, and there are about
    ``ln n`` of them under the null; amortised O(hull) per sample, memory bounded by a
    fixed hull capacity (see :mod:`detectors._glr_hull` for the derivation, the exact
    stopping rule of the scan and what happens at the capacity, which noise never reaches).

    An alarm is raised when ``g_k > h``; the statistic then restarts.

    Parameters
    ----------
    window : int or None
        Number M of candidate change times (>= 1), or None for all since the restart.
    h : float
        Threshold on g (log-likelihood units), > 0 (``inf``: never alarm).
    mu0, sigma : float
        In-control mean and (known) standard deviation (unit of x).
    """

    threshold_param = "h"
    restarts = True
    threshold_crossing = True

    def __init__(
        self, window: int | None = 200, h: float = 8.0, mu0: float = 0.0, sigma: float = 1.0
    ) -> None:
        self.window = window
        self.h = h
        self.mu0 = mu0
        self.sigma = sigma

    def init_state(self) -> _GlrState:
        p = _GlrParams(
            finite(self.mu0, "mu0"),
            positive(self.sigma, "sigma"),
            None if self.window is None else window_length(self.window),
            threshold(self.h, "h"),
        )
        if p.window is None:
            buf, a = _h.new_state(p.mu0, p.sigma, p.h)
            return _GlrState(p, buf, a, _h.glr_hull_update, _h.glr_hull_process)
        a = np.array([0.0, 0.0, p.mu0, p.sigma, float(p.window), p.h])
        buf = np.zeros(p.window)
        return _GlrState(p, buf, a, _k.glr_window_update, _k.glr_window_process)

    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        stat = np.empty(x.shape[0])
        alarm = np.empty(x.shape[0], dtype=np.bool_)
        _z_out_of_range(x, state.params.mu0, state.params.sigma)
        state.batch(x, state.buf, state.a, stat, alarm)
        return stat, alarm

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        stat = state.step(v, state.buf, state.a)
        if stat != stat:
            _refused(v, state.params.mu0, state.params.sigma)
        return stat, stat > state.params.h

    def update(self, x: float) -> float:
        """Feed one sample; return g after it (before a restart)."""
        v = x if type(x) is float else as_sample(x)
        st = self._state
        if st is None:
            st = self.reset()._state
        stat = st.step(v, st.buf, st.a)
        if stat != stat:  # NaN: a sample the kernel refused (NaN, inf, or beyond _Z_LIMIT)
            _refused(v, st.params.mu0, st.params.sigma)
        self._alarm_now = stat > st.params.h
        return stat

    def _hull_scalar(self, i: int) -> int:
        st = self._state
        return 0 if st is None or st.params.window is not None else int(st.a[i])

    @property
    def hull_size(self) -> tuple[int, int]:
        """``window=None``: vertices of the (lower, upper) hull now ((0, 0) otherwise)."""
        return self._hull_scalar(_h.NLO), self._hull_scalar(_h.NUP)

    @property
    def hull_peak(self) -> int:
        """``window=None``: the most vertices either hull has held since ``reset()``."""
        return self._hull_scalar(_h.PEAK)

    @property
    def hull_truncations(self) -> int:
        """``window=None``: times a hull reached its capacity and dropped its oldest quarter
        (0 unless the data drift for thousands of samples without an alarm)."""
        return self._hull_scalar(_h.CUTS)
