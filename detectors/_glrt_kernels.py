"""Compiled kernels of the offline mean-and-variance GLRT (private).

Segment statistics use the Youngs-Cramer updating recursion (Chan, Golub and
LeVeque, 1983): a running sum S and a sum of squared deviations M accumulated
as ``M += (y - S/n)**2 * n/(n+1)``, a sum of non-negative terms, so M cannot
cancel. Segments are merged with Chan's pairwise formula, never by subtracting
prefix sums.

Scale and location. The record is first shifted by its own first sample (exact by
Sterbenz's lemma when the DC level dominates the noise) and multiplied by powers of
two chosen from the data (before and after the shift), so that its largest magnitude
lies in [0.5, 1). Multiplying by a power of two is exact in binary floating point and
the statistic depends only on ratios of variances, so for every record whose squares
neither overflow nor underflow the statistic is bit for bit the one of the unscaled
record, and records at extreme scales (1e-300 or 1e300) give the same answer as at 1.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def tables(n):
    """inv[j] = 1/j and coef[j] = j/(j+1): divisions hoisted out of the recursions."""
    inv = np.empty(n + 1)
    coef = np.empty(n + 1)
    inv[0] = 0.0
    coef[0] = 0.0
    for j in range(1, n + 1):
        inv[j] = 1.0 / j
        coef[j] = j / (j + 1.0)
    return inv, coef


@numba.njit(cache=True, inline="always")
def youngs_cramer(v, s, m, inv_n, coef_n):
    """One sample ``v`` into the sum ``s`` and squared deviations ``m`` of n samples:
    ``(s + v, m + (v - s/n)**2 * n/(n+1))``, ``inv_n`` = 1/n and ``coef_n`` = n/(n+1) from
    :func:`tables`."""
    d = v - s * inv_n
    return s + v, m + d * d * coef_n


@numba.njit(cache=True)
def _forward_backward(y, start, w, fstop, blo, pS, pM, sS, sM, inv, coef):
    # pS[j], pM[j]: sum and squared deviations of y[start:start+j], j <= fstop; sS[j],
    # sM[j]: those of y[start+j:start+w], j >= blo. The forward and the backward pass
    # interleaved: two independent dependency chains per iteration run in parallel on the
    # CPU, each in the order of its own pass.
    fs = 0.0
    fm = 0.0
    bs = 0.0
    bm = 0.0
    pS[0] = 0.0
    pM[0] = 0.0
    nb = w - blo
    common = min(fstop, nb)
    for i in range(common):
        fs, fm = youngs_cramer(y[start + i], fs, fm, inv[i], coef[i])
        pS[i + 1] = fs
        pM[i + 1] = fm
        j = w - 1 - i
        bs, bm = youngs_cramer(y[start + j], bs, bm, inv[i], coef[i])
        sS[j] = bs
        sM[j] = bm
    for i in range(common, fstop):
        fs, fm = youngs_cramer(y[start + i], fs, fm, inv[i], coef[i])
        pS[i + 1] = fs
        pM[i + 1] = fm
    for i in range(common, nb):
        j = w - 1 - i
        bs, bm = youngs_cramer(y[start + j], bs, bm, inv[i], coef[i])
        sS[j] = bs
        sM[j] = bm


@numba.njit(cache=True)
def glr_value(n1, v1, n2, v2, v0):
    """Eq. (36) from segment counts and variances: n1 ln(v0/v1) + n2 ln(v0/v2)."""
    return n1 * np.log(v0 / v1) + n2 * np.log(v0 / v2)


# Magnitudes in [2**-SAFE, 2**SAFE) need no scaling: differences, squares and sums of
# squares of such records stay far inside the float range.
_SAFE = 256


@numba.njit(cache=True)
def _min_max(x):
    # four independent chains: a single min/max chain runs at the latency of one
    # comparison per sample (numba does not vectorise floating-point min/max reductions)
    n = x.shape[0]
    lo0 = lo1 = lo2 = lo3 = hi0 = hi1 = hi2 = hi3 = x[0]
    i = 0
    while i + 4 <= n:
        a, b, c, d = x[i], x[i + 1], x[i + 2], x[i + 3]
        lo0, hi0 = min(lo0, a), max(hi0, a)
        lo1, hi1 = min(lo1, b), max(hi1, b)
        lo2, hi2 = min(lo2, c), max(hi2, c)
        lo3, hi3 = min(lo3, d), max(hi3, d)
        i += 4
    while i < n:
        lo0, hi0 = min(lo0, x[i]), max(hi0, x[i])
        i += 1
    return min(min(lo0, lo1), min(lo2, lo3)), max(max(hi0, hi1), max(hi2, hi3))


@numba.njit(cache=True)
def _pow2_exponent(m):
    """The exponent e that brings ``m`` (>= 0) into [0.5, 1) by 2**-e; 0 if m is safe or 0."""
    if m == 0.0 or math.ldexp(1.0, -_SAFE) <= m < math.ldexp(1.0, _SAFE):
        return 0
    return math.frexp(m)[1]


@numba.njit(cache=True)
def _times_pow2(v, e):
    # v * 2**-e, exact where the result is normal; two factors where 2**-e would overflow
    if e > -1000:
        return v * math.ldexp(1.0, -e)
    return (v * math.ldexp(1.0, 1000)) * math.ldexp(1.0, -e - 1000)


@numba.njit(cache=True)
def normalised(x):
    """``x - x[0]``, multiplied by powers of two where its magnitudes are extreme.

    All zeros for a constant record. Scaling before the shift keeps ``x - x[0]`` finite
    for any finite ``x``; scaling after it brings tiny differences up. Records with
    magnitudes in [2**-256, 2**256) are not scaled at all (their statistic would be the
    same bits either way).
    """
    n = x.shape[0]
    y = np.empty(n)
    lo, hi = _min_max(x)
    e1 = _pow2_exponent(max(-lo, hi))
    if e1 == 0:
        c = x[0]
        for i in range(n):
            y[i] = x[i] - c
    else:
        c = _times_pow2(x[0], e1)
        for i in range(n):
            y[i] = _times_pow2(x[i], e1) - c
        lo, hi = _times_pow2(lo, e1), _times_pow2(hi, e1)
    # max |x - x[0]| lies in [range/2, range]: any power of two that brings the range
    # into [0.5, 1) keeps the differences in [0.25, 1)
    e2 = _pow2_exponent(hi - lo)
    if e2 != 0:
        for i in range(n):
            y[i] = _times_pow2(y[i], e2)
    return y


@numba.njit(cache=True)
def scan_kernel(x, n0_min, n0_max, var_floor):
    """Eq. (36) for every n0 in [n0_min, n0_max]; x is 1-D float64."""
    n = x.shape[0]
    y = normalised(x)
    pS = np.empty(n + 1)
    pM = np.empty(n + 1)
    sS = np.empty(n + 1)
    sM = np.empty(n + 1)
    inv, coef = tables(n)
    _forward_backward(y, np.int64(0), n, n, n0_min, pS, pM, sS, sM, inv, coef)
    out = np.zeros(n0_max - n0_min + 1)
    v0 = pM[n] / n
    if not v0 > 0.0:
        return out
    floor = var_floor * v0
    for n0 in range(n0_min, n0_max + 1):
        n2 = n - n0
        v1 = max(pM[n0] * inv[n0], floor)
        v2 = max(sM[n0] * inv[n2], floor)
        # float(n0) as the windowed evaluation passes it: one compiled glr_value, the same
        # product (numba converts the integer to float64 before multiplying anyway)
        out[n0 - n0_min] = glr_value(float(n0), v1, n2, v2, v0)
    return out


@numba.njit(cache=True)
def scan_max_rows(x, n0_min, n0_max, var_floor):
    """Eq. (40) (max over the candidates) for every row of a 2-D array."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = np.max(scan_kernel(x[i], n0_min, n0_max, var_floor))
    return out
