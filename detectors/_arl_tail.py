"""ARL estimates from simulated threshold-free runs (private): direct and tail-fitted.

Direct
    For a ``threshold_crossing`` detector the run length of threshold ``h`` is one plus the
    first sample whose statistic exceeds ``h``: read from each run's running-maximum
    records. Runs without such a sample are censored; :func:`detectors.arl_interval` gives
    the estimate and its exact interval (geometric, or time-censored exponential).

Tail fit (extrapolation to ARL0 beyond the simulated time)
    After its warm-up a detector's statistic is (close to) stationary, and for a high
    threshold exceedances come in clusters at a rate ``q(h)``, so that the run length is
    about ``warmup + Exp(1/q(h))`` (Leadbetter, Lindgren & Rootzen 1983, Ch. 3). With
    ``M_b`` the maximum of the statistic over a block of ``b`` samples (``b`` ten memory
    lengths or more), ``P(M_b <= h) = exp(-b q(h))``. Block maxima above a high level
    ``u`` follow a generalised Pareto law (Pickands 1975; Coles 2001, Ch. 4):
    ``P(M_b > h) = zeta (1 + xi (h - u)/sigma)^(-1/xi)``, fitted by maximum likelihood,
    and ``ARL(h) = warmup + b / (-ln(1 - P(M_b > h)))``. The interval is the delta method
    with the observed information of ``(sigma, xi)`` and the binomial variance of
    ``zeta`` (adjacent blocks of one run are treated as independent).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, stats

from ._arl_sim import BASE, RunData
from .arl import ARLEstimate, arl_interval

#: exceedances of the tail fit: at least this many ...
_MIN_EXCEED = 50
#: ... or this fraction of the block maxima
_TOP_FRACTION = 0.2
#: fewer distinct exceedances than this cannot support a fit
_FIT_MINIMUM = 25


def warmup_of(runs: list[RunData]) -> int:
    """Samples at the start of every run during which the statistic did not move."""
    return int(min(r.first_change for r in runs))


def run_lengths_at(runs: list[RunData], h: float) -> tuple[NDArray, NDArray]:
    """Run lengths of threshold ``h`` (first sample with statistic > h, plus one) and censoring."""
    lengths = np.empty(len(runs))
    censored = np.zeros(len(runs), dtype=bool)
    for i, r in enumerate(runs):
        j = int(np.searchsorted(r.record_v, h, side="right"))
        if j < r.record_v.size:
            lengths[i] = r.record_t[j] + 1
        else:
            lengths[i] = r.length
            censored[i] = True
    return lengths, censored


def direct_estimate(runs: list[RunData], h: float, confidence: float) -> ARLEstimate:
    """ARL of threshold ``h`` from the runs themselves (no model beyond memorylessness)."""
    lengths, censored = run_lengths_at(runs, h)
    w = warmup_of(runs)
    alarmed = lengths[~censored]
    warm = float(min(w, alarmed.min() - 1)) if alarmed.size else float(w)
    return arl_interval(lengths, confidence, censored=censored, warmup=warm)


def _candidates(runs: list[RunData]) -> NDArray:
    return np.unique(np.concatenate([r.record_v for r in runs]))


def direct_threshold(
    runs: list[RunData], arl0: float, confidence: float
) -> tuple[float, float, float] | None:
    """Threshold with direct ARL ``arl0`` and its interval, or None if out of reach.

    The estimated ARL is a step function of the threshold (it rises where a run's record
    stops counting); the threshold is interpolated in ``ln ARL`` between the steps around
    ``arl0``, and the interval is where the interval's bounds reach ``arl0``.
    """
    cand = _candidates(runs)

    def first_reaching(value: float, key: str) -> int:
        lo, hi = 0, cand.size - 1
        if getattr(direct_estimate(runs, cand[hi], confidence), key) < value:
            return -1
        while lo < hi:
            mid = (lo + hi) // 2
            if getattr(direct_estimate(runs, cand[mid], confidence), key) >= value:
                hi = mid
            else:
                lo = mid + 1
        return lo

    i = first_reaching(arl0, "arl")
    if i <= 0:
        return None
    a0 = direct_estimate(runs, cand[i - 1], confidence).arl
    a1 = direct_estimate(runs, cand[i], confidence).arl
    frac = (math.log(arl0) - math.log(a0)) / (math.log(a1) - math.log(a0)) if a1 > a0 else 1.0
    h = float(cand[i - 1] + frac * (cand[i] - cand[i - 1]))
    j = first_reaching(arl0, "ci_high")
    k = first_reaching(arl0, "ci_low")
    h_lo = float(cand[j]) if j >= 0 else math.nan
    h_hi = float(cand[k]) if k >= 0 else math.inf
    return h, h_lo, h_hi


def _memory(runs: list[RunData], start_block: int) -> int:
    """Samples over which the statistic stays correlated: first lag (in base blocks) at
    which the pooled autocorrelation of the base-block maxima drops below 0.1."""
    series = [r.base_max[start_block:] for r in runs if r.base_max.size > start_block + 8]
    if not series:
        return BASE
    allv = np.concatenate(series)
    mu, sd = float(allv.mean()), float(allv.std())
    if sd == 0.0:
        return BASE
    z = [(s - mu) / sd for s in series]
    max_lag = max(1, min(2000, min(s.size for s in z) // 8))
    for lag in range(1, max_lag + 1):
        num = sum(float(np.dot(s[:-lag], s[lag:])) for s in z)
        den = sum(s.size - lag for s in z)
        if num / den < 0.1:
            return lag * BASE
    return max_lag * BASE


@dataclass(frozen=True)
class TailFit:
    """A generalised Pareto fit to block maxima (module docstring)."""

    block: int
    start: int
    warmup: int
    u: float
    zeta: float
    sigma: float
    xi: float
    cov: NDArray
    n_blocks: int
    n_exceed: int
    maxima: NDArray

    def log_p(self, h: float, theta: NDArray | None = None) -> float:
        """ln P(M_b > h) for ``h >= u`` (``theta`` = ln zeta, ln sigma, xi)."""
        if theta is None:
            theta = np.array([math.log(self.zeta), math.log(self.sigma), self.xi])
        lz, ls, xi = (float(v) for v in theta)
        y = (h - self.u) / math.exp(ls)
        if abs(xi) < 1e-9:
            return lz - y
        inner = 1.0 + xi * y
        if inner <= 0.0:
            return -math.inf
        return lz - math.log(inner) / xi

    def _se(self, h: float) -> float:
        theta = np.array([math.log(self.zeta), math.log(self.sigma), self.xi])
        grad = np.empty(3)
        for i in range(3):
            step = np.zeros(3)
            step[i] = 1e-5
            grad[i] = (self.log_p(h, theta + step) - self.log_p(h, theta - step)) / 2e-5
        return float(math.sqrt(max(grad @ self.cov @ grad, 0.0)))

    def _arl_from_log_p(self, lp: float) -> float:
        p = math.exp(lp)
        return self.warmup + self.block / -math.log1p(-min(p, 1.0 - 1e-16))

    def estimate(self, h: float, confidence: float) -> ARLEstimate:
        """ARL at ``h`` with its delta-method interval."""
        z = float(stats.norm.isf(0.5 * (1.0 - confidence)))
        lp, se = self.log_p(h), self._se(h)
        return ARLEstimate(
            self._arl_from_log_p(lp),
            self._arl_from_log_p(lp + z * se),
            self._arl_from_log_p(lp - z * se),
            confidence,
            self.n_blocks,
            self.n_exceed,
            "tail-fit",
            warmup=float(self.warmup),
        )

    def _h_for_log_p(self, lp: float) -> float:
        if lp >= math.log(self.zeta):
            return self.u
        r = math.exp(lp - math.log(self.zeta))
        if abs(self.xi) < 1e-9:
            return self.u - self.sigma * math.log(r)
        return self.u + self.sigma / self.xi * (r ** (-self.xi) - 1.0)

    def threshold(self, arl0: float, confidence: float) -> tuple[float, float, float]:
        """Threshold for ``arl0`` and its interval (``inf`` past a bounded tail's end)."""
        target = math.log(-math.expm1(-self.block / (arl0 - self.warmup)))
        if target >= math.log(self.zeta):
            raise ValueError(
                f"arl0 = {arl0:.5g} samples is too short for the tail fit (blocks of "
                f"{self.block} samples, fitted above the top {100 * self.zeta:.3g}% of their "
                "maxima): use method='direct'"
            )
        h = self._h_for_log_p(target)
        if not math.isfinite(h):
            return h, h, h
        z = float(stats.norm.isf(0.5 * (1.0 - confidence)))
        se = self._se(h)
        return h, self._h_for_log_p(target + z * se), self._h_for_log_p(target - z * se)


def _gpd_nll(theta: NDArray, y: NDArray) -> float:
    ls, xi = float(theta[0]), float(theta[1])
    sigma = math.exp(ls)
    if abs(xi) < 1e-9:
        return float(y.size * ls + np.sum(y) / sigma)
    inner = 1.0 + xi * y / sigma
    if np.any(inner <= 0.0):
        return math.inf
    return float(y.size * ls + (1.0 + 1.0 / xi) * np.sum(np.log(inner)))


def _hessian(f: Callable[[NDArray], float], x: NDArray, step: float = 1e-4) -> NDArray:
    n = x.size
    out = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            ei = np.zeros(n)
            ej = np.zeros(n)
            ei[i] = step
            ej[j] = step
            out[i, j] = (f(x + ei + ej) - f(x + ei - ej) - f(x - ei + ej) + f(x - ei - ej)) / (
                4.0 * step * step
            )
    return out


def fit_tail(runs: list[RunData]) -> TailFit:
    """Fit the block-maximum tail of threshold-free runs (raises ValueError if it cannot)."""
    warmup = warmup_of(runs)
    start_block = math.ceil((warmup + 1) / BASE)
    memory = _memory(runs, start_block)
    start_block += math.ceil(memory / BASE)
    per_block = max(16, math.ceil(10 * memory / BASE), math.ceil(4 * (warmup + 1) / BASE))
    usable = min(r.base_max.size for r in runs) - start_block
    k_blocks = usable // per_block
    if k_blocks < 1 or k_blocks * len(runs) < 4 * _MIN_EXCEED:
        raise ValueError(
            f"the simulated runs ({runs[0].length} samples x {len(runs)}) are too short for a "
            f"tail fit of this detector (warm-up {warmup}, memory about {memory} samples, "
            f"blocks of {per_block * BASE}): raise max_samples or run_length"
        )
    stop = start_block + k_blocks * per_block
    maxima = np.concatenate(
        [r.base_max[start_block:stop].reshape(k_blocks, per_block).max(axis=1) for r in runs]
    )
    n = maxima.size
    k = min(max(_MIN_EXCEED, math.ceil(_TOP_FRACTION * n)), n // 2)
    ordered = np.sort(maxima)
    u = float(ordered[n - k - 1])
    y = maxima[maxima > u] - u
    if np.unique(y).size < _FIT_MINIMUM:
        raise ValueError(
            f"only {np.unique(y).size} distinct block maxima above {u:.4g}: the statistic "
            "rarely moves under H0 at this budget; raise max_samples"
        )
    xi0, _, sigma0 = stats.genpareto.fit(y, floc=0.0)
    res = optimize.minimize(
        _gpd_nll, np.array([math.log(sigma0), xi0]), args=(y,), method="Nelder-Mead"
    )
    theta = res.x if res.fun <= _gpd_nll(np.array([math.log(sigma0), xi0]), y) else None
    theta = np.array([math.log(sigma0), xi0]) if theta is None else theta
    info = _hessian(lambda t: _gpd_nll(t, y), theta)
    try:
        cov2 = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        cov2 = np.full((2, 2), np.inf)
    zeta = y.size / n
    cov = np.zeros((3, 3))
    cov[0, 0] = (1.0 - zeta) / (n * zeta)
    cov[1:, 1:] = cov2
    return TailFit(
        per_block * BASE,
        start_block * BASE,
        warmup,
        u,
        zeta,
        math.exp(float(theta[0])),
        float(theta[1]),
        cov,
        n,
        int(y.size),
        maxima,
    )
