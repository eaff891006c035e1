"""Exact GLR for a mean shift over every change time since the restart (private).

With standardised samples ``z`` and partial sums ``S_t = z_1 + ... + z_t`` (``S_0 = 0``,
``t`` counted from the last restart), the statistic after sample ``n`` is

.. math:: g_n = \\max_{0 \\le \\tau < n} \\frac{(S_n - S_\\tau)^2}{2 (n - \\tau)},

Lorden's GLR with the post-change mean ``mu`` profiled out. Written as a maximum of
quadratics in ``mu`` (functional pruning, Romano, Eckley, Fearnhead & Rigaill 2023),

.. math:: g_n = \\max_{\\mu} \\max_{\\tau}
          \\left[\\mu (S_n - S_\\tau) - \\mu^2 (n - \\tau)/2\\right],

for a fixed ``mu > 0`` the inner term is, up to terms free of ``tau``, ``-mu (S_tau -
tau mu/2)``: a linear function of the point ``(tau, S_tau)``, largest at a vertex of the
*lower* convex hull of the points ``{(tau, S_tau) : tau < n}``. So the up side (``mu >
0``) needs only the lower hull's vertices, the down side only the upper hull's, and

.. math:: g_n = \\max\\Big(
          \\max_{\\tau \\in \\text{lower}} \\frac{((S_n - S_\\tau)^+)^2}{2(n-\\tau)},
          \\max_{\\tau \\in \\text{upper}} \\frac{((S_\\tau - S_n)^+)^2}{2(n-\\tau)}\\Big)

exactly (a vertex's quadratic has its maximum ``D^2 / (2d)`` at ``mu = D/d``, or 0 when
``D <= 0``). The upper hull is kept as the lower hull of ``(tau, -S_tau)``, so one set of
routines serves both sides.

The hull. Points arrive in increasing ``tau``, so each hull is a stack (Andrew's monotone
chain): a new point pops the vertices that are not strictly below the chord from the
vertex before them to the new point, then is pushed; every point is pushed and popped at
most once, amortised O(1). Collinear points are popped: on a flat stretch of the chain an
end vertex attains the same linear minimum.

The maximum over a hull. The values along the hull need not be unimodal (a long segment
with a small mean followed by one large sample gives a local maximum at each end), so no
binary search on a slope condition is exact. Instead the vertices are scanned from the
newest back, with two exact stopping rules (up side; the down side is its mirror image):

1. every vertex has ``S_n - S_tau <= S_n - min_t S_t =: M`` (the running minimum since the
   restart), so its value is at most ``M^2 / (2 (n - tau))``, which only decreases as
   ``tau`` moves back: stop at the first vertex where this does not beat the best so far;
2. with ``a = mu / 2``, the envelope ``F(a) = max_tau q_tau(2a)`` equals, on each slope
   interval ``[e_j, e_{j+1}]`` of the chain (``e_j`` the slope of the edge into vertex
   ``j``), the quadratic of vertex ``j``, so ``g_n = max_j max_{a in [e_j, e_{j+1}]}
   q_j(2a)``. All vertices older than ``j`` live at ``a <= e_j``, where ``F(a) = 2a max_tau
   (S_n - S_tau - a (n - tau)) <= 2 e_j M``: stop when ``2 e_j M`` does not beat the best
   (in particular at the chain's minimum, ``e_j <= 0``). The vertices scanned are evaluated
   at their unrestricted maximum ``D^2 / (2d)``, which is at most ``max F``, so the result
   is exactly ``max F``.

The comparisons are multiplications (``D^2 > best * 2d``), one division per improvement
only; rounding can make a stop or a comparison err only between values within a few ulp of
each other, so the maximum is exact to a few ulp. Under the null the scan visits about 4
vertices per side and sample (of about 9 on each hull after 2e4 samples); the worst case is
O(hull). Its data-dependent exits cost branch mispredictions, so a hull of at most
:data:`FULL_SCAN` vertices (the null's usual size) is instead evaluated at every vertex in a
loop of fixed length, twice as fast there; the scan serves larger hulls. A drift of the
mean that goes on without an alarm (``h = inf``) fills the hull, and then each sample costs
up to O(HULL_CAP): about 4 us for a noiseless ramp against 0.1 us in control.

Memory. Under the null (exchangeable increments with a continuous law: i.i.d. noise of any
such distribution) the number of edges of the convex minorant of ``n`` steps is distributed
as the number of cycles of a uniform random permutation of ``n`` (Abramson & Pitman 2011;
its mean ``H_n = sum 1/k ~ ln n + 0.58`` is Spitzer & Widom's 1961 result), so a hull holds
about 19 vertices after 8.64e7 samples (24 h at 1 kHz without an alarm) and its variance
is below its mean. Adversarial data (a slow monotone drift of the mean, convex partial
sums) can put every point on a hull, so each hull has a fixed capacity :data:`HULL_CAP`:
when a push finds it full, the oldest quarter of its vertices is dropped. The chain that
remains is exactly the lower hull of the points from its first vertex on (the first vertex
of a monotone chain is never popped), so from then on, until the next restart, that side
is the exact GLR over the change times after the dropped ones (a lower bound of the
unrestricted statistic); ``a[CUTS]`` counts these drops.

State. ``hull`` is a (4, HULL_CAP) array: rows ``TL, SL`` hold the lower hull's change
times and partial sums, rows ``TU, SU`` the upper hull's change times and negated sums;
``a`` holds the scalars below and the parameters. ``glr_hull_process`` (chunks) and
``glr_hull_update`` (one sample) both call ``glr_hull_step``, so ``run`` and ``update`` give
the same statistic bit for bit.
"""

from __future__ import annotations

import numba
import numpy as np

from ._cusum_kernels import Z_LIMIT

#: Vertices each hull holds at most (64 KiB of state for both hulls).
HULL_CAP = 2048
#: Hulls of at most this many vertices are evaluated at every vertex, without the scan's
#: stopping rules: a loop of fixed length is twice as fast as the early exits at the
#: null's ~10-20 vertices (benchmarks/bench_detectors.py), and exact.
FULL_SCAN = 48

TL, SL, TU, SU = 0, 1, 2, 3
# scalars of ``a``: samples since restart, partial sum, lower / upper hull sizes, running
# min / max of the partial sums, capacity drops, largest hull size since reset, parameters
N, S, NLO, NUP, SMIN, SMAX, CUTS, PEAK, MU0, SIGMA, H = range(11)
STATE_LEN = 11


@numba.njit(cache=True, inline="always")
def _side_max(n, s, tau, sums, cnt, lo):
    # max over the chain's vertices of ((s - S_tau)^+)^2 / (2 (n - tau)); lo = min S
    if cnt <= FULL_SCAN:
        # every vertex, without a data-dependent exit (no branch mispredictions)
        best = 0.0
        for j in range(cnt):
            dd = s - sums[j]
            dd = dd if dd > 0.0 else 0.0
            q = dd * dd / (2.0 * (n - tau[j]))
            best = q if q > best else best
        return best
    dm = s - lo
    if dm <= 0.0:
        return 0.0
    dm2 = dm * dm
    best = 0.0
    j = cnt - 1
    tj = tau[j]
    sj = sums[j]
    while True:
        d2 = 2.0 * (n - tj)
        lim = best * d2
        if dm2 <= lim:  # rule 1: no older vertex can beat best
            break
        dd = s - sj
        if dd > 0.0:
            dd2 = dd * dd
            if dd2 > lim:
                best = dd2 / d2
        if j == 0:
            break
        tp = tau[j - 1]
        sp = sums[j - 1]
        rise = sj - sp
        # rule 2: older vertices are active only for mu/2 below this edge's slope
        if rise <= 0.0 or 2.0 * rise * dm <= best * (tj - tp):
            break
        j -= 1
        tj = tp
        sj = sp
    return best


@numba.njit(cache=True, inline="always")
def _push(tau, sums, cnt, t, s, a):
    # push (t, s) onto the lower convex chain holding cnt vertices; return the new count
    tb = tau[cnt - 1]
    sb = sums[cnt - 1]
    while cnt >= 2:
        ta = tau[cnt - 2]
        sa = sums[cnt - 2]
        # keep b if slope(a, b) < slope(b, new); tau differences are exact integers
        if (sb - sa) * (t - tb) < (s - sb) * (tb - ta):
            break
        cnt -= 1
        tb = ta
        sb = sa
    cap = tau.shape[0]
    if cnt == cap:
        q = cap // 4
        for j in range(cap - q):
            tau[j] = tau[j + q]
            sums[j] = sums[j + q]
        cnt -= q
        a[CUTS] += 1.0
    tau[cnt] = t
    sums[cnt] = s
    return cnt + 1


@numba.njit(cache=True, inline="always")
def _restart(tl, sl, tu, su):
    tl[0] = 0.0
    sl[0] = 0.0
    tu[0] = 0.0
    su[0] = 0.0


@numba.njit(cache=True, inline="always")
def glr_hull_step(v, tl, sl, tu, su, a, n, s, nlo, nup, lo, hi, peak, mu0, sigma, h):
    """Feed one raw sample; return ``(g, n, s, nlo, nup, lo, hi, peak)`` after it.

    The scalars of ``a`` travel as arguments (kept in registers by the chunk loop); only the
    rare capacity drop writes ``a[CUTS]``. After an alarm (g > h) the state restarts.
    """
    z = (v - mu0) / sigma
    n = n + 1.0
    s = s + z
    up = _side_max(n, s, tl, sl, nlo, lo)
    dn = _side_max(n, -s, tu, su, nup, -hi)
    g = up if up > dn else dn
    if g > h:
        _restart(tl, sl, tu, su)
        return g, 0.0, 0.0, 1, 1, 0.0, 0.0, peak
    nlo = _push(tl, sl, nlo, n, s, a)
    nup = _push(tu, su, nup, n, -s, a)
    if nlo > peak:
        peak = nlo
    if nup > peak:
        peak = nup
    if s < lo:
        lo = s
    if s > hi:
        hi = s
    return g, n, s, nlo, nup, lo, hi, peak


@numba.njit(cache=True)
def glr_hull_process(x, hull, a, stat, alarm):
    """``glr_hull_step`` over a chunk."""
    tl, sl, tu, su = hull[TL], hull[SL], hull[TU], hull[SU]
    n, s, lo, hi = a[N], a[S], a[SMIN], a[SMAX]
    nlo, nup, peak = int(a[NLO]), int(a[NUP]), int(a[PEAK])
    mu0, sigma, h = a[MU0], a[SIGMA], a[H]
    for t in range(x.shape[0]):
        g, n, s, nlo, nup, lo, hi, peak = glr_hull_step(
            x[t], tl, sl, tu, su, a, n, s, nlo, nup, lo, hi, peak, mu0, sigma, h
        )
        stat[t] = g
        alarm[t] = g > h
    a[N], a[S], a[SMIN], a[SMAX] = n, s, lo, hi
    a[NLO], a[NUP], a[PEAK] = nlo, nup, peak


@numba.njit(cache=True)
def glr_hull_update(v, hull, a):
    """One sample (as ``glr_hull_process``); NaN, state untouched, if ``v`` is refused."""
    if not abs(v - a[MU0]) / a[SIGMA] <= Z_LIMIT:
        return np.nan
    g, a[N], a[S], nlo, nup, a[SMIN], a[SMAX], peak = glr_hull_step(
        v, hull[TL], hull[SL], hull[TU], hull[SU], a, a[N], a[S], int(a[NLO]), int(a[NUP]),
        a[SMIN], a[SMAX], int(a[PEAK]), a[MU0], a[SIGMA], a[H],
    )  # fmt: skip
    a[NLO], a[NUP], a[PEAK] = nlo, nup, peak
    return g


def new_state(mu0: float, sigma: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """A fresh ``(hull, a)`` pair: only the point (0, 0) on both hulls."""
    hull = np.zeros((4, HULL_CAP))
    a = np.zeros(STATE_LEN)
    a[MU0] = mu0
    a[SIGMA] = sigma
    a[H] = h
    a[NLO] = a[NUP] = a[PEAK] = 1.0
    return hull, a
