"""Storage of the windowed GLRT's stream: block statistics, pushes, rebuilds, scale (private).

At sample k the window is ``[s, k]`` (``s = k - window + 1``) and every candidate jump j
needs the statistics of its prefix ``[s, j)`` (in growing mode ``[0, j)``) and of its
suffix ``[j, k]``. Absolute time is cut into blocks of ``B`` samples, and per sample
position the stream keeps the within-block forward statistics of ``[block start, i)`` and
backward statistics of ``[i, block end)``, each computed once (forward as samples arrive,
backward when a block is complete). :mod:`detectors._window_eval` merges them into every
candidate's prefix and suffix.

Everything is sums of non-negative terms (Youngs-Cramer updates, as in
:mod:`detectors._glrt_kernels`); nothing is subtracted from a running sum and nothing is
down-dated, so there is no drift over long streams. Within-block statistics are taken
relative to a raw sample of the block (forward: its first, backward: its last), so a DC
level far above the noise costs no digits.

Scale. Samples enter the statistics multiplied by ``2**-E`` (``E`` in ``meta[SCALE]``,
0 at the start). A power of two is exact in binary floating point and the statistic
depends only on ratios of variances, so the statistic does not depend on ``E`` at all,
bit for bit, as long as nothing overflows or underflows; ``E`` only keeps the scaled
samples inside ``[2**-SCALE_SPAN, 2**SCALE_SPAN)`` where squares and sums of squares of
deviations cannot overflow or underflow. Ordinary data (magnitudes 1e-77 to 1e77) never
leave that range and keep ``E = 0``. When a sample would leave it, the stream is
re-based: ``E`` changes, the scratch is rebuilt from the raw window (kept unscaled in
``raw``) and the growing-mode history aggregate is multiplied by the exact power of two.

State (all arrays, so that a state is plain data that numba and ``copy.deepcopy`` handle):
``raw`` (last ``window`` samples, unscaled), ``meta`` (the numbers below), ``scr``
(per-slot rows, slot = sample index mod ``P``), ``blk`` (per-block rows) and ``tab``
(constant tables). Memory is bounded by the window.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._glrt_kernels import youngs_cramer

# Layout of ``meta``.
N_SEEN, R0, HN, HS, HM, BEST, SCALE, BIG_LO, BIG_HI, LAST_BIG, CN, CS, CM = range(13)
META_SIZE = 13
# (R0, HN, HS, HM: growing-mode history reference, count, sum and squared deviations;
# BEST: last maximising n0 or -1; SCALE: the exponent E; BIG_LO, BIG_HI: a raw sample
# with BIG_LO <= |x| is "big" (binary exponent >= E - SCALE_SPAN), one with
# |x| >= BIG_HI too big (exponent > E + SCALE_SPAN); LAST_BIG: index of the last big
# sample, -inf if none; CN, CS, CM: running forward statistics of the newest block.)

#: Scaled samples are kept below 2**SCALE_SPAN and, while the window holds any, the
#: largest at or above 2**-SCALE_SPAN. Squared deviations then stay within ~2**(+-620).
SCALE_SPAN = 256

# Rows of the per-slot scratch.
YR, FS, FM, GS, GM, RINV = 0, 1, 2, 3, 4, 5
# Rows indexed by the candidate offset n0 (length P >= window + 1).
V1, V2, UB, PR, HSUM, HMSQ = 6, 7, 8, 9, 10, 11
# Static per-slot rows: position t in the block as a float, 1/t, B - t and 1/(B - t).
NBF, INVB, NGF, INVG = 12, 13, 14, 15
# Static rows indexed by n0: n0 and window - n0 as floats (integer-to-float conversions
# of unsigned indices do not vectorise).
N0F, N2F = 16, 17
NROWS = 18
# Rows of the per-block scratch (block index mod NBLK).
BFS, BFM, AN, AMEAN, AM, TN, TMEAN, TM = range(8)
NBROWS = 8
# Rows of ``tab``: inv[j] = 1/j (inv[0] = 0), coef[j] = j/(j+1), inv2[n0] = 1/(window - n0).
INV, COEF, INV2 = 0, 1, 2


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
def new_stream(w):
    """The arrays of a fresh stream: ``(raw, meta, scr, blk, tab)``."""
    b, nblk, p = layout(w)
    meta = np.zeros(META_SIZE)
    meta[BEST] = -1.0
    meta[LAST_BIG] = -np.inf
    set_scale(meta, np.int64(0))  # not a literal 0: one specialisation, as set_scale(meta, e)
    scr = np.zeros((NROWS, p))
    for q in range(p):
        t = q % b
        scr[NBF, q] = t
        scr[INVB, q] = 1.0 / t if t > 0 else 0.0
        scr[NGF, q] = b - t
        scr[INVG, q] = 1.0 / (b - t)
    for c in range(w + 1):
        scr[N0F, c] = c
        scr[N2F, c] = w - c
    tab = np.zeros((3, w + 1))
    for j in range(1, w + 1):
        tab[INV, j] = 1.0 / j
        tab[COEF, j] = j / (j + 1.0)
    for n0 in range(w):
        tab[INV2, n0] = 1.0 / (w - n0)
    return np.zeros(w), meta, scr, np.zeros((NBROWS, nblk)), tab


@numba.njit(cache=True)
def set_scale(meta, e):
    """Set the scale exponent and the raw-magnitude bounds of big and too-big samples.

    The bounds are powers of two; beyond the float range they saturate at 0 (held at the
    smallest subnormal, so that 0 is never big) and inf (nothing is too big), which is
    what the exponent comparison would say.
    """
    meta[SCALE] = e
    meta[BIG_LO] = max(math.ldexp(1.0, e - SCALE_SPAN - 1), 5e-324)
    meta[BIG_HI] = math.ldexp(1.0, e + SCALE_SPAN) if e + SCALE_SPAN < 1024 else np.inf


@numba.njit(cache=True, inline="always")
def scaled(v, e):
    """``v * 2**-e``, exactly where the result is a normal number."""
    if e == 0:
        return v
    return math.ldexp(v, -e)


@numba.njit(cache=True, inline="always")
def exponent(v):
    """The binary exponent of a nonzero ``v``: ``|v| = m * 2**e`` with 0.5 <= m < 1."""
    return math.frexp(v)[1]


@numba.njit(cache=True, inline="always")
def backward(scr, first, last, p, inv, coef):
    """Within-block backward statistics of [i, last] for i = last .. first.

    Relative to the sample at ``last``.
    """
    y = scr[YR]
    ref = y[last % p]
    gs = scr[GS]
    gm = scr[GM]
    s = 0.0
    m = 0.0
    c = 0
    for i in range(last, first - 1, -1):
        q = i % p
        s, m = youngs_cramer(y[q] - ref, s, m, inv[c], coef[c])
        c += 1
        gs[q] = s
        gm[q] = m


@numba.njit(cache=True, inline="always")
def push(xs, i, scr, blk, meta, b, nblk, p, inv, coef):
    """Store scaled sample ``i`` and its within-block forward statistics.

    Relative to the block's first sample; completes the block's backward statistics
    when ``i`` is its last sample.
    """
    q = i % p
    scr[YR, q] = xs
    scr[RINV, q] = 1.0 / i if i > 0 else 0.0
    if i % b == 0:
        meta[CN] = 0.0
        meta[CS] = 0.0
        meta[CM] = 0.0
    c = int(meta[CN])
    y = xs - scr[YR, (i - i % b) % p]
    scr[FS, q] = meta[CS]
    scr[FM, q] = meta[CM]
    meta[CS], meta[CM] = youngs_cramer(y, meta[CS], meta[CM], inv[c], coef[c])
    meta[CN] = c + 1.0
    if c + 1 == b:
        bq = (i // b) % nblk
        blk[BFS, bq] = meta[CS]
        blk[BFM, bq] = meta[CM]
        backward(scr, i - b + 1, i, p, inv, coef)


@numba.njit(cache=True)
def rebuild(raw, meta, scr, blk, tab, w, first, n):
    """Recompute the scratch of samples [first, n) from ``raw`` at the current scale.

    Replaying the pushes from a block start reproduces every incremental value; the
    partly covered oldest block only needs its backward statistics. ``[first, n)`` must
    hold a block start (it does when it covers ``window - 1`` samples, or starts at 0).
    """
    b, nblk, p = layout(w)
    e = int(meta[SCALE])
    inv = tab[INV]
    coef = tab[COEF]
    start = (first + b - 1) // b * b
    for i in range(first, n):
        scr[YR, i % p] = scaled(raw[i % w], e)
    for i in range(start, n):
        push(scaled(raw[i % w], e), i, scr, blk, meta, b, nblk, p, inv, coef)
    if start > first:
        backward(scr, first, start - 1, p, inv, coef)
        for i in range(first, start):
            scr[RINV, i % p] = 1.0 / i if i > 0 else 0.0


@numba.njit(cache=True)
def rebase(raw, meta, scr, blk, tab, w, growing, e_new):
    """Change the scale exponent to ``e_new`` before the next sample is pushed.

    The history aggregate (growing mode) is multiplied by the exact power of two; the
    scratch of the samples that stay in the window is rebuilt from ``raw``.
    """
    d = e_new - int(meta[SCALE])
    set_scale(meta, e_new)
    if growing:
        meta[R0] = math.ldexp(meta[R0], -d)
        meta[HS] = math.ldexp(meta[HS], -d)
        meta[HM] = math.ldexp(meta[HM], -2 * d)
    n = int(meta[N_SEEN])
    if n == 0:
        return
    first = n - w + 1 if n > w - 1 else 0
    rebuild(raw, meta, scr, blk, tab, w, first, n)
    meta[LAST_BIG] = -np.inf
    for i in range(first, n):
        if abs(raw[i % w]) >= meta[BIG_LO]:
            meta[LAST_BIG] = i
