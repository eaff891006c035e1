"""GLRT thresholds from a chosen false-alarm probability.

Known jump time
    Under H0 (no change, Gaussian white noise) Eq. (36) is a likelihood-ratio
    statistic with two constrained parameters (the second level and variance),
    so by Wilks' theorem it is asymptotically chi-square with 2 degrees of
    freedom. Small-sample bias: with maximum-likelihood (divide-by-n) variances
    the statistic's mean is ``2 + O(1/n0 + 1/(N - n0))`` (a Bartlett-type
    correction; the variance part dominates, roughly ``(1/n0 + 1/(N-n0) - 1/N)``
    extra), so for segments of a few tens of samples the chi-square threshold
    is too low and the realised false-alarm rate exceeds the requested one
    (e.g. about 0.06-0.07 instead of 0.05 with 10-sample segments). Use
    ``method="monte_carlo"`` there.

Unknown jump time (maximum over a candidate range, Eq. 40)
    For the normal mean-and-variance change, the maximum of the likelihood
    ratio over jump fractions ``t = n0/N`` in ``[t1, t2]`` converges to the
    supremum of a normalised squared Bessel process of dimension 2,
    ``sup ||B(t)||^2 / (t (1 - t))`` with B a 2-D Brownian bridge (Horváth
    1993, Ann. Statist. 21:671-680; Csörgő & Horváth 1997, *Limit Theorems in
    Change-Point Analysis*, Sec. 1.3). Its upper tail is approximated by
    DeLong's (1981) formula as used by Andrews (1993) and Estrella (2003):

    .. math::
        P(\\sup > c) \\approx \\frac{c^{p/2} e^{-c/2}}{2^{p/2}\\Gamma(p/2)}
        \\left[\\left(1 - \\frac{p}{c}\\right)
        \\ln\\frac{t_2 (1 - t_1)}{t_1 (1 - t_2)} + \\frac{4}{c}\\right],\\quad p = 2.

    The continuous supremum exceeds the discrete maximum, so this threshold is
    conservative (realised pfa below the requested one), most so for short
    records; with candidates close to the ends (small segments) the
    small-sample variance bias above works the other way. ``method="monte_carlo"``
    calibrates the exact discrete configuration by simulation (the statistic
    is location- and scale-invariant, so standard normal noise is exact under H0).

The false-alarm probability is per evaluation of the test (one record), not
per unit time; for a stream use :func:`detectors.arl_estimate` on simulated
run lengths.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import optimize, special, stats

from . import _glrt_kernels as _k
from ._checks import integer, positive
from .glrt import DEFAULT_VAR_FLOOR, _candidate_range

__all__ = ["pfa_for_threshold", "threshold_for_pfa"]

_METHODS = ("asymptotic", "monte_carlo")


def _check_pfa(pfa: Any) -> float:
    try:
        p = float(pfa)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"pfa must be a probability in (0, 1), got {pfa!r}") from exc
    if not 0.0 < p < 1.0:
        raise ValueError(f"pfa must be a probability in (0, 1), got {pfa!r}")
    return p


def _range(n_samples: Any, n0_min: Any, n0_max: Any, known_jump: bool) -> tuple[int, int, int]:
    n = integer(n_samples, "n_samples", minimum=4)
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


def _bessel_tail(c: float, t1: float, t2: float, p: int = 2) -> float:
    log_lead = 0.5 * p * math.log(c) - 0.5 * c - 0.5 * p * math.log(2.0) - special.gammaln(p / 2)
    lead = math.exp(log_lead)
    span = math.log(t2 * (1.0 - t1) / (t1 * (1.0 - t2)))
    return lead * ((1.0 - p / c) * span + 4.0 / c)


def pfa_for_threshold(
    threshold: float,
    *,
    n_samples: int,
    n0_min: int | None = None,
    n0_max: int | None = None,
    known_jump: bool = False,
) -> float:
    """Asymptotic false-alarm probability of a GLRT threshold (inverse of the asymptotic
    :func:`threshold_for_pfa`); arguments as there."""
    c = positive(threshold, "threshold")
    n, lo, hi = _range(n_samples, n0_min, n0_max, known_jump)
    if known_jump or lo == hi:
        return float(stats.chi2.sf(c, 2))
    p = _bessel_tail(c, lo / n, hi / n)
    # the approximation is only meaningful in the tail; never below the
    # probability for the single worst candidate
    return float(min(1.0, max(p, stats.chi2.sf(c, 2))))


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
) -> float:
    """Threshold on 2 ln L_G (Eq. 36) or its maximum (Eq. 40) for a false-alarm probability.

    Parameters
    ----------
    pfa : float
        Requested false-alarm probability per test, in (0, 1).
    n_samples : int
        Record length N.
    n0_min, n0_max : int, optional
        Candidate range as in :func:`detectors.glrt_scan` (defaults 2 and N - 2).
        With ``known_jump=True`` the jump index is ``n0_min`` (default N // 2).
    known_jump : bool
        Known jump time: chi-square(2) asymptotics (see the module docstring
        for its small-sample bias).
    method : {"asymptotic", "monte_carlo"}
        ``"monte_carlo"`` simulates ``n_sim`` Gaussian records of the exact
        configuration and returns the empirical (1 - pfa) quantile.
    seed : None, int or numpy.random.Generator
        For ``method="monte_carlo"``; the same seed gives the same threshold.
    n_sim : int, optional
        Monte Carlo sample size; default ``max(4000, ceil(200 / pfa))``.
    var_floor : float
        Relative variance floor passed to the statistic.

    Returns
    -------
    float
        The threshold gamma' (dimensionless): alarm when the statistic exceeds it.
    """
    p = _check_pfa(pfa)
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    n, lo, hi = _range(n_samples, n0_min, n0_max, known_jump)
    if method == "asymptotic":
        if known_jump or lo == hi:
            return float(stats.chi2.isf(p, 2))
        t1, t2 = lo / n, hi / n

        def f(c: float) -> float:
            return math.log(_bessel_tail(c, t1, t2)) - math.log(p)

        # the tail formula decreases for c above ~p + 2; bracket from the chi2 quantile
        a = max(float(stats.chi2.isf(p, 2)), 4.0)
        b = a
        while f(b) > 0:
            b *= 1.5
        if f(a) < 0:
            return a
        return float(optimize.brentq(f, a, b, xtol=1e-10))
    m = max(4000, math.ceil(200.0 / p)) if n_sim is None else integer(n_sim, "n_sim", minimum=100)
    rng = np.random.default_rng(seed)
    vf = positive(var_floor, "var_floor")
    rows = max(1, min(m, 2_000_000 // n))
    out = np.empty(m)
    done = 0
    while done < m:
        r = min(rows, m - done)
        out[done : done + r] = _k.scan_max_rows(rng.standard_normal((r, n)), lo, hi, vf)
        done += r
    return float(np.quantile(out, 1.0 - p, method="higher"))
