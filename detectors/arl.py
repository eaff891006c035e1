"""Average run lengths: Page's CUSUM by the Brook & Evans (1972) Markov chain, run-length
intervals, and false-alarm rate <-> ARL0 conversions.

One side of a CUSUM with normal increments ``Y = z - k`` (``S = max(0, S + Y)``, alarm when
``S > h``) is discretised into ``m`` states on ``[0, h]``; the ARL from a zero start solves
``(I - R) L = 1``. The discretisation error is ``O(1/m^2)`` for a smooth increment density,
and two chains (``m`` and ``2m`` states) are combined by Richardson extrapolation: at
``k = 0.5, h = 5`` the one-sided in-control ARL is 930.887, the published value 930.89.

Two-sided schemes are combined as ``1/ARL = 1/ARL+ + 1/ARL-`` (Lucas & Crosier 1982;
Siegmund 1985, Sec. II.6). This is exact when the two sums cannot both be positive
(``h <= 2k``) and an approximation otherwise, since then both sides can accumulate at
once; against 4e5 simulated run lengths it is within 0.2% (k = 0.5, h = 5: 465.4 against
466.2 +- 0.7, k = 0.25, h = 5: 70.84 against 70.86 +- 0.10).

Where the chain cannot resolve the scheme (``h`` above 400 standard deviations, which
would need states wider than 0.1, or an ARL so long, above 1e12 samples, that ``I - R`` is
too close to singular for double precision) the ARL is Siegmund's (1985) approximation with the
overshoot-corrected boundary ``b = h + 1.166``, whose relative error vanishes as ``h``
grows; in control it overflows to ``inf`` for large ``h``, the correct double-precision
answer (``cusum_arl(0.5, 1e6)`` is ``inf``, ``cusum_arl(0.5, 1e6, 2.0)`` is 666667.4).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import linalg, special

from ._checks import _real, _real_array, confidence_level, finite, integer, positive

__all__ = [
    "ARLEstimate",
    "arl0_for_false_alarms_per_hour",
    "arl0_samples",
    "arl0_seconds",
    "arl_interval",
    "cusum_arl",
    "false_alarms_per_hour",
]

#: widest chain state (in standard deviations of the increment) the chain is trusted with
_MAX_STATE_WIDTH = 0.1
_MAX_STATES = 4000
_MAX_CHAIN_ARL = 1e12
#: Siegmund's overshoot correction for normal increments (2 x 0.583)
_SIEGMUND_SHIFT = 1.166


def _chain_arl(cdf: Callable[[NDArray], NDArray], h: float, m: int) -> float:
    """One-sided ARL from a zero start with ``m`` states (nan where unresolved).

    State 0 is ``S in [0, w/2)`` (the reflecting barrier), state ``i >= 1`` is
    ``S in [(i - 1/2) w, (i + 1/2) w)``; above ``h`` absorbs (``w`` puts the last state's
    upper edge at ``h``). The transition probabilities depend on ``j - i`` only, except
    for the barrier column, so ``I - R`` is Toeplitz plus a rank-one column: two Levinson
    solves (O(m^2)) and the Sherman-Morrison formula, instead of a dense LU.
    """
    w = 2.0 * h / (2 * m - 1)
    offsets = np.arange(-(m - 1), m)
    toeplitz = cdf((offsets + 0.5) * w) - cdf((offsets - 0.5) * w)
    first_col = -toeplitz[m - 1 :: -1].copy()
    first_row = -toeplitz[m - 1 :].copy()
    first_col[0] += 1.0
    first_row[0] += 1.0
    barrier = cdf((-np.arange(m) - 0.5) * w)
    with warnings.catch_warnings():
        warnings.simplefilter("error", linalg.LinAlgWarning)
        try:
            x1 = linalg.solve_toeplitz((first_col, first_row), np.ones(m))
            x2 = linalg.solve_toeplitz((first_col, first_row), barrier)
        except (linalg.LinAlgError, linalg.LinAlgWarning):
            return math.nan
    denominator = 1.0 - float(x2[0])
    if not denominator > 0.0:
        return math.nan
    value = float(x1[0]) + float(x2[0]) * float(x1[0]) / denominator
    # beyond ~1e12 samples I - R is too close to singular for double precision
    return value if math.isfinite(value) and 0 < value < _MAX_CHAIN_ARL else math.nan


def _richardson(cdf: Callable[[NDArray], NDArray], h: float, m: int) -> float:
    """Richardson extrapolation of chains with m/2 and m states (nan if unresolved)."""
    coarse = _chain_arl(cdf, h, max(m // 2, 5))
    fine = _chain_arl(cdf, h, m)
    return (4.0 * fine - coarse) / 3.0


def _siegmund(drift: float, h: float, sd: float) -> float:
    # one-sided ARL of a CUSUM with N(drift, sd^2) increments, in units of sd
    d = drift / sd
    b = h / sd + _SIEGMUND_SHIFT
    if not (math.isfinite(d) and math.isfinite(b)):
        # noise negligible beside h or the drift: the sum moves by the drift alone and first
        # exceeds h at sample floor(h / drift) + 1
        steps = h / drift if drift > 0.0 else math.inf
        return math.floor(steps) + 1.0 if math.isfinite(steps) else math.inf
    if abs(d) < 1e-12:
        return b * b
    x = -2.0 * d * b
    if x > 700.0:
        return math.inf
    return (math.exp(x) + 2.0 * d * b - 1.0) / (2.0 * d * d)


def _one_sided_normal(drift: float, sd: float, h: float, m: int) -> float:
    # as a ratio first: h / sd overflows for a huge h or a subnormal sd
    width_ratio = h / sd / _MAX_STATE_WIDTH
    if not width_ratio <= _MAX_STATES:
        return _siegmund(drift, h, sd)
    states = max(m, math.ceil(width_ratio))

    def cdf(y: NDArray) -> NDArray:
        return special.ndtr((y - drift) / sd)

    value = _richardson(cdf, h, states)
    return _siegmund(drift, h, sd) if math.isnan(value) else value


def cusum_arl(
    k: float = 0.5,
    h: float = 4.0,
    shift: float = 0.0,
    *,
    two_sided: bool = True,
    n_states: int = 400,
    scale: float = 1.0,
) -> float:
    """Average run length of Page's tabular CUSUM (zero start), Brook-Evans Markov chain.

    Parameters
    ----------
    k, h : float
        Reference value and decision interval in sigma units (as :class:`CUSUM`).
    shift : float
        Mean of the standardised samples ``z`` (0 gives ARL0), in sigma units.
    two_sided : bool
        Two-sided scheme, combined from the one-sided ARLs (module docstring: exact for
        ``h <= 2k``, within 0.2% of simulation at ``k = 0.5, h = 5``).
    n_states : int
        Transient states of the finer of the two chains (the coarser has half as many;
        more are used when ``h`` needs them to keep states narrower than 0.1), 10 to 4000.
    scale : float
        Standard deviation of ``z`` (1 in control).

    Returns
    -------
    float
        Expected number of samples up to and including the alarm (``inf`` when it
        exceeds the largest double).
    """
    kk = positive(k, "k", allow_zero=True)
    hh = positive(h, "h")
    d = finite(shift, "shift")
    sd = positive(scale, "scale")
    m = integer(n_states, "n_states", minimum=10)
    if m > _MAX_STATES:  # the chain's solves are O(m^2) in time and memory
        raise ValueError(f"n_states must be at most {_MAX_STATES}, got {m}")
    if not isinstance(two_sided, bool | np.bool_):
        raise ValueError(f"two_sided must be True or False, got {two_sided!r}")
    up = _one_sided_normal(d - kk, sd, hh, m)
    if not two_sided:
        return up
    down = _one_sided_normal(-d - kk, sd, hh, m)
    return _combine(up, down)


def _combine(up: float, down: float) -> float:
    if math.isinf(up) and math.isinf(down):
        return math.inf
    return 1.0 / (1.0 / up + 1.0 / down)


@dataclass(frozen=True)
class ARLEstimate:
    """An average run length with a confidence interval, in samples.

    Attributes
    ----------
    arl, ci_low, ci_high : float
        Estimate and interval [samples] (``inf`` when no run alarmed).
    confidence : float
        Two-sided confidence level of the interval.
    n_runs, n_alarms : int
        Runs observed and runs that alarmed (the others are censored).
    method : str
        ``"geometric"`` (exact interval for geometric run lengths), ``"exponential-censored"``
        (exact for exponential lengths under censoring), ``"markov-chain"`` (numerical, no
        sampling error) or ``"tail-fit"`` (extrapolated from a fitted tail, see
        :func:`detectors.measure_arl0`).
    std, se : float
        Sample standard deviation of the run lengths and the standard error of ``arl``
        (NaN where not defined).
    warmup : float
        Samples at the start of each run in which no alarm can occur (subtracted before the
        memoryless model is applied, then added back).
    """

    arl: float
    ci_low: float
    ci_high: float
    confidence: float
    n_runs: int
    n_alarms: int
    method: str
    std: float = math.nan
    se: float = math.nan
    warmup: float = 0.0

    def seconds(self, fs: float) -> tuple[float, float, float]:
        """``(arl, ci_low, ci_high)`` in seconds at sampling rate ``fs`` [Hz]."""
        rate = positive(fs, "fs")
        return self.arl / rate, self.ci_low / rate, self.ci_high / rate

    def to_frame(self) -> pd.DataFrame:
        """One row: ``n_runs, n_alarms, arl, std, se, ci_low, ci_high, confidence, method``."""
        cols = ["n_runs", "n_alarms", "arl", "std", "se", "ci_low", "ci_high"]
        row = {c: [getattr(self, c)] for c in cols}
        row["confidence"] = [self.confidence]
        row["method"] = [self.method]
        return pd.DataFrame(row)

    def summary(self) -> str:
        """The estimate and its interval, as text."""
        return (
            f"ARL {self.arl:.4g} samples, {100 * self.confidence:g}% interval "
            f"[{self.ci_low:.4g}, {self.ci_high:.4g}] ({self.method}; {self.n_alarms} alarms "
            f"in {self.n_runs} runs)"
        )

    def plot(self, *, ax: Any = None) -> Any:
        """The estimate with its interval (log scale)."""
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (4, 3))
        lo = self.arl - self.ci_low
        hi = self.ci_high - self.arl
        ax.errorbar([0], [self.arl], yerr=[[lo], [hi]], fmt="o", capsize=4)
        ax.set_yscale("log")
        ax.set_xticks([0], [self.method])
        ax.set_ylabel("ARL [samples]")
        return fig


def arl_interval(
    run_lengths: ArrayLike,
    confidence: float = 0.95,
    *,
    censored: ArrayLike | None = None,
    warmup: float = 0.0,
) -> ARLEstimate:
    """Average run length with an exact interval for memoryless run lengths.

    Without censoring, ``L - warmup`` is taken as geometric (the in-control run length of a
    detector with a high threshold is memoryless after its warm-up): the interval is the
    exact (Clopper-Pearson) interval of the success probability under inverse sampling,
    ``n`` alarms in ``S = sum(L - warmup)`` samples, inverted to the mean. It covers with at
    least the requested probability for geometric lengths from ``n = 1`` (coverage measured
    by simulation in the tests: >= 0.95 at n = 5, 10, 30), and conservatively for lengths
    less dispersed than geometric. With censoring (runs that ended without an alarm) the
    estimate is the exponential maximum-likelihood ``warmup + S / alarms`` and the interval
    the chi-square interval for a time-censored exponential sample.

    Parameters
    ----------
    run_lengths : array_like of int
        Samples up to and including the alarm (or the censoring time), one per run (>= 1).
    confidence : float
        Two-sided confidence level in (0, 1).
    censored : array_like of bool, optional
        True for runs that ended without an alarm.
    warmup : float
        Samples at the start of every run in which no alarm can occur (>= 0, below every
        run length).

    Returns
    -------
    ARLEstimate
    """
    rl = _real_array(run_lengths, "run_lengths")
    if rl.ndim != 1 or rl.size < 1:
        raise ValueError(f"run_lengths must be a non-empty 1-D array, got shape {rl.shape}")
    if not np.all(np.isfinite(rl)) or np.any(rl < 1):
        raise ValueError("run_lengths must be finite and >= 1 (samples up to the alarm)")
    c = confidence_level(confidence)
    w = positive(warmup, "warmup", allow_zero=True)
    cens = np.zeros(rl.shape, bool) if censored is None else np.asarray(censored, dtype=bool)
    if cens.shape != rl.shape:
        raise ValueError("censored must have the same shape as run_lengths")
    if np.any(rl[~cens] <= w):
        raise ValueError(f"every alarmed run length must exceed warmup = {w}")
    # here, not at module level: importing scipy.stats costs ~0.7 s, which `nhms detect`
    # (detection metrics, no interval) would pay in every run
    from scipy import stats

    alpha = 1.0 - c
    n = rl.size
    d = int(np.count_nonzero(~cens))
    s = float(np.sum(np.maximum(rl - w, 0.0)))
    std = float(rl.std(ddof=1)) if n > 1 else math.nan
    if not cens.any():
        p_lo = float(stats.beta.ppf(0.5 * alpha, n, s - n + 1.0))
        p_hi = 1.0 if s <= n else float(stats.beta.ppf(1.0 - 0.5 * alpha, n, s - n))
        mean = w + s / n
        return ARLEstimate(
            mean, w + 1.0 / p_hi, w + 1.0 / p_lo, c, n, d, "geometric", std, std / math.sqrt(n), w
        )
    mean = w + s / d if d else math.inf
    lo = w + 2.0 * s / float(stats.chi2.ppf(1.0 - 0.5 * alpha, 2 * d + 2))
    hi = w + 2.0 * s / float(stats.chi2.ppf(0.5 * alpha, 2 * d)) if d else math.inf
    se = (mean - w) / math.sqrt(d) if d else math.inf
    return ARLEstimate(mean, lo, hi, c, n, d, "exponential-censored", math.nan, se, w)


def false_alarms_per_hour(arl0_s: float) -> float:
    """False alarms per hour of in-control operation for an ARL0 of ``arl0_s`` seconds.

    For a detector that restarts after each alarm the alarms are a renewal process with
    mean spacing ARL0, so the long-run rate is ``3600 / arl0_s``; for level alarms it is the
    rate of alarm onsets when alarms are short compared with ARL0.
    """
    a = _real(arl0_s, "arl0_s", "a positive number of seconds")
    if not a > 0.0 or math.isnan(a):
        raise ValueError(f"arl0_s must be a positive number of seconds, got {arl0_s!r}")
    return 3600.0 / a


def arl0_for_false_alarms_per_hour(rate: float) -> float:
    """ARL0 [s] for ``rate`` false alarms per hour (inverse of :func:`false_alarms_per_hour`)."""
    r = _real(rate, "rate", "a positive number of false alarms per hour")
    if not r > 0.0 or math.isnan(r):
        raise ValueError(f"rate must be a positive number of false alarms per hour, got {rate!r}")
    return 3600.0 / r


def arl0_samples(arl0_s: float, fs: float) -> float:
    """ARL0 in samples for ``arl0_s`` seconds at sampling rate ``fs`` [Hz]."""
    return positive(arl0_s, "arl0_s") * positive(fs, "fs")


def arl0_seconds(arl0: float, fs: float) -> float:
    """ARL0 in seconds for ``arl0`` samples at sampling rate ``fs`` [Hz]."""
    return positive(arl0, "arl0") / positive(fs, "fs")
