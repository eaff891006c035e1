"""Eq. (40) over the window from the stream's block statistics (private).

A candidate's prefix is one Chan merge of "everything before its block" (a running
block-level aggregate ``A_b``) with the within-block forward part, its suffix one merge
of the within-block backward part with "everything after its block" (``T_b``); those
per-candidate merges are independent and vectorise. Only short serial pieces remain: the
head of the oldest block (from s to its end, <= B samples), the tail of the newest block
(<= B) and the block-level running merges (~window/B each way).

Each aggregate's mean is kept relative to a nearby raw sample (the head's to x[s], A_b's
to the first sample of block b, T_b's to the last), so no precision is lost however far
the level has moved since the stream began; references are changed by adding
raw-sample differences.

Logarithms are taken only for the few candidates whose third-order upper bound can beat
the running maximum: with u = v/v0 per segment, -ln u <= (1 - u**2)/(2u) for u <= 1 and
-ln u <= 2(1 - u)/(1 + u) for u >= 1, both tight to third order at u = 1 (the tangent
bound u - 1 >= ln u is only second-order tight and passes ~15x more candidates).

The per-candidate loops index whole arrays with unsigned offsets: numba then emits no
negative-index wraparound, the loops vectorise, and no array views (whose reference
counting costs more than a short loop) are created. The serial pieces into which
``evaluate`` is split are inlined by numba (``inline="always"``): as separate compiled
calls they made the whole step ~10% slower (benchmarks/bench_detectors.py, 1199 candidates).
"""

from __future__ import annotations

import numba
import numpy as np

from ._glrt_kernels import glr_value, youngs_cramer
from ._window_blocks import (
    AM,
    AMEAN,
    AN,
    BEST,
    BFM,
    BFS,
    FM,
    FS,
    GM,
    GS,
    HM,
    HMSQ,
    HN,
    HS,
    HSUM,
    INVB,
    INVG,
    N0F,
    N2F,
    NBF,
    NGF,
    PR,
    R0,
    RINV,
    TM,
    TMEAN,
    TN,
    UB,
    V1,
    V2,
    YR,
    backward,
    layout,
)


@numba.njit(cache=True, inline="always")
def _ninv(n, inv, w):
    if n <= w:
        return inv[int(n)]
    return 1.0 / n


@numba.njit(cache=True, inline="always")
def _merge(na, ma_mean, ma, nb, mb_mean, mb, inv_nab):
    # Chan's pairwise merge from means: squared deviations of the union.
    d = mb_mean - ma_mean
    return ma + mb + d * d * (na * nb * inv_nab)


@numba.njit(cache=True, inline="always")
def _head(y, hsa, hma, s, es, p, inv, coef):
    # forward from s to the end of its block, relative to x[s]; per offset c the
    # statistics of [s, s + c) go to hsa/hma
    xs = y[s % p]
    hsum = 0.0
    hmm = 0.0
    for c in range(es - s):
        hsa[c] = hsum
        hma[c] = hmm
        hsum, hmm = youngs_cramer(y[(s + c) % p] - xs, hsum, hmm, inv[c], coef[c])
    return hsum, hmm


@numba.njit(cache=True, inline="always")
def _before_blocks(y, blk, s, bs, bk, b, nblk, p, w, inv, growing, hist, hsum, hmm):
    """A_b (statistics of everything before block b) for b in (bs, bk]; returns A_bk."""
    hn, hmean, hm = hist
    es = (bs + 1) * b
    nh = es - s
    an = hn + nh
    if growing:
        ian = _ninv(an, inv, w)
        am = _merge(hn, hmean, hm, nh, hsum * inv[nh], hmm, ian)
        amean = hmean + (hsum * inv[nh] - hmean) * (nh * ian)
    else:
        am = hmm
        amean = hsum * inv[nh]
    amean += y[s % p] - y[es % p]
    for bb in range(bs + 1, bk + 1):
        bq = bb % nblk
        blk[AN, bq] = an
        blk[AMEAN, bq] = amean
        blk[AM, bq] = am
        if bb < bk:
            nn = an + b
            inn = _ninv(nn, inv, w)
            bmean = blk[BFS, bq] * inv[b]
            am = _merge(an, amean, am, b, bmean, blk[BFM, bq], inn)
            amean = amean + (bmean - amean) * (b * inn)
            amean += y[(bb * b) % p] - y[(bb * b + b) % p]
            an = nn
    return an, amean, am


@numba.njit(cache=True, inline="always")
def _after_blocks(y, gs, gm, blk, bs, bk, b, nblk, p, w, inv, tn, tmean, tm):
    """T_b (statistics of everything after block b up to k) for b in [bs, bk]."""
    bq = bk % nblk
    blk[TN, bq] = 0.0
    blk[TMEAN, bq] = 0.0
    blk[TM, bq] = 0.0
    for bb in range(bk - 1, bs - 1, -1):
        bq = bb % nblk
        blk[TN, bq] = tn
        blk[TMEAN, bq] = tmean
        blk[TM, bq] = tm
        if bb == bs:
            break
        nq = bq * b
        nn = tn + b
        inn = inv[int(nn)] if nn <= w else 1.0 / nn
        bmean = gs[nq] * inv[b]
        tm = _merge(b, bmean, gm[nq], tn, tmean, tm, inn)
        tmean = tmean + (bmean - tmean) * (b * inn)
        tmean += y[(bb * b + b - 1) % p] - y[(bb * b - 1) % p]
        tn = nn


@numba.njit(cache=True)
def _merged_block(s, m, nf, ib, iv, i0, out, q0, c0, cnt, n, mean, mm, floor):
    # Variance of the Chan merge of each within-block part (sum s[q], M2 m[q], count
    # nf[q] = 1/ib[q]) with one aggregate (count n, mean, M2 mm), iv[i0 + t] the reciprocal
    # merged length: a candidate's prefix (part, then A_b) and its suffix (T_b, then part)
    # alike, for the sign of d and the order of a commutative sum or product change no bit.
    uq = np.uint64(q0)
    uc = np.uint64(c0)
    ui = np.uint64(i0)
    for t in range(np.uint64(cnt)):
        q = uq + t
        d = s[q] * ib[q] - mean
        ic = iv[ui + t]
        v = (mm + m[q] + d * d * (n * nf[q] * ic)) * ic
        out[uc + t] = v if v > floor else floor


@numba.njit(cache=True, inline="always")
def _head_prefix(v1a, hsa, hma, rinv, s, es, p, lo, hi, growing, hist, inv, floor):
    # prefix variances of the candidates inside the head block
    hn, hmean, hm = hist
    jh = min(es - 1, s + hi)
    if growing:
        for j in range(s + lo, jh + 1):
            c = j - s
            q = j % p
            v = _merge(hn, hmean, hm, c, hsa[c] * inv[c], hma[c], rinv[q]) * rinv[q]
            v1a[c] = v if v > floor else floor
    else:
        for j in range(s + lo, jh + 1):
            c = j - s
            v = hma[c] * inv[c]
            v1a[c] = v if v > floor else floor


@numba.njit(cache=True, inline="always")
def _block_variances(rows, agg, blk, s, b_first, bk, b, nblk, lo, hi, iv, by_slot, floor):
    # variances of the candidates in blocks b_first..bk, one merge each of a candidate's
    # within-block part (rows: sums, M2, counts, 1/counts, out) with its block's aggregate
    # (rows agg of blk: A_b for prefixes, T_b for suffixes); iv = 1/(merged length) per
    # candidate, or per slot q when by_slot (growing mode's prefixes: the absolute index)
    ps, pm, pnf, pib, out = rows
    cn, cmean, cm = agg
    for bb in range(b_first, bk + 1):
        j0 = max(bb * b, s + lo)
        j1 = min(bb * b + b - 1, s + hi) + 1
        if j0 >= j1:
            continue
        bq = bb % nblk
        q0 = bq * b + (j0 - bb * b)
        c0 = j0 - s
        n, mean, mm = blk[cn, bq], blk[cmean, bq], blk[cm, bq]
        i0 = q0 if by_slot else c0
        _merged_block(ps, pm, pnf, pib, iv, i0, out, q0, c0, j1 - j0, n, mean, mm, floor)


@numba.njit(cache=True)
def _bound(v1a, v2a, n0f, n2f, num, den, c0, cnt, hn, iv0):
    # Upper bound num/den (den > 0) of n1 ln(v0/v1) + n2 ln(v0/v2). A separate loop:
    # with more arrays in one loop the compiler's runtime alias checks give up and the
    # loop stays scalar.
    uc = np.uint64(c0)
    for t in range(np.uint64(cnt)):
        c = uc + t
        # -ln u <= a/b: (1 - u**2)/(2u) for u <= 1, 2(1 - u)/(1 + u) for u >= 1
        # (conditional expressions: they compile to vector selects)
        u1 = v1a[c] * iv0
        u2 = v2a[c] * iv0
        le1 = u1 <= 1.0
        le2 = u2 <= 1.0
        a1 = (1.0 - u1 * u1) if le1 else 2.0 * (1.0 - u1)
        b1 = (u1 + u1) if le1 else 1.0 + u1
        a2 = (1.0 - u2 * u2) if le2 else 2.0 * (1.0 - u2)
        b2 = (u2 + u2) if le2 else 1.0 + u2
        num[c] = (hn + n0f[c]) * a1 * b2 + n2f[c] * a2 * b1
        den[c] = b1 * b2


@numba.njit(cache=True)
def _count_above(num, den, c0, cnt, thr):
    uc = np.uint64(c0)
    k = 0
    for t in range(np.uint64(cnt)):
        c = uc + t
        k += num[c] > thr * den[c]
    return k


@numba.njit(cache=True, inline="always")
def _best_candidate(v1a, v2a, ub, pr, w, lo, hi, hn, v0, ntot, prev):
    """Maximise Eq. (36) over the candidates, logarithms only where the bound passes.

    Seeded with the previous maximiser ``prev`` (one sample older now); returns
    (statistic, n0).
    """
    best = -np.inf
    bi = -1
    if prev >= lo and prev <= hi:
        best = glr_value(hn + prev, v1a[prev], w - prev, v2a[prev], v0)
        bi = prev
    for b0 in range(lo, hi + 1, 32):
        cnt = min(32, hi + 1 - b0)
        # the margin covers the rounding of bound and statistic (~ntot*eps)
        thr = best - 1e-11 * (ntot + abs(best))
        if _count_above(ub, pr, b0, cnt, thr) == 0:
            continue
        for c in range(b0, b0 + cnt):
            if ub[c] > (best - 1e-11 * (ntot + abs(best))) * pr[c]:
                sv = glr_value(hn + c, v1a[c], w - c, v2a[c], v0)
                if sv > best:
                    best = sv
                    bi = c
    return best, bi


@numba.njit(cache=True, inline="always")
def _history(meta, xs, growing):
    # growing mode: count, mean relative to x[s] and squared deviations of the samples
    # before the window (kept relative to the first sample R0, as glrt_scan's record)
    if not growing:
        return 0.0, 0.0, 0.0
    hn = meta[HN]
    hmean = meta[HS] / hn + (meta[R0] - xs) if hn > 0.0 else 0.0
    return hn, hmean, meta[HM]


@numba.njit(cache=True)
def evaluate(k, scr, blk, meta, inv, coef, inv2, w, lo, hi, growing, var_floor):
    """Eq. (40) at sample k (window [k-w+1, k]); returns (statistic, best n0 or -1).

    ``inv``, ``coef``, ``inv2``: the rows of the stream's constant tables.
    """
    b, nblk, p = layout(w)
    # row views made once here and passed down (each view costs reference counting)
    y = scr[YR]
    gs = scr[GS]
    gm = scr[GM]
    hsa = scr[HSUM]
    hma = scr[HMSQ]
    rinv = scr[RINV]
    v1a = scr[V1]
    v2a = scr[V2]
    s = k - w + 1
    bs = s // b
    bk = k // b
    es = (bs + 1) * b
    hist = _history(meta, y[s % p], growing)
    hsum, hmm = _head(y, hsa, hma, s, es, p, inv, coef)
    an, amean, am = _before_blocks(y, blk, s, bs, bk, b, nblk, p, w, inv, growing, hist, hsum, hmm)
    # tail: backward over the newest block (already done if it is complete)
    kb = bk * b
    if (k + 1) % b != 0:
        backward(scr, kb, k, p, inv, coef)
    tn = k - kb + 1.0
    tq = kb % p
    tmean = gs[tq] * inv[int(tn)]
    tm = gm[tq]
    xk = y[k % p]
    ntot = an + tn
    v0 = _merge(an, amean, am, tn, tmean + (xk - y[tq]), tm, _ninv(ntot, inv, w)) / ntot
    if not v0 > 0.0:
        return 0.0, -1
    floor = var_floor * v0
    _after_blocks(
        y, gs, gm, blk, bs, bk, b, nblk, p, w, inv, tn, tmean + (xk - y[(kb - 1) % p]), tm
    )
    _head_prefix(v1a, hsa, hma, rinv, s, es, p, lo, hi, growing, hist, inv, floor)
    # prefixes of the candidates in the blocks after the head; suffixes of every candidate
    prefix_rows = (scr[FS], scr[FM], scr[NBF], scr[INVB], v1a)
    iv1 = rinv if growing else inv
    _block_variances(
        prefix_rows, (AN, AMEAN, AM), blk, s, bs + 1, bk, b, nblk, lo, hi, iv1, growing, floor
    )
    suffix_rows = (gs, gm, scr[NGF], scr[INVG], v2a)
    _block_variances(
        suffix_rows, (TN, TMEAN, TM), blk, s, bs, bk, b, nblk, lo, hi, inv2, False, floor
    )
    ub = scr[UB]
    pr = scr[PR]
    hn = hist[0]
    _bound(v1a, v2a, scr[N0F], scr[N2F], ub, pr, lo, hi - lo + 1, hn, 1.0 / v0)
    return _best_candidate(v1a, v2a, ub, pr, w, lo, hi, hn, v0, ntot, int(meta[BEST]) - 1)
