"""Null distribution of the mean-and-variance GLRT (Eqs. 36 and 40) in white Gaussian noise.

Known jump (exact)
    For segments of ``n1`` and ``n2 = N - n1`` samples write ``A = n1 s1^2``, ``B = n2 s2^2``
    (within-segment sums of squares) and ``C`` the between-segment sum of squares, so that
    ``N s0^2 = A + B + C``. Under H0 (Cochran's theorem) ``A, B, C`` are independent
    ``sigma^2 chi^2`` with ``n1 - 1``, ``n2 - 1`` and 1 degrees of freedom. With
    ``S = (A + B)/(A + B + C) ~ Beta((N - 2)/2, 1/2)`` and
    ``beta = A/(A + B) ~ Beta((n1 - 1)/2, (n2 - 1)/2)``, independent, Eq. (36) is

    .. math:: 2 \\ln L_G = -N \\ln S + G(\\beta),\\quad
              G(\\beta) = -n_1 \\ln\\beta - n_2 \\ln(1 - \\beta)
                         + n_1 \\ln\\frac{n_1}{N} + n_2 \\ln\\frac{n_2}{N} \\ge 0,

    so its tail is one integral, over ``S``, of Beta tails in ``beta`` (64-point
    Gauss-Legendre, see :func:`known_jump_tail`). Its mean (the exact Bartlett factor) is

    .. math:: E[2\\ln L_G] = N[\\psi(\\tfrac{N-1}{2}) - \\psi(\\tfrac{N-2}{2})]
              - n_1[\\psi(\\tfrac{n_1-1}{2}) - \\psi(\\tfrac{N-2}{2})]
              - n_2[\\psi(\\tfrac{n_2-1}{2}) - \\psi(\\tfrac{N-2}{2})]
              + n_1\\ln\\tfrac{n_1}{N} + n_2\\ln\\tfrac{n_2}{N}.

Unknown jump (maximum over candidates)
    The first candidate above ``c`` decomposes the event exactly:
    ``P(max > c) = sum_n0 P(T_n0 > c) P(no earlier candidate above c | T_n0 > c)``.
    Each candidate's tail is the exact one above (Bartlett-scaled chi-square(2) beyond
    40-sample segments, where the two agree to within 1% up to c = 40). The conditional factor is
    Siegmund's (1988) discrete-time local approximation (see :mod:`detectors._siegmund`)
    at the Bartlett-corrected level, with the exact start-of-range excess; candidates with a
    segment of fewer than :data:`LOCAL_MIN_SEGMENT` samples are not locally Gaussian (one
    sample changes such a segment's variance by a large factor) and their exceedances are
    counted one by one (Bonferroni, an upper bound on their share). Clusters are added
    within ``u``-blocks of width ``8/c`` and the blocks combined as independent (Poisson
    ``1 - exp(-Lambda)`` for long ranges, plain addition for short ones).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, special, stats

from . import _siegmund

#: segments shorter than this count their candidate's exceedance separately (see above)
LOCAL_MIN_SEGMENT = 6
#: segments up to this length use the exact tail, longer ones the Bartlett-scaled chi-square
EXACT_MAX_SEGMENT = 40
#: smallest probability the tail computations resolve (double precision, Beta functions)
SMALLEST_PFA = 1e-12

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(64)
_NODES = 0.5 * (_NODES + 1.0)
_WEIGHTS = 0.5 * _WEIGHTS


def bartlett_mean(n1: NDArray, n2: NDArray) -> NDArray:
    """Exact mean of Eq. (36) under H0 for segment lengths ``n1, n2 >= 2``."""
    n1 = np.asarray(n1, dtype=float)
    n2 = np.asarray(n2, dtype=float)
    n = n1 + n2
    psi_tot = special.digamma(0.5 * (n - 2.0))
    return (
        n * (special.digamma(0.5 * (n - 1.0)) - psi_tot)
        - n1 * (special.digamma(0.5 * (n1 - 1.0)) - psi_tot)
        - n2 * (special.digamma(0.5 * (n2 - 1.0)) - psi_tot)
        + n1 * np.log(n1 / n)
        + n2 * np.log(n2 / n)
    )


def _newton_roots(
    room: NDArray, n1: NDArray, n2: NDArray, const: NDArray
) -> tuple[NDArray, NDArray]:
    """Both roots of ``G(beta) = room`` (``room > 0``), as ``ln(beta)`` and ``ln(1 - beta)``.

    ``G`` is convex and decreasing in ``t = ln(beta)`` left of its minimum (and in
    ``r = ln(1 - beta)`` right of it), so Newton's method started left of the root, where
    ``G >= -n1 t + const > room``, increases monotonically to it.
    """
    t = (const - room) / n1 - 1.0
    r = (const - room) / n2 - 1.0
    # the minimum of G; near a double root (room -> 0) the slope vanishes there, and the
    # steps are bounded by it (a floor on |slope| keeps them finite)
    t_max = np.log(n1 / (n1 + n2))
    r_max = np.log(n2 / (n1 + n2))
    for _ in range(40):
        et = np.exp(t)
        gt = -n1 * t - n2 * np.log1p(-et) + const - room
        dt = -n1 + n2 * et / (1.0 - et)
        t = np.minimum(t - gt / np.minimum(dt, -1e-12), t_max)
        er = np.exp(r)
        gr = -n2 * r - n1 * np.log1p(-er) + const - room
        dr = -n2 + n1 * er / (1.0 - er)
        r = np.minimum(r - gr / np.minimum(dr, -1e-12), r_max)
    return t, r


def known_jump_tail(c: float, n1: NDArray, n2: NDArray) -> NDArray:
    """Exact ``P(2 ln L_G > c)`` under H0 for segment lengths ``n1, n2 >= 2`` (arrays).

    ``P(T > c) = P(V >= c) + int_0^c f_V(v) P(G(beta) > c - v) dv`` with ``V = -N ln S``.
    Both factors are near-exponential with opposite slopes, so the integrand is spread over
    ``[0, c]``; ``v = c sin^2(pi s / 2)`` removes its square-root ends (``f_V ~ v^-1/2`` at
    0, ``P(G > room) ~ 1 - O(room^1/2)`` at ``c``), and 64-point Gauss-Legendre in ``s``
    then resolves tails down to about 1e-12.
    """
    n1 = np.atleast_1d(np.asarray(n1, dtype=float))
    n2 = np.atleast_1d(np.asarray(n2, dtype=float))
    if c <= 0.0:
        return np.ones(n1.shape)
    n = float(n1[0] + n2[0])
    if not np.all(n1 + n2 == n):
        raise ValueError("known_jump_tail: all candidates must share one record length")
    b = 0.5 * (n - 2.0)
    tail_v = float(special.betaincc(0.5, b, -math.expm1(-c / n)))
    v = c * np.sin(0.5 * np.pi * _NODES) ** 2
    dv = c * (0.5 * np.pi) * np.sin(np.pi * _NODES)
    # density of V: q = 1 - exp(-v/N) ~ Beta(1/2, b), dq/dv = exp(-v/N)/N
    # floored: at a subnormal c, q underflows to 0 (and 0 * log 0 would be NaN)
    q = np.maximum(-np.expm1(-v / n), np.finfo(float).tiny)
    log_f = -0.5 * np.log(q) + (b - 1.0) * (-v / n) - special.betaln(0.5, b) - v / n - math.log(n)
    weight = _WEIGHTS * np.exp(log_f) * dv
    room = np.maximum(c - v, 1e-300)[:, None]
    const = n1 * np.log(n1 / n) + n2 * np.log(n2 / n)
    t, r = _newton_roots(room, n1[None, :], n2[None, :], const[None, :])
    a1 = 0.5 * (n1 - 1.0)
    a2 = 0.5 * (n2 - 1.0)
    inner = special.betainc(a1, a2, np.exp(t)) + special.betainc(a2, a1, np.exp(r))
    return np.minimum(tail_v + np.sum(weight[:, None] * inner, axis=0), 1.0)


class ScanTail:
    """``P(max_{n0_min <= n0 <= n0_max} 2 ln L_G(n0) > c)`` under H0 (module docstring)."""

    def __init__(self, n_samples: int, n0_min: int, n0_max: int) -> None:
        n0 = np.arange(n0_min, n0_max + 1, dtype=float)
        n = float(n_samples)
        segment = np.minimum(n0, n - n0)
        self._n1 = n0
        self._n2 = n - n0
        self._scale = 0.5 * bartlett_mean(n0, n - n0)
        self._exact = segment <= EXACT_MAX_SEGMENT
        self._separate = segment < LOCAL_MIN_SEGMENT
        # step to the next candidate in u = ln(t/(1-t)), centred on n0
        self._du = np.log((n0 + 0.5) / (n - n0 - 0.5)) - np.log((n0 - 0.5) / (n - n0 + 0.5))
        self._u = np.log(n0 / (n - n0))
        local = np.flatnonzero(~self._separate)
        self._start = int(local[0]) if local.size else -1
        self._n_local = int(local.size)

    def tails(self, c: float) -> NDArray:
        """Each candidate's own exceedance probability at ``c``."""
        p = stats.chi2.sf(c / self._scale, 2)
        if self._exact.any():
            p[self._exact] = known_jump_tail(c, self._n1[self._exact], self._n2[self._exact])
        return p

    def _terms(self, c: float) -> NDArray:
        # each candidate's probability of being the first of its cluster above c
        p = self.tails(c)
        x = np.sqrt(c / self._scale * self._du)
        terms = p * np.where(self._separate, 1.0, _siegmund.g_inf(x))
        if self._start >= 0:
            i = self._start
            terms[i] += float(p[i]) * _siegmund.endpoint_excess(float(x[i]), self._n_local)
        return terms

    def expected_clusters(self, c: float) -> float:
        """Lambda: expected number of exceedance clusters over the candidate range."""
        return float(np.sum(self._terms(c)))

    def sf(self, c: float) -> float:
        """The approximate false-alarm probability of threshold ``c``.

        Clusters within ``8/c`` of each other in ``u`` (where the local walk has moved
        about four overshoot scales away) are added; blocks of that width are combined as
        independent, which tends to Poisson ``1 - exp(-Lambda)`` for long ranges.
        """
        if c <= 0.0:
            return 1.0
        # numbered by rank, not by value: at a huge c the blocks' values would be huge
        with np.errstate(over="ignore"):  # beyond the float range is one block, as it is
            edges = np.floor((self._u - self._u[0]) * c / 8.0)
        _, block = np.unique(edges, return_inverse=True)
        per_block = np.bincount(block, weights=self._terms(c))
        if np.any(per_block >= 1.0):
            return 1.0
        return 0.0 - math.expm1(float(np.sum(np.log1p(-per_block))))

    def isf(self, pfa: float) -> float:
        """The threshold whose approximate false-alarm probability is ``pfa``."""
        target = math.log(pfa)

        def f(c: float) -> float:
            return math.log(max(self.sf(c), 1e-300)) - target

        lo = 1e-6
        hi = 2.0 * float(np.max(self._scale)) * (-math.log(pfa) + 5.0) + 10.0
        while f(hi) > 0.0:
            hi *= 2.0
        return float(optimize.brentq(f, lo, hi, xtol=1e-9, rtol=1e-12))


def known_jump_isf(pfa: float, n1: int, n2: int) -> float:
    """Threshold ``c`` with exact ``P(2 ln L_G > c) = pfa`` for one jump index."""
    a1 = np.array([float(n1)])
    a2 = np.array([float(n2)])
    target = math.log(pfa)

    def f(c: float) -> float:
        return math.log(max(float(known_jump_tail(c, a1, a2)[0]), 1e-300)) - target

    hi = float(bartlett_mean(a1, a2)[0]) * (-math.log(pfa) + 5.0) + 10.0
    while f(hi) > 0.0:
        hi *= 2.0
    return float(optimize.brentq(f, 1e-9, hi, xtol=1e-10, rtol=1e-12))
