"""Compiled kernels of Eq. (41), the hysteresis alarm and the adaptive GLRT stream (private).

Each ``*_step`` is the one definition of its recursion: the chunk loops call it, and the
single-sample entries used by ``update`` call it too, so streaming and batch results are
identical.
"""

from __future__ import annotations

import numba
import numpy as np

from ._window_blocks import COEF, INV, INV2, N_SEEN
from ._window_stream import advance

# Layout of the adaptive state vector ``ad``.
GAMMA, G, ALARM = 0, 1, 2


@numba.njit(cache=True)
def eq41_step(xk, gamma, g, delta, h):
    """Eq. (41): the adaptive threshold and the clipped CUSUM; returns (gamma_k, g_k)."""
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
    """Two-threshold alarm: on above h1, off below h2, held in between."""
    if state:
        return g >= h2
    return g > h1


@numba.njit(cache=True)
def adaptive_cusum_kernel(x, delta, h, gamma0):
    out = np.empty(x.shape[0])
    gamma = gamma0
    g = 0.0
    for t in range(x.shape[0]):
        gamma, g = eq41_step(x[t], gamma, g, delta, h)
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
def hysteresis_update(g, st):
    """One sample of ``hysteresis_process``; ``st = [alarm, h1, h2]``."""
    a = hysteresis_step(g, st[0] != 0.0, st[1], st[2])
    st[0] = 1.0 if a else 0.0
    return a


@numba.njit(cache=True, inline="always")
def _adaptive_advance(s, meta, ad, w, delta, h, h1, h2):
    # Eq. (41) starts once the window is full (the GLRT's warm-up statistic is no datum)
    if meta[N_SEEN] >= w:
        ad[GAMMA], ad[G] = eq41_step(s, ad[GAMMA], ad[G], delta, h)
    a = hysteresis_step(ad[G], ad[ALARM] != 0.0, h1, h2)
    ad[ALARM] = 1.0 if a else 0.0
    return ad[G], a


@numba.njit(cache=True)
def adaptive_sample(xv, raw, meta, scr, blk, tab, ad, w, lo, hi, growing, vf, delta, h, h1, h2):
    """Windowed GLRT -> Eq. (41) -> hysteresis for one sample; returns (g, alarm, glrt)."""
    inv, coef, inv2 = tab[INV], tab[COEF], tab[INV2]
    s, _ = advance(xv, raw, meta, scr, blk, tab, inv, coef, inv2, w, lo, hi, growing, vf)
    g, a = _adaptive_advance(s, meta, ad, w, delta, h, h1, h2)
    return g, a, s


@numba.njit(cache=True)
def adaptive_update(xv, raw, meta, scr, blk, tab, ad, p):
    """``adaptive_sample`` returning g only, with the scalars packed in ``p = [w, lo, hi,
    growing, var_floor, delta, h, h1, h2]`` (fewer arguments: a cheaper call from Python)."""
    inv, coef, inv2 = tab[INV], tab[COEF], tab[INV2]
    w = int(p[0])
    s, _ = advance(
        xv, raw, meta, scr, blk, tab, inv, coef, inv2, w, int(p[1]), int(p[2]), p[3] != 0.0, p[4]
    )
    g, _ = _adaptive_advance(s, meta, ad, w, p[5], p[6], p[7], p[8])
    return g


# nogil: nhms_env.experiments analyses several records at once, one thread each
@numba.njit(cache=True, nogil=True)
def adaptive_process(
    x, raw, meta, scr, blk, tab, ad, w, lo, hi, growing, vf, delta, h, h1, h2, stat, alarm, glrt
):
    """``adaptive_sample`` over a chunk."""
    inv, coef, inv2 = tab[INV], tab[COEF], tab[INV2]
    for t in range(x.shape[0]):
        s, _ = advance(x[t], raw, meta, scr, blk, tab, inv, coef, inv2, w, lo, hi, growing, vf)
        g, a = _adaptive_advance(s, meta, ad, w, delta, h, h1, h2)
        stat[t] = g
        alarm[t] = a
        glrt[t] = s
