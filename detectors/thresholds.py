"""GLRT thresholds from a chosen false-alarm probability (one record, Eqs. 36 and 40).

What the thresholds promise (H0: white Gaussian noise of any mean and variance; the
statistic is location- and scale-invariant, so nothing else is assumed):

Known jump time (``known_jump=True``)
    Exact. Eq. (36) is a function of two independent Beta variables (Cochran's theorem),
    so its tail is one numerical integral (:mod:`detectors._glrt_null`); the threshold
    holds the requested pfa at every jump index, including two-sample segments. The
    chi-square(2) limit of Wilks' theorem is not used: its threshold is too low by the
    exact Bartlett factor ``E[2 ln L_G]/2``, about ``1 + (11/12)(1/n0 + 1/(N - n0) - 1/N)``
    for long segments and 1.96 at ``n0 = 2``, where it gives pfa 0.22 instead of 0.05.

Unknown jump time (maximum over a candidate range, Eq. 40)
    An approximation named in :mod:`detectors._glrt_null`: the exact decomposition by the
    first candidate above the threshold, each candidate's exact tail, and Siegmund's (1988)
    discrete-time local clustering at the Bartlett-corrected level (with its exact
    start-of-range term), Bonferroni for candidates with segments under six samples, and a
    Poisson combination of distant clusters. Measured over N = 50..10000, pfa = 1e-3..0.1
    and ranges from the default ``[2, N - 2]`` to short ranges mid-record, the realised pfa
    is 0.75-1.1 times the requested one (docs/calibration.md has the tables); the
    continuous-time DeLong (1981) formula used before gave 0.114 at nominal 0.05 for N = 100
    with the default range, because two-sample segments are far from chi-square.

``method="monte_carlo"`` simulates the exact configuration and returns an order statistic
with its sampling error (:func:`glrt_threshold` reports it): its default size keeps the
realised pfa within 10% of the request with probability 0.99.

The false-alarm probability is per evaluation of the test (one record), not per unit
time; for a stream use :func:`detectors.threshold_for_arl`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from . import _glrt_kernels as _k
from . import _glrt_null as _null
from . import _kernels  # noqa: F401  (_kernels salts numba's cache stamps before any kernel runs)
from ._calibration_result import ThresholdCalibration
from ._checks import _real, integer, positive, threshold
from ._random import generator
from .glrt import DEFAULT_VAR_FLOOR, _candidate_range

__all__ = ["GLRTThreshold", "glrt_threshold", "pfa_for_threshold", "threshold_for_pfa"]

_METHODS = ("asymptotic", "monte_carlo")
#: default cap on simulated samples (records x record length) for method="monte_carlo"
DEFAULT_MAX_SAMPLES = 500_000_000
#: the default Monte Carlo size holds the realised pfa within this relative error ...
_MC_RELATIVE_ERROR = 0.10
#: ... with this probability
_MC_CONFIDENCE = 0.99


def _check_pfa(pfa: Any) -> float:
    p = _real(pfa, "pfa", "a probability in (0, 1)")
    if not 0.0 < p < 1.0:
        raise ValueError(f"pfa must be a probability in (0, 1), got {pfa!r}")
    return p


#: most samples per record the null distribution is computed for (its arrays are
#: O(n_samples): 1e7 candidates take about 1 GB)
MAX_RECORD_SAMPLES = 10**7


def _range(n_samples: Any, n0_min: Any, n0_max: Any, known_jump: Any) -> tuple[int, int, int]:
    if not isinstance(known_jump, bool | np.bool_):
        raise ValueError(f"known_jump must be True or False, got {known_jump!r}")
    n = integer(n_samples, "n_samples", minimum=4)
    if n > MAX_RECORD_SAMPLES:
        raise ValueError(
            f"n_samples must be at most {MAX_RECORD_SAMPLES:g} (the null distribution's arrays "
            f"grow with it), got {n}"
        )
    if known_jump:
        n0 = n // 2 if n0_min is None else n0_min
        if n0_max is not None and n0_max != n0:
            raise ValueError(
                "with known_jump=True give the jump index as n0_min (n0_max must be None "
                f"or equal to it), got n0_min={n0_min}, n0_max={n0_max}"
            )
        lo, hi = _candidate_range(n, n0, n0, "n_samples")
    else:
        lo, hi = _candidate_range(n, 2 if n0_min is None else n0_min, n0_max, "n_samples")
    return n, lo, hi


@lru_cache(maxsize=64)
def _scan_tail(n: int, lo: int, hi: int) -> _null.ScanTail:
    return _null.ScanTail(n, lo, hi)


def _asymptotic_threshold(p: float, n: int, lo: int, hi: int) -> float:
    if p < _null.SMALLEST_PFA:
        raise ValueError(
            f"pfa must be at least {_null.SMALLEST_PFA:g} with method='asymptotic' (the tail "
            f"integrals are resolved to about that probability), got {p!r}"
        )
    if lo == hi:
        return _null.known_jump_isf(p, lo, n - lo)
    return _scan_tail(n, lo, hi).isf(p)


def _default_n_sim(p: float) -> int:
    # the k-th largest of m maxima has realised pfa ~ Beta(k, m - k + 1): relative sd
    # 1/sqrt(k), so k >= (z/eps)^2 holds it within eps with the given probability
    z = float(stats.norm.isf(0.5 * (1.0 - _MC_CONFIDENCE)))
    k = math.ceil((z / _MC_RELATIVE_ERROR) ** 2)
    # bounded: k / p overflows for a subnormal p (the sample budget refuses it anyway)
    return max(10_000, math.ceil(min(k / p, 1e300)))


@dataclass(frozen=True)
class GLRTThreshold(ThresholdCalibration):
    """A GLRT threshold for a false-alarm probability, with its accuracy.

    Attributes
    ----------
    threshold : float
        The threshold on 2 ln L_G (dimensionless): alarm when the statistic exceeds it.
    pfa : float
        The requested false-alarm probability per record.
    n_samples, n0_min, n0_max : int
        The record length and candidate range it was computed for.
    known_jump : bool
    method : str
        ``"asymptotic"`` or ``"monte_carlo"``.
    approximation : str
        What the threshold rests on.
    n_sim : int
        Simulated records (0 for ``"asymptotic"``).
    pfa_low, pfa_high : float
        95% interval of the false-alarm probability this threshold actually has, from the
        Monte Carlo sampling error (the threshold is the ``k``-th largest of ``n_sim``
        maxima, whose exceedance probability is Beta(k, n_sim - k + 1) distributed); NaN
        for ``"asymptotic"``, whose measured accuracy is in docs/calibration.md.
    threshold_low, threshold_high : float
        Distribution-free 95% interval of the exact (1 - pfa) quantile (Monte Carlo only).
    null_tail : ndarray or None
        The largest simulated maxima, descending (Monte Carlo only), for :meth:`plot`.

    A :class:`~detectors._calibration_result.ThresholdCalibration` of figure ``"pfa"``:
    ``check()`` counts exceedances on independent white records of ``n_samples``, and
    ``apply(detector)`` sets a windowed GLRT's ``threshold``.
    """

    figure = "pfa"

    threshold: float
    pfa: float
    n_samples: int
    n0_min: int
    n0_max: int
    known_jump: bool
    method: str
    approximation: str
    n_sim: int = 0
    pfa_low: float = float("nan")
    pfa_high: float = float("nan")
    threshold_low: float = float("nan")
    threshold_high: float = float("nan")
    null_tail: NDArray | None = None

    @property
    def threshold_param(self) -> str:  # type: ignore[override]
        """``"threshold"``, the windowed GLRTs' parameter."""
        return "threshold"

    @property
    def confidence(self) -> float:  # type: ignore[override]
        """Level of ``pfa_low``/``pfa_high`` (0.95)."""
        return 0.95

    @property
    def nominal(self) -> float:
        return self.pfa

    @property
    def nominal_interval(self) -> tuple[float, float]:
        return self.pfa_low, self.pfa_high

    def _null_maxima(self, rng: np.random.Generator, runs: int) -> NDArray:
        rows = max(1, min(runs, 2_000_000 // self.n_samples))
        out = [
            _k.scan_max_rows(
                rng.standard_normal((min(rows, runs - i), self.n_samples)),
                self.n0_min,
                self.n0_max,
                DEFAULT_VAR_FLOOR,
            )
            for i in range(0, runs, rows)
        ]
        return np.concatenate(out)

    def to_frame(self) -> pd.DataFrame:
        """One-row table of the fields (without ``null_tail``)."""
        row = {k: v for k, v in self.__dict__.items() if k != "null_tail"}
        return pd.DataFrame([row])

    def summary(self) -> str:
        """The threshold, its configuration and its accuracy, as text."""
        jump = f"n0 = {self.n0_min}" if self.known_jump else f"n0 in [{self.n0_min}, {self.n0_max}]"
        text = (
            f"GLRT threshold {self.threshold:.4f} for pfa = {self.pfa:g} per record of "
            f"{self.n_samples} samples ({jump}); {self.method}: {self.approximation}"
        )
        if self.n_sim:
            text += (
                f"\n  {self.n_sim} simulated records: realised pfa in [{self.pfa_low:.3g}, "
                f"{self.pfa_high:.3g}] (95%), exact quantile in [{self.threshold_low:.4f}, "
                f"{self.threshold_high:.4f}]"
            )
        return text

    def plot(self, *, ax: Any = None) -> Any:
        """False-alarm probability against the threshold (log scale), this one marked."""
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (6, 3.5))
        if self.null_tail is not None and self.null_tail.size:
            k = np.arange(1, self.null_tail.size + 1)
            ax.step(self.null_tail, k / (self.n_sim + 1), where="post", label="simulated")
        else:
            grid = np.linspace(0.5 * self.threshold, 1.5 * self.threshold, 60)
            ax.plot(grid, [pfa_for_threshold(c, **self._range_kwargs()) for c in grid])
        ax.axvline(self.threshold, color="k", ls="--", lw=0.8)
        ax.axhline(self.pfa, color="k", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("threshold on 2 ln L_G")
        ax.set_ylabel("false-alarm probability")
        return fig

    def _range_kwargs(self) -> dict[str, Any]:
        if self.known_jump:
            return {"n_samples": self.n_samples, "n0_min": self.n0_min, "known_jump": True}
        return {"n_samples": self.n_samples, "n0_min": self.n0_min, "n0_max": self.n0_max}


def _monte_carlo(
    p: float, n: int, lo: int, hi: int, seed: Any, n_sim: Any, var_floor: Any, max_samples: Any
) -> tuple[float, int, int, NDArray]:
    m = _default_n_sim(p) if n_sim is None else integer(n_sim, "n_sim", minimum=100)
    cap = positive(max_samples, "max_samples")
    if m * n > cap:
        total = f"{m * n:.3g}" if m * n < 10**300 else "over 1e300"  # an int may exceed floats
        raise ValueError(
            f"method='monte_carlo' with pfa={p:g} needs {m} simulated records of {n} samples "
            f"({total} samples), above max_samples={cap:.3g}; use "
            "method='asymptotic', a larger pfa or n_sim, or raise max_samples"
        )
    rng = generator(seed)
    vf = positive(var_floor, "var_floor")
    # the k-th largest of m, k = p (m + 1) rounded and kept within 1..m (a pfa near 1 rounds
    # to m + 1: the smallest maximum is then the estimate)
    k = min(m, max(1, round(p * (m + 1))))
    # only the largest values matter: keep a bounded top set (memory O(k), not O(n_sim))
    keep = min(m, k + 10 * math.isqrt(k) + 100)
    rows = max(1, min(m, 2_000_000 // n))
    top = np.empty(0)
    done = 0
    while done < m:
        r = min(rows, m - done)
        chunk = _k.scan_max_rows(rng.standard_normal((r, n)), lo, hi, vf)
        both = np.concatenate((top, chunk))
        if both.size > keep:
            both = np.partition(both, both.size - keep)[-keep:]
        top = both
        done += r
    tail = np.sort(top)[::-1]
    return float(tail[k - 1]), m, k, tail


def glrt_threshold(
    pfa: float,
    *,
    n_samples: int,
    n0_min: int | None = None,
    n0_max: int | None = None,
    known_jump: bool = False,
    method: str = "asymptotic",
    seed: Any = None,
    n_sim: int | None = None,
    var_floor: float = DEFAULT_VAR_FLOOR,
    max_samples: float = DEFAULT_MAX_SAMPLES,
) -> GLRTThreshold:
    """Threshold on Eq. (36) or Eq. (40) for a false-alarm probability, with its accuracy.

    Arguments as :func:`threshold_for_pfa`; returns a :class:`GLRTThreshold`.
    """
    p = _check_pfa(pfa)
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    n, lo, hi = _range(n_samples, n0_min, n0_max, known_jump)
    common: dict[str, Any] = {
        "pfa": p,
        "n_samples": n,
        "n0_min": lo,
        "n0_max": hi,
        "known_jump": bool(known_jump),
        "method": method,
    }
    if method == "asymptotic":
        how = (
            "exact null distribution (Beta decomposition)"
            if lo == hi
            else "exact candidate tails, Siegmund's discrete local clustering, Bonferroni for "
            "segments under 6 samples"
        )
        return GLRTThreshold(_asymptotic_threshold(p, n, lo, hi), approximation=how, **common)
    thr, m, k, tail = _monte_carlo(p, n, lo, hi, seed, n_sim, var_floor, max_samples)
    pfa_lo, pfa_hi = stats.beta.ppf([0.025, 0.975], k, m - k + 1)
    # order-statistic interval of the exact quantile: ranks from the binomial(m, p) count
    j_lo = int(stats.binom.ppf(0.025, m, p))
    j_hi = int(stats.binom.ppf(0.975, m, p)) + 1
    thr_hi = float(tail[max(j_lo, 1) - 1])
    thr_lo = float(tail[j_hi - 1]) if j_hi <= tail.size else float("nan")
    return GLRTThreshold(
        thr,
        approximation=f"{k}-th largest of {m} simulated maxima",
        n_sim=m,
        pfa_low=float(pfa_lo),
        pfa_high=float(pfa_hi),
        threshold_low=thr_lo,
        threshold_high=thr_hi,
        null_tail=tail,
        **common,
    )


def threshold_for_pfa(
    pfa: float,
    *,
    n_samples: int,
    n0_min: int | None = None,
    n0_max: int | None = None,
    known_jump: bool = False,
    method: str = "asymptotic",
    seed: Any = None,
    n_sim: int | None = None,
    var_floor: float = DEFAULT_VAR_FLOOR,
    max_samples: float = DEFAULT_MAX_SAMPLES,
) -> float:
    """Threshold on 2 ln L_G (Eq. 36) or its maximum (Eq. 40) for a false-alarm probability.

    See the module docstring for what the threshold promises; :func:`glrt_threshold`
    returns the same threshold with its accuracy.

    Parameters
    ----------
    pfa : float
        Requested false-alarm probability per record, in (0, 1); at least 1e-12 with
        ``method="asymptotic"``.
    n_samples : int
        Record length N (>= 4).
    n0_min, n0_max : int, optional
        Candidate range as in :func:`detectors.glrt_scan` (defaults 2 and N - 2).
        With ``known_jump=True`` the jump index is ``n0_min`` (default N // 2).
    known_jump : bool
        Test one known jump index (exact null distribution).
    method : {"asymptotic", "monte_carlo"}
        ``"monte_carlo"`` simulates ``n_sim`` Gaussian records of the exact configuration
        and returns the ``k``-th largest maximum, ``k = round(pfa (n_sim + 1))``.
    seed : None, int, SeedSequence or numpy.random.Generator
        For ``method="monte_carlo"``; the same seed gives the same threshold.
    n_sim : int, optional
        Monte Carlo size; the default ``max(10000, ceil(664 / pfa))`` keeps the realised
        pfa within 10% of ``pfa`` with probability 0.99.
    var_floor : float
        Relative variance floor passed to the statistic (Monte Carlo).
    max_samples : float
        Refuse Monte Carlo requests above this many simulated samples (``n_sim * N``)
        with a ValueError that states the size, instead of running for hours.

    Returns
    -------
    float
        The threshold gamma' (dimensionless): alarm when the statistic exceeds it.
    """
    return glrt_threshold(
        pfa,
        n_samples=n_samples,
        n0_min=n0_min,
        n0_max=n0_max,
        known_jump=known_jump,
        method=method,
        seed=seed,
        n_sim=n_sim,
        var_floor=var_floor,
        max_samples=max_samples,
    ).threshold


def pfa_for_threshold(
    threshold: float,
    *,
    n_samples: int,
    n0_min: int | None = None,
    n0_max: int | None = None,
    known_jump: bool = False,
) -> float:
    """False-alarm probability per record of a GLRT threshold (the inverse of the
    asymptotic :func:`threshold_for_pfa`; exact for a known jump). Arguments as there;
    ``threshold = inf`` gives 0."""
    c = _threshold_value(threshold)
    n, lo, hi = _range(n_samples, n0_min, n0_max, known_jump)
    if math.isinf(c):
        return 0.0
    if lo == hi:
        return float(_null.known_jump_tail(c, np.array([lo]), np.array([n - lo]))[0])
    return float(_scan_tail(n, lo, hi).sf(c))


def _threshold_value(value: Any) -> float:
    return threshold(value, "threshold")
