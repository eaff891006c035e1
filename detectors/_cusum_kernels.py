"""Compiled kernels of the CUSUM family (private).

Each ``*_step`` is the one definition of a detector's per-sample recursion: the
chunk kernels (``*_process``) call it in their loops and the single-sample kernels
(``*_update``, what the detectors' ``update`` calls: one compiled call per sample, the
state and parameters in one array) call it once, so batch and streaming results are
identical bit for bit. A ``*_update`` kernel returns NaN, leaving the state untouched,
for a sample it refuses (not finite, or beyond ``Z_LIMIT`` standard deviations); the
detector then raises the ValueError.
"""

from __future__ import annotations

import numba
import numpy as np

#: A standardised sample (x - mu0) / sigma must stay within this many standard deviations:
#: beyond it squares and sums of the recursions could overflow (inf - inf = NaN). The
#: ``*_update`` kernels return NaN, leaving the state untouched, for a sample beyond it.
Z_LIMIT = 1e150


@numba.njit(cache=True)
def first_refused(x, mu0, sigma):
    """Index of the first sample whose standardised value is not within ``Z_LIMIT``, or -1."""
    for t in range(x.shape[0]):
        if not abs(x[t] - mu0) / sigma <= Z_LIMIT:
            return t
    return -1


@numba.njit(cache=True)
def cusum_step(sp, sn, x, mu0, sigma, k, h, two_sided):
    z = (x - mu0) / sigma
    sp = sp + z - k
    if sp < 0.0:
        sp = 0.0
    if two_sided:
        sn = sn - z - k
        if sn < 0.0:
            sn = 0.0
        stat = sp if sp > sn else sn
    else:
        stat = sp
    alarm = stat > h
    if alarm:
        sp = 0.0
        sn = 0.0
    return sp, sn, stat, alarm


@numba.njit(cache=True)
def cusum_process(x, a, stat, alarm):
    """``cusum_step`` over a chunk; ``a = [S+, S-, mu0, sigma, k, h, two_sided]``."""
    sp = a[0]
    sn = a[1]
    mu0, sigma, k, h, two_sided = a[2], a[3], a[4], a[5], a[6] != 0.0
    for t in range(x.shape[0]):
        sp, sn, s, al = cusum_step(sp, sn, x[t], mu0, sigma, k, h, two_sided)
        stat[t] = s
        alarm[t] = al
    a[0] = sp
    a[1] = sn


@numba.njit(cache=True)
def cusum_update(v, a):
    """One sample into ``a`` (as ``cusum_process``); NaN, state untouched, if ``v`` is refused."""
    if not abs(v - a[2]) / a[3] <= Z_LIMIT:
        return np.nan
    a[0], a[1], s, _ = cusum_step(a[0], a[1], v, a[2], a[3], a[4], a[5], a[6] != 0.0)
    return s


@numba.njit(cache=True)
def _llr_increment(a, b, z2):
    # a + b z**2; b is -inf for a post-change sigma below ~1e-154 of sigma, where the
    # likelihood ratio at z = 0 is still a (and 0 * inf would be NaN)
    if z2 > 0.0:
        return a + b * z2
    return a


@numba.njit(cache=True)
def variance_step(su, sd, x, mu0, sigma, a_up, b_up, a_dn, b_dn, h, two_sided):
    # log-likelihood ratio of N(mu0, (r sigma)^2) against N(mu0, sigma^2): a + b z^2
    z = (x - mu0) / sigma
    z2 = z * z
    su = su + _llr_increment(a_up, b_up, z2)
    if su < 0.0:
        su = 0.0
    if two_sided:
        sd = sd + _llr_increment(a_dn, b_dn, z2)
        if sd < 0.0:
            sd = 0.0
        stat = su if su > sd else sd
    else:
        stat = su
    alarm = stat > h
    if alarm:
        su = 0.0
        sd = 0.0
    return su, sd, stat, alarm


@numba.njit(cache=True)
def variance_process(x, a, stat, alarm):
    """``variance_step`` over a chunk; ``a = [Su, Sd, mu0, sigma, a_up, b_up, a_dn, b_dn, h,
    two_sided]``."""
    su = a[0]
    sd = a[1]
    mu0, sigma, a_up, b_up, a_dn, b_dn, h = a[2], a[3], a[4], a[5], a[6], a[7], a[8]
    two_sided = a[9] != 0.0
    for t in range(x.shape[0]):
        su, sd, s, al = variance_step(
            su, sd, x[t], mu0, sigma, a_up, b_up, a_dn, b_dn, h, two_sided
        )
        stat[t] = s
        alarm[t] = al
    a[0] = su
    a[1] = sd


@numba.njit(cache=True)
def variance_update(v, a):
    """One sample into ``a`` (as ``variance_process``); NaN if ``v`` is refused."""
    if not abs(v - a[2]) / a[3] <= Z_LIMIT:
        return np.nan
    a[0], a[1], s, _ = variance_step(
        a[0], a[1], v, a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9] != 0.0
    )
    return s


@numba.njit(cache=True)
def ewma_step(w, dd, x, mu0, sigma, lam, L, exact):
    """Roberts' EWMA as z = lam * w with w = u + (1 - lam) w and Var(w) = dd.

    ``dd = 1 + (1 - lam)**2 dd`` is Var(w) exactly (sum of (1 - lam)**(2j)), a sum of
    positive terms: no cancellation and no division by a vanishing variance for any
    0 < lam <= 1. The asymptotic limit is Var(w) -> 1 / (lam (2 - lam)), so its
    statistic is ``|w| * sqrt(lam (2 - lam))``.
    """
    u = (x - mu0) / sigma
    decay = 1.0 - lam
    w = u + decay * w
    dd = 1.0 + (decay * decay) * dd
    if exact:
        stat = abs(w) / np.sqrt(dd)
    else:
        stat = abs(w) * np.sqrt(lam * (2.0 - lam))
    alarm = stat > L
    if alarm:
        w = 0.0
        dd = 0.0
    return w, dd, stat, alarm


@numba.njit(cache=True)
def ewma_process(x, a, stat, alarm):
    """``ewma_step`` over a chunk; ``a = [w, Var(w), mu0, sigma, lam, L, exact]``."""
    w = a[0]
    dd = a[1]
    mu0, sigma, lam, L, exact = a[2], a[3], a[4], a[5], a[6] != 0.0
    for t in range(x.shape[0]):
        w, dd, s, al = ewma_step(w, dd, x[t], mu0, sigma, lam, L, exact)
        stat[t] = s
        alarm[t] = al
    a[0] = w
    a[1] = dd


@numba.njit(cache=True)
def ewma_update(v, a):
    """One sample into ``a`` (as ``ewma_process``); NaN if ``v`` is refused."""
    if not abs(v - a[2]) / a[3] <= Z_LIMIT:
        return np.nan
    a[0], a[1], s, _ = ewma_step(a[0], a[1], v, a[2], a[3], a[4], a[5], a[6] != 0.0)
    return s


@numba.njit(cache=True, inline="always")
def glr_window_step(v, buf, a):
    """Windowed GLR for a mean shift of unknown size and sign, known sigma.

    g_k = max over the last ``window`` change times j of (sum_{i=j..k} z_i)^2 / (2 (k-j+1)).
    ``a = [ring position, samples since restart (capped at window), mu0, sigma, window, h]``.
    """
    m = int(a[4])
    z = (v - a[2]) / a[3]
    pos = int(a[0])
    buf[pos] = z
    cnt = int(a[1]) + 1
    if cnt > m:
        cnt = m
    a[1] = cnt
    g = 0.0
    s = 0.0
    i = pos
    for n in range(1, cnt + 1):
        s += buf[i]
        q = s * s / (2.0 * n)
        if q > g:
            g = q
        i -= 1
        if i < 0:
            i = m - 1
    pos += 1
    if pos == m:
        pos = 0
    a[0] = pos
    if g > a[5]:
        a[1] = 0.0
    return g


@numba.njit(cache=True)
def glr_window_process(x, buf, a, stat, alarm):
    """``glr_window_step`` over a chunk."""
    h = a[5]
    for t in range(x.shape[0]):
        g = glr_window_step(x[t], buf, a)
        stat[t] = g
        alarm[t] = g > h


@numba.njit(cache=True)
def glr_window_update(v, buf, a):
    """One sample (as ``glr_window_process``); NaN, state untouched, if ``v`` is refused."""
    if not abs(v - a[2]) / a[3] <= Z_LIMIT:
        return np.nan
    return glr_window_step(v, buf, a)
