"""Streaming engine of the windowed GLRT (private).

At sample k the window is ``[s, k]`` (``s = k - window + 1``) and every
candidate jump j needs the statistics of its prefix ``[s, j)`` (in growing
mode ``[0, j)``) and of its suffix ``[j, k]``. Recomputing both with two
serial passes per sample costs two dependent chains of ``window`` steps.
Instead, absolute time is cut into blocks of ``B`` samples, and per sample
position the engine keeps the within-block forward statistics of
``[block start, i)`` and backward statistics of ``[i, block end)``, each
computed once (forward as samples arrive, backward when a block is complete).
A prefix is then one Chan merge of "everything before the block" (a running
block-level aggregate) with the within-block forward part, a suffix one
merge of the within-block backward part with "everything after the block";
those per-candidate merges are independent and vectorise. Only short serial
pieces remain: the head of the oldest block (from s to its end, <= B
samples), the tail of the newest block (<= B) and the block-level running
merges (~window/B each way).

Everything is sums of non-negative terms (Youngs-Cramer updates and Chan's
pairwise merge, as in :mod:`detectors._glrt_kernels`); nothing is
subtracted from a running sum and nothing is down-dated, so there is no
drift over long streams, and an exactly constant segment still gives a
segment variance of order eps**2 (below the relative variance floor), as in
``glrt_scan``. Within-block statistics are taken relative to a raw sample of
the block (forward: its first, backward: its last), block-level aggregates
relative to a sample next to them, so a DC level far above the noise, or far
from where the stream started, costs no digits. Only the growing-mode history
is relative to the stream's first sample, as ``glrt_scan`` of the record is.

The persistent state is only the window buffer and ``meta`` (so memory is
bounded by the window). The per-position statistics are scratch: rebuilt
from the buffer at the start of every chunk, by the same loops in the same
order as the incremental updates, so ``run`` equals ``update`` sample by
sample bit for bit.
"""

from __future__ import annotations

import numba
import numpy as np

# Layout of the windowed GLRT's ``meta`` state vector.
N_SEEN, POS, R0, HN, HS, HM, BEST = 0, 1, 2, 3, 4, 5, 6
META_SIZE = 7

# Rows of the per-slot scratch (slot = absolute sample index mod P).
_YR, _FS, _FM, _GS, _GM, _RINV = 0, 1, 2, 3, 4, 5
# Rows indexed by the candidate offset n0 (length P >= window + 1).
_V1, _V2, _UB, _PR, _HS, _HM = 6, 7, 8, 9, 10, 11
# Static per-slot rows: position t in the block as a float, 1/t, B - t and 1/(B - t).
_NBF, _INVB, _NGF, _INVG = 12, 13, 14, 15
# Static rows indexed by n0: n0 and window - n0 as floats (integer-to-float
# conversions of unsigned indices do not vectorise).
_N0F, _N2F = 16, 17
_NROWS = 18
# Rows of the per-block scratch (block index mod NBLK).
_BFS, _BFM, _AN, _AMEAN, _AM, _TN, _TMEAN, _TM = 0, 1, 2, 3, 4, 5, 6, 7
_NBROWS = 8
# Running forward statistics of the newest block: count, sum, squared deviations.
_CN, _CS, _CM = 0, 1, 2


@numba.njit(cache=True)
def layout(w):
    """Block size B, ring length in blocks and ring length P (a multiple of B)."""
    b = int(np.sqrt(8.0 * w))
    if b > w - 1:
        b = w - 1
    if b < 1:
        b = 1
    nblk = (w + b - 1) // b + 3
    return b, nblk, nblk * b


@numba.njit(cache=True)
def tables(w):
    """inv[j] = 1/j, coef[j] = j/(j+1) and inv2[n0] = 1/(w - n0); entry 0 of inv is 0."""
    inv = np.empty(w + 1)
    coef = np.empty(w + 1)
    inv2 = np.zeros(w + 1)
    inv[0] = 0.0
    coef[0] = 0.0
    for j in range(1, w + 1):
        inv[j] = 1.0 / j
        coef[j] = j / (j + 1.0)
    for n0 in range(w):
        inv2[n0] = 1.0 / (w - n0)
    return inv, coef, inv2


@numba.njit(cache=True)
def new_engine(w):
    """Scratch arrays of one windowed GLRT: (per-slot rows, per-block rows, running block)."""
    b, nblk, p = layout(w)
    scr = np.zeros((_NROWS, p))
    for q in range(p):
        t = q % b
        scr[_NBF, q] = t
        scr[_INVB, q] = 1.0 / t if t > 0 else 0.0
        scr[_NGF, q] = b - t
        scr[_INVG, q] = 1.0 / (b - t)
    for c in range(w + 1):
        scr[_N0F, c] = c
        scr[_N2F, c] = w - c
    return scr, np.zeros((_NBROWS, nblk)), np.zeros(3)


@numba.njit(cache=True)
def _ninv(n, inv, w):
    if n <= w:
        return inv[int(n)]
    return 1.0 / n


@numba.njit(cache=True)
def _merge(na, ma_mean, ma, nb, mb_mean, mb, inv_nab):
    # Chan's pairwise merge from means: squared deviations of the union.
    d = mb_mean - ma_mean
    return ma + mb + d * d * (na * nb * inv_nab)


@numba.njit(cache=True)
def _backward(scr, first, last, p, inv, coef):
    # Within-block backward statistics of [i, last] for i = last .. first,
    # relative to the sample at ``last``.
    y = scr[_YR]
    ref = y[last % p]
    gs = scr[_GS]
    gm = scr[_GM]
    s = 0.0
    m = 0.0
    c = 0
    for i in range(last, first - 1, -1):
        q = i % p
        v = y[q] - ref
        d = v - s * inv[c]
        m += d * d * coef[c]
        s += v
        c += 1
        gs[q] = s
        gm[q] = m


@numba.njit(cache=True)
def _push(x, i, scr, blk, run, b, nblk, p, inv, coef):
    # Store sample i and its within-block forward statistics, relative to the
    # block's first sample.
    q = i % p
    scr[_YR, q] = x
    scr[_RINV, q] = 1.0 / i if i > 0 else 0.0
    if i % b == 0:
        run[_CN] = 0.0
        run[_CS] = 0.0
        run[_CM] = 0.0
    c = int(run[_CN])
    y = x - scr[_YR, (i - i % b) % p]
    scr[_FS, q] = run[_CS]
    scr[_FM, q] = run[_CM]
    d = y - run[_CS] * inv[c]
    run[_CM] += d * d * coef[c]
    run[_CS] += y
    run[_CN] = c + 1.0
    if c + 1 == b:
        bq = (i // b) % nblk
        blk[_BFS, bq] = run[_CS]
        blk[_BFM, bq] = run[_CM]
        _backward(scr, i - b + 1, i, p, inv, coef)


@numba.njit(cache=True)
def rebuild(buf, meta, w, scr, blk, run, inv, coef):
    """Recompute the scratch from the state (buffer of the last w samples)."""
    b, nblk, p = layout(w)
    n = int(meta[N_SEEN])
    if n == 0:
        return
    first = n - w if n > w else 0
    # replaying the pushes from a block start reproduces every incremental value
    start = (first + b - 1) // b * b
    for i in range(first, n):
        scr[_YR, i % p] = buf[i % w]
    for i in range(start, n):
        _push(buf[i % w], i, scr, blk, run, b, nblk, p, inv, coef)
    if start > first:
        # the oldest, partly retained block: backward statistics for the retained samples
        _backward(scr, first, start - 1, p, inv, coef)
        for i in range(first, start):
            q = i % p
            scr[_RINV, q] = 1.0 / i if i > 0 else 0.0


# The per-candidate loops index whole arrays with unsigned offsets: numba then
# emits no negative-index wraparound, the loops vectorise, and no array views
# (whose reference counting costs more than a short loop) are created.


@numba.njit(cache=True)
def _prefix_block(fs, fm, nbf, invb, invn, out, q0, c0, cnt, na, amean, am, floor):
    # prefix = merge(A, within-block forward part); invn[c0 + t] = 1/(prefix length)
    uq = np.uint64(q0)
    uc = np.uint64(c0)
    for t in range(np.uint64(cnt)):
        q = uq + t
        c = uc + t
        d = fs[q] * invb[q] - amean
        ic = invn[c]
        v = (am + fm[q] + d * d * (na * nbf[q] * ic)) * ic
        out[c] = v if v > floor else floor


@numba.njit(cache=True)
def _prefix_block_g(fs, fm, nbf, invb, rinv, out, q0, c0, cnt, na, amean, am, floor):
    # growing mode: the prefix length is the absolute index j, 1/j kept per slot
    uq = np.uint64(q0)
    uc = np.uint64(c0)
    for t in range(np.uint64(cnt)):
        q = uq + t
        c = uc + t
        d = fs[q] * invb[q] - amean
        ic = rinv[q]
        v = (am + fm[q] + d * d * (na * nbf[q] * ic)) * ic
        out[c] = v if v > floor else floor


@numba.njit(cache=True)
def _suffix_block(gs, gm, ngf, invg, inv2, out, q0, c0, cnt, nt, tmean, tm, floor):
    # suffix = merge(within-block backward part, T); inv2[c] = 1/(suffix length)
    uq = np.uint64(q0)
    uc = np.uint64(c0)
    for t in range(np.uint64(cnt)):
        q = uq + t
        c = uc + t
        d = tmean - gs[q] * invg[q]
        ic = inv2[c]
        v = (gm[q] + tm + d * d * (ngf[q] * nt * ic)) * ic
        out[c] = v if v > floor else floor


@numba.njit(cache=True)
def _bound(v1a, v2a, n0f, n2f, num, den, c0, cnt, hn, iv0):
    # Upper bound num/den (den > 0) of n1 ln(v0/v1) + n2 ln(v0/v2). A separate
    # loop: with more arrays in one loop the compiler's runtime alias checks
    # give up and the loop stays scalar.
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


@numba.njit(cache=True)
def _glr_value(n1, v1, n2, v2, v0):
    return n1 * np.log(v0 / v1) + n2 * np.log(v0 / v2)


@numba.njit(cache=True)
def evaluate(k, scr, blk, meta, w, lo, hi, growing, var_floor, inv, coef, inv2):
    """Eq. (40) at sample k (window [k-w+1, k]); returns (statistic, best n0 or -1)."""
    b, nblk, p = layout(w)
    y = scr[_YR]
    fs = scr[_FS]
    fm = scr[_FM]
    gs = scr[_GS]
    gm = scr[_GM]
    rinv = scr[_RINV]
    v1a = scr[_V1]
    v2a = scr[_V2]
    hsa = scr[_HS]
    hma = scr[_HM]
    nbf = scr[_NBF]
    invb = scr[_INVB]
    ngf = scr[_NGF]
    invg = scr[_INVG]
    s = k - w + 1
    bs = s // b
    bk = k // b
    # Each aggregate's mean is kept relative to a nearby raw sample (the head's
    # to x[s], A_b's to the first sample of block b, T_b's to the last), so no
    # precision is lost however far the level has moved since the stream began;
    # references are changed by adding raw-sample differences.
    xs = y[s % p]
    xk = y[k % p]
    hn = meta[HN] if growing else 0.0
    # history mean relative to x[s] (the history is kept relative to R0, as glrt_scan)
    hmean = meta[HS] / hn + (meta[R0] - xs) if hn > 0.0 else 0.0
    hm = meta[HM] if growing else 0.0

    # head: forward from s to the end of its block
    es = (bs + 1) * b
    hsum = 0.0
    hmm = 0.0
    for c in range(es - s):
        hsa[c] = hsum
        hma[c] = hmm
        v = y[(s + c) % p] - xs
        d = v - hsum * inv[c]
        hmm += d * d * coef[c]
        hsum += v
    nh = es - s
    # A_b: statistics of everything before block b (history, head, full blocks)
    an = hn + nh
    if growing:
        ian = _ninv(an, inv, w)
        am = _merge(hn, hmean, hm, nh, hsum * inv[nh], hmm, ian)
        amean = hmean + (hsum * inv[nh] - hmean) * (nh * ian)
    else:
        am = hmm
        amean = hsum * inv[nh]
    amean += xs - y[es % p]
    for bb in range(bs + 1, bk + 1):
        bq = bb % nblk
        blk[_AN, bq] = an
        blk[_AMEAN, bq] = amean
        blk[_AM, bq] = am
        if bb < bk:
            nn = an + b
            inn = _ninv(nn, inv, w)
            bmean = blk[_BFS, bq] * inv[b]
            am = _merge(an, amean, am, b, bmean, blk[_BFM, bq], inn)
            amean = amean + (bmean - amean) * (b * inn)
            amean += y[(bb * b) % p] - y[(bb * b + b) % p]
            an = nn
    # tail: backward over the newest block (already done if it is complete)
    kb = bk * b
    if (k + 1) % b != 0:
        _backward(scr, kb, k, p, inv, coef)
    tn = k - kb + 1.0
    tq = kb % p
    tmean = gs[tq] * inv[int(tn)]
    tm = gm[tq]
    ntot = an + tn
    v0 = _merge(an, amean, am, tn, tmean + (xk - y[tq]), tm, _ninv(ntot, inv, w)) / ntot
    if not v0 > 0.0:
        return 0.0, -1
    floor = var_floor * v0
    # T_b: statistics of everything after block b up to k
    bq = bk % nblk
    blk[_TN, bq] = 0.0
    blk[_TMEAN, bq] = 0.0
    blk[_TM, bq] = 0.0
    tmean += xk - y[(kb - 1) % p]
    for bb in range(bk - 1, bs - 1, -1):
        bq = bb % nblk
        blk[_TN, bq] = tn
        blk[_TMEAN, bq] = tmean
        blk[_TM, bq] = tm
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

    # prefix variances, head block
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
    # prefix variances, later blocks: one merge per candidate
    for bb in range(bs + 1, bk + 1):
        j0 = max(bb * b, s + lo)
        j1 = min(bb * b + b - 1, s + hi) + 1
        if j0 >= j1:
            continue
        bq = bb % nblk
        q0 = bq * b + (j0 - bb * b)
        if growing:
            _prefix_block_g(
                fs,
                fm,
                nbf,
                invb,
                rinv,
                v1a,
                q0,
                j0 - s,
                j1 - j0,
                blk[_AN, bq],
                blk[_AMEAN, bq],
                blk[_AM, bq],
                floor,
            )
        else:
            _prefix_block(
                fs,
                fm,
                nbf,
                invb,
                inv,
                v1a,
                q0,
                j0 - s,
                j1 - j0,
                blk[_AN, bq],
                blk[_AMEAN, bq],
                blk[_AM, bq],
                floor,
            )
    # suffix variances, one merge per candidate, and the bound used for screening
    # below: with u = v/v0 per segment, -ln u <= (1 - u**2)/(2u) for u <= 1 and
    # -ln u <= 2(1 - u)/(1 + u) for u >= 1; both are tight to third order at
    # u = 1 (the tangent bound u - 1 >= ln u is only second-order tight and
    # passes ~15x more candidates). Kept as a fraction num/den, no division.
    ub = scr[_UB]
    pr = scr[_PR]
    iv0 = 1.0 / v0
    for bb in range(bs, bk + 1):
        j0 = max(bb * b, s + lo)
        j1 = min(bb * b + b - 1, s + hi) + 1
        if j0 >= j1:
            continue
        bq = bb % nblk
        q0 = bq * b + (j0 - bb * b)
        _suffix_block(
            gs,
            gm,
            ngf,
            invg,
            inv2,
            v2a,
            q0,
            j0 - s,
            j1 - j0,
            blk[_TN, bq],
            blk[_TMEAN, bq],
            blk[_TM, bq],
            floor,
        )
    _bound(v1a, v2a, scr[_N0F], scr[_N2F], ub, pr, lo, hi - lo + 1, hn, iv0)

    # logarithms only where the bound can beat the running maximum, seeded with
    # the previous maximiser (one sample older now)
    best = -np.inf
    bi = -1
    prev = int(meta[BEST]) - 1
    if prev >= lo and prev <= hi:
        best = _glr_value(hn + prev, v1a[prev], w - prev, v2a[prev], v0)
        bi = prev
    for b0 in range(lo, hi + 1, 32):
        cnt = min(32, hi + 1 - b0)
        # the margin covers the rounding of bound and statistic (~ntot*eps)
        thr = best - 1e-11 * (ntot + abs(best))
        if _count_above(ub, pr, b0, cnt, thr) == 0:
            continue
        for c in range(b0, b0 + cnt):
            if ub[c] > (best - 1e-11 * (ntot + abs(best))) * pr[c]:
                sv = _glr_value(hn + c, v1a[c], w - c, v2a[c], v0)
                if sv > best:
                    best = sv
                    bi = c
    return best, bi


@numba.njit(cache=True)
def step(xv, buf, meta, scr, blk, run, inv, coef, inv2, w, lo, hi, growing, var_floor):
    """Feed one sample; return (statistic, best n0 or -1)."""
    b, nblk, p = layout(w)
    if meta[N_SEEN] == 0.0:
        meta[R0] = xv
    pos = int(meta[POS])
    if growing and meta[N_SEEN] >= w:
        # the oldest window sample moves into the history aggregate
        old = buf[pos] - meta[R0]
        hn = meta[HN]
        if hn > 0.0:
            d = old - meta[HS] / hn
            meta[HM] += d * d * (hn / (hn + 1.0))
        meta[HS] += old
        meta[HN] = hn + 1.0
    buf[pos] = xv
    buf[pos + w] = xv
    pos = pos + 1
    if pos == w:
        pos = 0
    meta[POS] = pos
    k = int(meta[N_SEEN])
    meta[N_SEEN] += 1.0
    _push(xv, k, scr, blk, run, b, nblk, p, inv, coef)
    if k + 1 < w:
        meta[BEST] = -1.0
        return 0.0, -1
    st, bi = evaluate(k, scr, blk, meta, w, lo, hi, growing, var_floor, inv, coef, inv2)
    meta[BEST] = bi
    return st, bi


@numba.njit(cache=True)
def windowed_process(
    x, buf, meta, window, n0_min, n0_max, growing, var_floor, threshold, stat, alarm, best
):
    w = window
    scr, blk, run = new_engine(w)
    inv, coef, inv2 = tables(w)
    rebuild(buf, meta, w, scr, blk, run, inv, coef)
    for t in range(x.shape[0]):
        s, bi = step(
            x[t], buf, meta, scr, blk, run, inv, coef, inv2, w, n0_min, n0_max, growing, var_floor
        )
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
    scr, blk, run = new_engine(w)
    inv, coef, inv2 = tables(w)
    rebuild(buf, meta, w, scr, blk, run, inv, coef)
    for t in range(x.shape[0]):
        s, _bi = step(
            x[t], buf, meta, scr, blk, run, inv, coef, inv2, w, n0_min, n0_max, growing, var_floor
        )
        glrt[t] = s
        if meta[N_SEEN] >= w:
            ad[0], ad[1] = adaptive_step(s, ad[0], ad[1], delta, h)
        a = hysteresis_step(ad[1], ad[2] != 0.0, h1, h2)
        ad[2] = 1.0 if a else 0.0
        stat[t] = ad[1]
        alarm[t] = a
