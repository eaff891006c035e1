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

# Layout of the windowed GLRT's ``meta`` state vector.
N_SEEN, POS, R0, HN, HS, HM, BEST = 0, 1, 2, 3, 4, 5, 6
META_SIZE = 7


@numba.njit(cache=True)
def _merge_m(na: float, sa: float, ma: float, nb: float, sb: float, mb: float) -> float:
    if na == 0.0:
        return mb
    if nb == 0.0:
        return ma
    d = sb / nb - sa / na
    return ma + mb + d * d * (na * nb / (na + nb))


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
def scratch(w):
    """Work arrays of the windowed GLRT: pS (reused for v1*v2), pM, sS, sM, v1, v2, bound."""
    return np.empty((7, w + 1))


@numba.njit(cache=True)
def windowed_one(xv, buf, meta, scr, inv, coef, window, n0_min, n0_max, growing, var_floor):
    """Feed one sample to the windowed GLRT; return (statistic, best n0 or -1)."""
    w = window
    pS = scr[0]
    pM = scr[1]
    sS = scr[2]
    sM = scr[3]
    v1a = scr[4]
    v2a = scr[5]
    ub = scr[6]
    if meta[N_SEEN] == 0.0:
        meta[R0] = xv
    y = xv - meta[R0]
    pos = int(meta[POS])
    if growing and meta[N_SEEN] >= w:
        # the oldest window sample moves into the history aggregate
        old = buf[pos]
        hn = meta[HN]
        if hn > 0.0:
            d = old - meta[HS] / hn
            meta[HM] += d * d * (hn / (hn + 1.0))
        meta[HS] += old
        meta[HN] = hn + 1.0
    buf[pos] = y
    buf[pos + w] = y
    pos = pos + 1
    if pos == w:
        pos = 0
    meta[POS] = pos
    meta[N_SEEN] += 1.0
    if meta[N_SEEN] < w:
        meta[BEST] = -1.0
        return 0.0, -1
    _forward_backward(buf, pos, w, n0_max, n0_min, pS, pM, sS, sM, inv, coef)
    hn = meta[HN] if growing else 0.0
    hs = meta[HS] if growing else 0.0
    hm = meta[HM] if growing else 0.0
    # window total from a prefix and its complementary suffix, then the history
    mw = _merge_m(n0_min, pS[n0_min], pM[n0_min], w - n0_min, sS[n0_min], sM[n0_min])
    sw = pS[n0_min] + sS[n0_min]
    ntot = hn + w
    v0 = _merge_m(hn, hs, hm, w, sw, mw) / ntot
    if not v0 > 0.0:
        meta[BEST] = -1.0
        return 0.0, -1
    floor = var_floor * v0
    # Pass 1 (branch-free, no division, vectorised): segment variances and the
    # upper bound from ln r <= r - 1, n1 (v0/v1 - 1) + n2 (v0/v2 - 1) >= statistic,
    # kept multiplied out as  v0 * (n1 v2 + n2 v1) / (v1 v2) - ntot.
    # (conditional expressions rather than max(): they compile to selects)
    if growing:
        for n0 in range(n0_min, n0_max + 1):
            v = _merge_m(hn, hs, hm, n0, pS[n0], pM[n0]) / (hn + n0)
            v1a[n0] = v if v > floor else floor
    else:
        for n0 in range(n0_min, n0_max + 1):
            v = pM[n0] * inv[n0]
            v1a[n0] = v if v > floor else floor
    for n0 in range(n0_min, n0_max + 1):
        n2 = w - n0
        v1 = v1a[n0]
        v = sM[n0] * inv[n2]
        v2 = v if v > floor else floor
        v2a[n0] = v2
        ub[n0] = v0 * ((hn + n0) * v2 + n2 * v1)
        pS[n0] = v1 * v2
    # Pass 2: logarithms only where the bound can beat the running maximum,
    # seeded with the previous maximiser (one sample older now). Blocks are
    # screened with a branch-free count so the common all-pruned case vectorises.
    best = -np.inf
    bi = -1
    prev = int(meta[BEST]) - 1
    if prev >= n0_min and prev <= n0_max:
        best = _glr_value(hn + prev, v1a[prev], w - prev, v2a[prev], v0)
        bi = prev
    for b0 in range(n0_min, n0_max + 1, 16):
        b1 = min(b0 + 16, n0_max + 1)
        c = best + ntot
        cnt = 0
        for n0 in range(b0, b1):
            cnt += ub[n0] > c * pS[n0]
        if cnt == 0:
            continue
        for n0 in range(b0, b1):
            if ub[n0] > (best + ntot) * pS[n0]:
                s = _glr_value(hn + n0, v1a[n0], w - n0, v2a[n0], v0)
                if s > best:
                    best = s
                    bi = n0
    meta[BEST] = bi
    return best, bi


@numba.njit(cache=True)
def windowed_process(
    x, buf, meta, window, n0_min, n0_max, growing, var_floor, threshold, stat, alarm, best
):
    w = window
    scr = scratch(w)
    inv, coef = tables(w)
    for t in range(x.shape[0]):
        s, bi = windowed_one(x[t], buf, meta, scr, inv, coef, w, n0_min, n0_max, growing, var_floor)
        stat[t] = s
        alarm[t] = s > threshold
        best[t] = bi


@numba.njit(cache=True)
def adaptive_step(xk, gamma, g, delta, h):
    """Eq. (41) as read in MODEL_NOTES note 4; returns (gamma_k, g_k)."""
    e = xk - gamma
    ae = abs(e)
    step = ae if ae < delta else delta
    if e > 0.0:
        gamma_new = xk - step
    elif e < 0.0:
        gamma_new = xk + step
    else:
        gamma_new = xk
    gn = g + e
    if gn < 0.0:
        gn = 0.0
    if gn > h:
        gn = h
    return gamma_new, gn


@numba.njit(cache=True)
def hysteresis_step(g, state, h1, h2):
    if state:
        return g >= h2
    return g > h1


@numba.njit(cache=True)
def adaptive_cusum_kernel(x, delta, h, gamma0):
    out = np.empty(x.shape[0])
    gamma = gamma0
    g = 0.0
    for t in range(x.shape[0]):
        gamma, g = adaptive_step(x[t], gamma, g, delta, h)
        out[t] = g
    return out


@numba.njit(cache=True)
def hysteresis_process(x, st, h1, h2, alarm):
    a = st[0] != 0.0
    for t in range(x.shape[0]):
        a = hysteresis_step(x[t], a, h1, h2)
        alarm[t] = a
    st[0] = 1.0 if a else 0.0


@numba.njit(cache=True)
def adaptive_process(
    x,
    buf,
    meta,
    ad,
    window,
    n0_min,
    n0_max,
    growing,
    var_floor,
    delta,
    h,
    h1,
    h2,
    stat,
    alarm,
    glrt,
):
    """Windowed GLRT -> Eq. (41) -> hysteresis; ad = [gamma, g, alarm]."""
    w = window
    scr = scratch(w)
    inv, coef = tables(w)
    for t in range(x.shape[0]):
        s, _bi = windowed_one(
            x[t], buf, meta, scr, inv, coef, w, n0_min, n0_max, growing, var_floor
        )
        glrt[t] = s
        if meta[N_SEEN] >= w:
            ad[0], ad[1] = adaptive_step(s, ad[0], ad[1], delta, h)
        a = hysteresis_step(ad[1], ad[2] != 0.0, h1, h2)
        ad[2] = 1.0 if a else 0.0
        stat[t] = ad[1]
        alarm[t] = a


@numba.njit(cache=True)
def scan_max_rows(x, n0_min, n0_max, var_floor):
    """Eq. (40) (max over the candidates) for every row of a 2-D array."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = np.max(scan_kernel(x[i], n0_min, n0_max, var_floor))
    return out
