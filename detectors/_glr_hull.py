"""Exact GLR for a mean shift over every change time since the restart (private).

With standardised samples ``z`` and partial sums ``S_t = z_1 + ... + z_t`` (``S_0 = 0``,
``t`` counted from the last restart), the statistic after sample ``n`` is

.. math:: g_n = \\max_{0 \\le \\tau < n} \\frac{(S_n - S_\\tau)^2}{2 (n - \\tau)},

Lorden's GLR with the post-change mean ``mu`` profiled out. Written as a maximum of
quadratics in ``mu`` (functional pruning, Romano, Eckley, Fearnhead & Rigaill 2023),

.. math:: g_n = \\max_{\\mu} \\max_{\\tau} \\left[\\mu (S_n - S_\\tau) - \\mu^2 (n - \\tau)/2\\right],

for a fixed ``mu > 0`` the inner term is, up to terms free of ``tau``, ``-mu (S_tau -
tau mu/2)``: a linear function of the point ``(tau, S_tau)``, largest at a vertex of the
*lower* convex hull of the points ``{(tau, S_tau) : tau < n}``. So the up side (``mu >
0``) needs only the lower hull's vertices, the down side only the upper hull's, and

.. math:: g_n = \\max\\Big(\\max_{\\tau \\in \\text{lower}} \\frac{((S_n - S_\\tau)^+)^2}
          {2(n-\\tau)}, \\max_{\\tau \\in \\text{upper}} \\frac{((S_\\tau - S_n)^+)^2}{2(n-\\tau)}\\Big)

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
newest back, with an exact stopping rule: every vertex ``tau`` has ``S_n - S_tau <= S_n -
min_t S_t`` (the running minimum since the restart), so its value is at most ``(S_n -
min S)^2 / (2 (n - tau))``, which decreases as ``tau`` moves back; the scan stops at the
first vertex whose bound does not beat the best value so far. Rounding is monotone, so the
floating-point bound dominates the floating-point value and the stop is exact.
The cost is O(hull) per sample at worst, usually a few vertices.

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

TL, SL, TU, SU = 0, 1, 2, 3
# scalars of ``a``: samples since restart, partial sum, lower / upper hull sizes, running
# min / max of the partial sums, capacity drops, largest hull size since reset, parameters
N, S, NLO, NUP, SMIN, SMAX, CUTS, PEAK, MU0, SIGMA, H = range(11)
STATE_LEN = 11


@numba.njit(cache=True, inline="always")
def _side_max(n, s, hull, rt, rs, cnt, lo):
    # max over the vertices (rows rt, rs) of ((s - S_tau)^+)^2 / (2 (n - tau)); lo = min S
    dm = s - lo
    if dm <= 0.0:
        return 0.0
    dm2 = dm * dm
    best = 0.0
    for j in range(cnt - 1, -1, -1):
        d2 = 2.0 * (n - hull[rt, j])
        lim = best * d2
        if dm2 <= lim:
            break
        sj = hull[rs, j]
        dd = s - sj
        if dd > 0.0:
            dd2 = dd * dd
            if dd2 > lim:
                q = dd2 / d2
                if q > best:
                    best = q
        if j == 0:
            break
        # the edge into vertex j: every older vertex is active only for slopes mu/2 below
        # its slope e, where the envelope is at most 2 e (s - lo)
        rise = sj - hull[rs, j - 1]
        if rise <= 0.0 or 2.0 * rise * dm <= best * (hull[rt, j] - hull[rt, j - 1]):
            break
    return best


@numba.njit(cache=True, inline="always")
def _push(hull, rt, rs, cnt, t, s, a):
    # push (t, s) onto the lower convex chain in rows rt, rs holding cnt vertices
    while cnt >= 2:
        ta = hull[rt, cnt - 2]
        sa = hull[rs, cnt - 2]
        tb = hull[rt, cnt - 1]
        sb = hull[rs, cnt - 1]
        # keep b if slope(a, b) < slope(b, new); tau differences are exact integers
        if (sb - sa) * (t - tb) < (s - sb) * (tb - ta):
            break
        cnt -= 1
    cap = hull.shape[1]
    if cnt == cap:
        q = cap // 4
        for j in range(cap - q):
            hull[rt, j] = hull[rt, j + q]
            hull[rs, j] = hull[rs, j + q]
        cnt -= q
        a[CUTS] += 1.0
    hull[rt, cnt] = t
    hull[rs, cnt] = s
    return cnt + 1


@numba.njit(cache=True)
def glr_hull_reset(hull, a):
    """Restart: only the point (0, 0) on both hulls."""
    a[N] = 0.0
    a[S] = 0.0
    a[SMIN] = 0.0
    a[SMAX] = 0.0
    hull[TL, 0] = 0.0
    hull[SL, 0] = 0.0
    hull[TU, 0] = 0.0
    hull[SU, 0] = 0.0
    a[NLO] = 1.0
    a[NUP] = 1.0


@numba.njit(cache=True, inline="always")
def glr_hull_step(v, hull, a):
    """Feed one raw sample; return g (restarting after an alarm, g > h)."""
    z = (v - a[MU0]) / a[SIGMA]
    n = a[N] + 1.0
    s = a[S] + z
    nlo = int(a[NLO])
    nup = int(a[NUP])
    up = _side_max(n, s, hull, TL, SL, nlo, a[SMIN])
    dn = _side_max(n, -s, hull, TU, SU, nup, -a[SMAX])
    g = up if up > dn else dn
    if g > a[H]:
        glr_hull_reset(hull, a)
        return g
    nlo = _push(hull, TL, SL, nlo, n, s, a)
    nup = _push(hull, TU, SU, nup, n, -s, a)
    a[NLO] = nlo
    a[NUP] = nup
    big = nlo if nlo > nup else nup
    if big > a[PEAK]:
        a[PEAK] = big
    a[N] = n
    a[S] = s
    if s < a[SMIN]:
        a[SMIN] = s
    if s > a[SMAX]:
        a[SMAX] = s
    return g


@numba.njit(cache=True)
def glr_hull_process(x, hull, a, stat, alarm):
    """``glr_hull_step`` over a chunk."""
    h = a[H]
    for t in range(x.shape[0]):
        g = glr_hull_step(x[t], hull, a)
        stat[t] = g
        alarm[t] = g > h


@numba.njit(cache=True)
def glr_hull_update(v, hull, a):
    """One sample (as ``glr_hull_process``); NaN, state untouched, if ``v`` is refused."""
    if not abs(v - a[MU0]) / a[SIGMA] <= Z_LIMIT:
        return np.nan
    return glr_hull_step(v, hull, a)


def new_state(mu0: float, sigma: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """A fresh ``(hull, a)`` pair."""
    hull = np.zeros((4, HULL_CAP))
    a = np.zeros(STATE_LEN)
    a[MU0] = mu0
    a[SIGMA] = sigma
    a[H] = h
    glr_hull_reset(hull, a)
    a[PEAK] = 1.0
    return hull, a
