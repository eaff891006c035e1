"""The windowed GLRT's per-sample step and its chunk loop (private).

One definition of the step serves ``update`` (one call per sample) and ``run`` (a
compiled loop over the chunk), so both give the same statistic bit for bit. The state
(see :mod:`detectors._window_blocks`) persists between calls: no per-call rebuild.

The scale exponent E is decided per sample from the raw value (its binary exponent,
so tiny values that would underflow after scaling are still seen):

- a sample at or above ``2**(E + SCALE_SPAN)`` re-bases down to its own exponent;
- a sample at or above ``2**(E - SCALE_SPAN)`` is "big" (``meta[LAST_BIG]``);
- sliding mode: when no big sample is left in the window and a nonzero one arrives
  (or the last big one has just left), the scale follows the window's largest sample;
- growing mode: the history keeps every big sample, so the scale only moves up before
  the first nonzero sample (the history is then all zeros).

Between re-bases samples far below the largest may lose digits or underflow once
scaled; their squared deviations are then below the relative variance floor, so the
statistic does not see them, as ``glrt_scan`` does not.
"""

from __future__ import annotations

import numba
import numpy as np

from ._window_blocks import (
    BEST,
    BIG_HI,
    BIG_LO,
    COEF,
    HM,
    HN,
    HS,
    INV,
    INV2,
    LAST_BIG,
    N_SEEN,
    R0,
    SCALE,
    exponent,
    layout,
    push,
    rebase,
    scaled,
)
from ._window_eval import evaluate


@numba.njit(cache=True, inline="always")
def _window_max_exponent(raw, xv, k, w):
    # exponent of the largest of samples k-w+1 .. k (xv is sample k), or None if all zero
    m = abs(xv)
    for i in range(k - w + 1 if k > w - 1 else 0, k):
        a = abs(raw[i % w])
        if a > m:
            m = a
    if m == 0.0:
        return False, 0
    return True, exponent(m)


@numba.njit(cache=True, inline="always")
def _target_scale(xv, k, raw, meta, w, growing):
    """The scale exponent sample ``k`` (raw value ``xv``) must be stored at."""
    a = abs(xv)
    if a >= meta[BIG_LO]:
        if a >= meta[BIG_HI]:
            return exponent(xv)
        return int(meta[SCALE])
    e = int(meta[SCALE])
    if growing:
        return exponent(xv) if xv != 0.0 and meta[LAST_BIG] == -np.inf else e
    gap = k - meta[LAST_BIG]
    if gap < w or (xv == 0.0 and gap > w):
        return e
    found, ex = _window_max_exponent(raw, xv, k, w)
    return ex if found else e


@numba.njit(cache=True, inline="always")
def _enter_history(xold, meta):
    # growing mode: the oldest window sample moves into the history aggregate
    old = xold - meta[R0]
    hn = meta[HN]
    if hn > 0.0:
        d = old - meta[HS] / hn
        meta[HM] += d * d * (hn / (hn + 1.0))
    meta[HS] += old
    meta[HN] = hn + 1.0


@numba.njit(cache=True)
def advance(xv, raw, meta, scr, blk, tab, inv, coef, inv2, w, lo, hi, growing, var_floor):
    """``step`` with the tables' rows given (views made once per chunk by the caller)."""
    b, nblk, p = layout(w)
    k = int(meta[N_SEEN])
    e_new = _target_scale(xv, k, raw, meta, w, growing)
    if e_new != meta[SCALE]:
        rebase(raw, meta, scr, blk, tab, w, growing, e_new)
    e = int(meta[SCALE])
    if abs(xv) >= meta[BIG_LO]:
        meta[LAST_BIG] = k
    xs = scaled(xv, e)
    if k == 0:
        meta[R0] = xs
    pos = k % w
    if growing and k >= w:
        _enter_history(scaled(raw[pos], e), meta)
    raw[pos] = xv
    meta[N_SEEN] = k + 1.0
    push(xs, k, scr, blk, meta, b, nblk, p, inv, coef)
    if k + 1 < w:
        meta[BEST] = -1.0
        return 0.0, -1
    st, bi = evaluate(k, scr, blk, meta, inv, coef, inv2, w, lo, hi, growing, var_floor)
    meta[BEST] = bi
    return st, bi


@numba.njit(cache=True)
def step(xv, raw, meta, scr, blk, tab, w, lo, hi, growing, var_floor):
    """Feed one raw sample; return (statistic, best n0 or -1)."""
    return advance(
        xv, raw, meta, scr, blk, tab, tab[INV], tab[COEF], tab[INV2], w, lo, hi, growing, var_floor
    )


@numba.njit(cache=True)
def update(xv, raw, meta, scr, blk, tab, p):
    """``step`` returning the statistic only, the scalars packed in ``p = [w, lo, hi,
    growing, var_floor]`` (fewer arguments: a cheaper call from Python)."""
    s, _ = advance(
        xv, raw, meta, scr, blk, tab, tab[INV], tab[COEF], tab[INV2],
        int(p[0]), int(p[1]), int(p[2]), p[3] != 0.0, p[4],
    )  # fmt: skip
    return s


@numba.njit(cache=True)
def windowed_process(
    x, raw, meta, scr, blk, tab, w, lo, hi, growing, var_floor, threshold, stat, alarm
):
    """``step`` over a chunk; the alarm is on while the statistic exceeds ``threshold``."""
    inv = tab[INV]
    coef = tab[COEF]
    inv2 = tab[INV2]
    for t in range(x.shape[0]):
        s, _ = advance(
            x[t], raw, meta, scr, blk, tab, inv, coef, inv2, w, lo, hi, growing, var_floor
        )
        stat[t] = s
        alarm[t] = s > threshold
