"""Compiled kernels for the mean-and-variance GLRT (private).

Segment statistics use the Youngs-Cramer updating recursion (Chan, Golub and
LeVeque, 1983): a running sum S and a sum of squared deviations M accumulated
as ``M += (y - S/n)**2 * n/(n+1)``, a sum of non-negative terms, so M cannot
cancel. Data are first shifted by one of their own samples (exact by
Sterbenz's lemma when the DC level dominates the noise), which makes the
statistic of ``a*x + b`` equal that of ``x`` to rounding. Segments are merged
with Chan's pairwise formula, never by subtracting prefix sums.
"""

from __future__ import annotations

import numba
import numpy as np

# The stateful streaming kernels live in _windowed_kernels (one file per call
# graph: numba's on-disk cache does not notice edits to callees in other files).
from ._windowed_kernels import (  # noqa: F401  (re-exported for the detector classes)
    BEST,
    HM,
    HN,
    HS,
    META_SIZE,
    N_SEEN,
    POS,
    R0,
    adaptive_cusum_kernel,
    adaptive_process,
    adaptive_step,
    hysteresis_process,
    hysteresis_step,
    windowed_process,
)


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


@numba.njit(cache=True)
def _forward(y, start, stop, pS, pM, inv, coef):
    # pS[j], pM[j]: sum and squared deviations of y[start:start+j]
    s = 0.0
    m = 0.0
    pS[0] = 0.0
    pM[0] = 0.0
    for j in range(stop - start):
        v = y[start + j]
        d = v - s * inv[j]
        m += d * d * coef[j]
        s += v
        pS[j + 1] = s
        pM[j + 1] = m


@numba.njit(cache=True)
def _backward(y, start, stop, lo, sS, sM, inv, coef):
    # sS[j], sM[j]: sum and squared deviations of y[start+j:stop], for j >= lo
    s = 0.0
    m = 0.0
    n = 0
    for j in range(stop - start - 1, lo - 1, -1):
        v = y[start + j]
        d = v - s * inv[n]
        m += d * d * coef[n]
        s += v
        n += 1
        sS[j] = s
        sM[j] = m


@numba.njit(cache=True)
def _forward_backward(y, start, w, fstop, blo, pS, pM, sS, sM, inv, coef):
    # _forward(y, start, start+fstop) and _backward(y, start, start+w, blo),
    # interleaved: two independent dependency chains per iteration run in
    # parallel on the CPU. Same operations in the same order as the two passes.
    fs = 0.0
    fm = 0.0
    bs = 0.0
    bm = 0.0
    pS[0] = 0.0
    pM[0] = 0.0
    nb = w - blo
    common = min(fstop, nb)
    for i in range(common):
        v = y[start + i]
        d = v - fs * inv[i]
        fm += d * d * coef[i]
        fs += v
        pS[i + 1] = fs
        pM[i + 1] = fm
        j = w - 1 - i
        u = y[start + j]
        e = u - bs * inv[i]
        bm += e * e * coef[i]
        bs += u
        sS[j] = bs
        sM[j] = bm
    for i in range(common, fstop):
        v = y[start + i]
        d = v - fs * inv[i]
        fm += d * d * coef[i]
        fs += v
        pS[i + 1] = fs
        pM[i + 1] = fm
    for i in range(common, nb):
        j = w - 1 - i
        u = y[start + j]
        e = u - bs * inv[i]
        bm += e * e * coef[i]
        bs += u
        sS[j] = bs
        sM[j] = bm


@numba.njit(cache=True)
def _glr_value(n1, v1, n2, v2, v0):
    return n1 * np.log(v0 / v1) + n2 * np.log(v0 / v2)


@numba.njit(cache=True)
def scan_kernel(x, n0_min, n0_max, var_floor):
    """Eq. (36) for every n0 in [n0_min, n0_max]; x is 1-D float64."""
    n = x.shape[0]
    c = x[0]
    y = x - c
    pS = np.empty(n + 1)
    pM = np.empty(n + 1)
    sS = np.empty(n + 1)
    sM = np.empty(n + 1)
    inv, coef = tables(n)
    _forward_backward(y, 0, n, n, n0_min, pS, pM, sS, sM, inv, coef)
    out = np.zeros(n0_max - n0_min + 1)
    v0 = pM[n] / n
    if not v0 > 0.0:
        return out
    floor = var_floor * v0
    for n0 in range(n0_min, n0_max + 1):
        n2 = n - n0
        v1 = max(pM[n0] * inv[n0], floor)
        v2 = max(sM[n0] * inv[n2], floor)
        out[n0 - n0_min] = _glr_value(n0, v1, n2, v2, v0)
    return out


@numba.njit(cache=True)
def scan_max_rows(x, n0_min, n0_max, var_floor):
    """Eq. (40) (max over the candidates) for every row of a 2-D array."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = np.max(scan_kernel(x[i], n0_min, n0_max, var_floor))
    return out
