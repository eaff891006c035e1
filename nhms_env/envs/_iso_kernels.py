"""Compiled per-sample posterior of the batched isolator (one call per step for all episodes).

The isolator's posterior (:mod:`._posterior`, :mod:`._evidence`) written as numpy array code
costs some two hundred small numpy calls per step, whatever the batch size: a single env
spent 5 ms of its 5.4 ms step there. :func:`posterior_serial` / :func:`posterior_parallel`
compute the same quantities from the same running sums, episode by episode, with the state in
arrays passed explicitly (no object is read), in the order of the numpy code:

1. nuisance posterior ``M = (A + P0^-1)^-1``, ``u0 = be - A m``, ``d0 = m + M u0``;
2. the quartic of each variant's log marginal likelihood ratio (:func:`._evidence.quartic`);
3. its maximum on the kind's grid refined by three guarded Newton steps (:func:`._posterior.fit`);
4. the AR(1) temper of the best-fitting model (:func:`._posterior.temper`);
5. the batch-means sandwich factor of each variant (:func:`._evidence.sandwich`);
6. the tempered log Bayes factors (grid or Laplace, :func:`._posterior.log_bayes_factors`),
   the onset-model mixture and the moderated softmax (:func:`._posterior.moderated_softmax`).

The regression test (tests/nhms_env/envs/test_active_regression.py) holds the beliefs and
decisions to those of the numpy code to 1e-9.

Sums layout: the per-episode arrays of :class:`._evidence.Sums` and the block sums of
:func:`._evidence.block_zeros`, passed one by one. ``grids`` (K, G) holds each kind's grid,
padded; ``gsize`` (K,) its length.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba import prange

_LOG_2PI = math.log(2.0 * math.pi)
_LN2 = math.log(2.0)
#: below this, math.exp returns exactly +0.0 (its result underflows below 2^-1075)
_EXP_ZERO = -800.0


@numba.njit(cache=True, inline="always")
def _poly(k1: float, k2: float, k3: float, k4: float, t: float) -> float:
    return t * (k1 + t * (k2 + t * (k3 + t * k4)))


@numba.njit(cache=True)
def _logaddexp(x: float, y: float) -> float:
    # as numpy's npy_logaddexp
    if x == y:
        return x + _LN2
    d = x - y
    if d > 0:
        return x + math.log1p(math.exp(-d))
    if d <= 0:
        return y + math.log1p(math.exp(d))
    return d  # nan


@numba.njit(cache=True)
def _episode(  # noqa: C901
    b, E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS, LS1,
    LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2, used, centre, p0_inv, grids, gsize,
    spacing, usable, n_samples, temperature, log_w, log_prior, evidence_error, chi2_upper,
    M_out, d0_out, theta_out, temper_out, disp_out, rho_out, vt_out, lbf_out, belief_out,
):  # fmt: skip
    # One function on purpose: its steps share a dozen per-episode scratch arrays, and numba
    # inlines nothing across calls that would let them live in registers; the six steps are
    # marked and follow the module docstring.
    D = A.shape[1]
    V = b1.shape[1]
    K = V // 2
    m = -centre[b]
    # 1. nuisance posterior
    P = A[b] + p0_inv
    M = np.linalg.inv(P) if D > 0 else np.zeros((0, 0))
    u0 = np.empty(D)
    for i in range(D):
        s = 0.0
        for j in range(D):
            s += A[b, i, j] * m[j]
        u0[i] = be[b, i] - s
    d0 = np.empty(D)
    Mu = np.empty(D)
    for i in range(D):
        s = 0.0
        for j in range(D):
            s += M[i, j] * u0[j]
        Mu[i] = s
        d0[i] = m[i] + s
    # 2. quartic coefficients
    kq = np.empty((V, 4))
    Mc1 = np.empty(D)
    Mc2 = np.empty(D)
    for v in range(V):
        for i in range(D):
            s1 = 0.0
            s2 = 0.0
            for j in range(D):
                s1 += M[i, j] * c1[b, v, j]
                s2 += M[i, j] * c2[b, v, j]
            Mc1[i] = s1
            Mc2[i] = s2
        c1Mc1 = 0.0
        c1Mc2 = 0.0
        c2Mc2 = 0.0
        mc1 = 0.0
        mc2 = 0.0
        c1Mu = 0.0
        c2Mu = 0.0
        for i in range(D):
            c1Mc1 += c1[b, v, i] * Mc1[i]
            c1Mc2 += c1[b, v, i] * Mc2[i]
            c2Mc2 += c2[b, v, i] * Mc2[i]
            mc1 += m[i] * c1[b, v, i]
            mc2 += m[i] * c2[b, v, i]
            c1Mu += c1[b, v, i] * Mu[i]
            c2Mu += c2[b, v, i] * Mu[i]
        kq[v, 0] = b1[b, v] - mc1 - c1Mu
        kq[v, 1] = b2[b, v] - 0.5 * a11[b, v] - mc2 + 0.5 * c1Mc1 - c2Mu
        kq[v, 2] = -a12[b, v] + c1Mc2
        kq[v, 3] = 0.5 * (c2Mc2 - a22[b, v])
    # 3. maximum-likelihood magnitude: grid maximum, three guarded Newton steps
    theta = np.empty(V)
    G = grids.shape[1]
    on_grid_poly = np.empty((V, G))
    for v in range(V):
        j = v % K
        g = grids[j]
        ng = gsize[j]
        k1, k2, k3, k4 = kq[v, 0], kq[v, 1], kq[v, 2], kq[v, 3]
        ibest = 0
        vbest = -np.inf
        for q in range(ng):
            pv = _poly(k1, k2, k3, k4, g[q])
            on_grid_poly[v, q] = pv
            if q == 0 or pv > vbest:
                vbest = pv
                ibest = q
        lo = g[max(ibest - 1, 0)]
        hi = g[min(ibest + 1, ng - 1)]
        t = g[ibest]
        best = _poly(k1, k2, k3, k4, t)
        for _ in range(3):
            d1 = k1 + t * (2.0 * k2 + t * (3.0 * k3 + t * 4.0 * k4))
            d2 = 2.0 * k2 + t * (6.0 * k3 + t * 12.0 * k4)
            tn = t - d1 / d2 if d2 < 0 else t
            tn = min(max(tn, lo), hi)
            pv = _poly(k1, k2, k3, k4, tn)
            if pv > best:
                t = tn
                best = pv
        theta[v] = t
        theta_out[b, v] = t
    # posterior-mean nuisance of each variant at its magnitude
    delta = np.empty((V, D))
    w = np.empty(D)
    for v in range(V):
        t = theta[v]
        for i in range(D):
            w[i] = u0[i] - c1[b, v, i] * t - c2[b, v, i] * (t * t)
        for i in range(D):
            s = 0.0
            for j in range(D):
                s += M[i, j] * w[j]
            delta[v, i] = m[i] + s
    # 4. AR(1) temper of the best-fitting model
    lss = np.empty((D, D))
    for i in range(D):
        for j in range(D):
            lss[i, j] = 0.5 * (LSS[b, i, j] + LSS[b, j, i])
    s = 0.0
    for i in range(D):
        s += d0[i] * be[b, i]
    dAd = 0.0
    dLd = 0.0
    dLe = 0.0
    for i in range(D):
        dLe += d0[i] * LeS[b, i]
        for j in range(D):
            dAd += d0[i] * A[b, i, j] * d0[j]
            dLd += d0[i] * lss[i, j] * d0[j]
    best_rss = E[b] - 2.0 * s + dAd
    best_lag = Lee[b] - dLe + dLd
    for v in range(V):
        if not usable[b, v]:
            continue
        t = theta[v]
        t2 = t * t
        bed = 0.0
        dAd = 0.0
        dLd = 0.0
        dLe = 0.0
        d1s = 0.0
        d2s = 0.0
        for i in range(D):
            dv = delta[v, i]
            bed += dv * (be[b, i] - c1[b, v, i] * t - c2[b, v, i] * t2)
            dLe += dv * LeS[b, i]
            d1s += dv * LS1[b, v, i]
            d2s += dv * LS2[b, v, i]
            for j in range(D):
                dAd += dv * A[b, i, j] * delta[v, j]
                dLd += dv * lss[i, j] * delta[v, j]
        rss = (
            E[b]
            - 2.0 * (b1[b, v] * t + b2[b, v] * t2)
            + (a11[b, v] * t2 + 2.0 * a12[b, v] * t2 * t + a22[b, v] * t2 * t2)
            - 2.0 * bed
            + dAd
        )
        if rss < best_rss:
            best_rss = rss
            best_lag = (
                Lee[b] - t * Le1[b, v] - t2 * Le2[b, v] + t2 * L11[b, v] + t2 * t * L12[b, v]
                + t2 * t2 * L22[b, v] - dLe + dLd + t * d1s + t2 * d2s
            )  # fmt: skip
    r = max(best_rss, 1e-300)
    n = n_samples[b]
    if n >= 2:
        nn = float(n)
        disp = max(1.0, r / (2.0 * max(nn, 1.0)))
        rho = min(max(best_lag / r * nn / max(nn - 1.0, 1.0), 0.0), 0.999)
    else:
        disp = 1.0
        rho = 0.0
    t_ar = disp * (1.0 + rho) / (1.0 - rho)
    disp_out[b] = disp
    rho_out[b] = rho
    temper = temperature * t_ar
    temper_out[b] = temper
    # 5. batch-means sandwich factor
    Lb = np.empty((V, D))
    for v in range(V):
        t = theta[v]
        for j in range(D):
            s = 0.0
            for i in range(D):
                s += (c1[b, v, i] + 2.0 * t * c2[b, v, i]) * M[i, j]
            Lb[v, j] = s
    infos = np.empty((used, V))
    cb = np.empty(D)
    LA = np.empty(D)
    T = np.empty(V)
    for v in range(V):
        t = theta[v]
        t2 = t * t
        num = 0.0
        den = 0.0
        sa11 = 0.0
        imax = -np.inf
        for q in range(used):
            for i in range(D):
                cb[i] = bc1[b, q, v, i] + 2.0 * t * bc2[b, q, v, i]
            for j in range(D):
                s = 0.0
                for i in range(D):
                    s += Lb[v, i] * bA[b, q, i, j]
                LA[j] = s
            cbd = 0.0
            Lbbe = 0.0
            Lbc1 = 0.0
            Lbc2 = 0.0
            LAd = 0.0
            Lbcb = 0.0
            LALb = 0.0
            for i in range(D):
                cbd += cb[i] * delta[v, i]
                Lbbe += Lb[v, i] * bbe[b, q, i]
                Lbc1 += Lb[v, i] * bc1[b, q, v, i]
                Lbc2 += Lb[v, i] * bc2[b, q, v, i]
                LAd += LA[i] * delta[v, i]
                Lbcb += Lb[v, i] * cb[i]
                LALb += LA[i] * Lb[v, i]
            gq = (
                bb1[b, q, v] + 2.0 * t * bb2[b, q, v]
                - (ba11[b, q, v] * t + 3.0 * ba12[b, q, v] * t2 + 2.0 * ba22[b, q, v] * t2 * t)
                - cbd - Lbbe + t * Lbc1 + t2 * Lbc2 + LAd
            )  # fmt: skip
            iq = (
                ba11[b, q, v] + 4.0 * t * ba12[b, q, v] + 4.0 * t2 * ba22[b, q, v]
                - 2.0 * Lbcb + LALb
            )  # fmt: skip
            infos[q, v] = iq
            num += gq * gq
            den += iq
            sa11 += ba11[b, q, v]
            if iq > imax:
                imax = iq
        cnt = 0
        for q in range(used):
            if infos[q, v] > 0.01 * imax:
                cnt += 1
        tiny = 1e-12 * (sa11 + 1e-300)
        if den > tiny:
            rr = num / max(den, tiny)
        elif num > 0:
            rr = np.inf
        else:
            rr = 1.0
        rr = rr * chi2_upper[min(max(cnt, 1), chi2_upper.size - 1)]
        if rr != rr:
            rr = 1.0
        elif rr == np.inf:
            rr = 1e12
        sw = max(rr, 1.0)
        T[v] = max(temper, temperature * sw)
        vt_out[b, v] = T[v]
    # 6. log Bayes factors, onset mixture, moderated softmax
    lbf = np.empty(V)
    scaled = np.empty(G)
    for v in range(V):
        if not usable[b, v]:
            lbf[v] = -np.inf
            lbf_out[b, v] = -np.inf
            continue
        j = v % K
        ng = gsize[j]
        Tv = T[v]
        k1, k2, k3, k4 = kq[v, 0], kq[v, 1], kq[v, 2], kq[v, 3]
        t = theta[v]
        d2 = 2.0 * k2 + t * (6.0 * k3 + t * 12.0 * k4)
        curv = max(-d2 / Tv, 1e-300)
        h = spacing[j]
        if -d2 > 0 and 1.0 / math.sqrt(curv) < 2.0 * h:
            # Laplace's method (the grid sum, not needed then, is skipped)
            val = _poly(k1, k2, k3, k4, t) / Tv + 0.5 * (_LOG_2PI - math.log(curv))
            val -= math.log(h * ng)
        else:
            mx = -np.inf
            for q in range(ng):
                x = on_grid_poly[v, q] / Tv
                scaled[q] = x
                if x > mx:
                    mx = x
            acc = 0.0
            for q in range(ng):
                d = scaled[q] - mx
                # exp(d) is exactly +0.0 below -745.2: adding it leaves acc unchanged
                if not d < _EXP_ZERO:
                    acc += math.exp(d)
            val = mx + math.log(acc / ng)
        lbf[v] = val
        lbf_out[b, v] = lbf[v]
    nh = K + 1
    logits = np.empty(nh)
    sd = np.empty(nh)
    logits[0] = log_prior[0]
    sd[0] = 0.0
    for j in range(K):
        x = _logaddexp(log_w[0] + lbf[j], log_w[1] + lbf[K + j])
        logits[j + 1] = log_prior[j + 1] + x
        sd[j + 1] = evidence_error * abs(x)
    top = 0
    lt = -np.inf
    for h in range(nh):
        x = logits[h]
        if math.isfinite(x) and x > lt:
            lt = x
            top = h
    lt = logits[top]
    st = sd[top]
    tot = 0.0
    p = np.empty(nh)
    for h in range(nh):
        sh = sd[h] if math.isfinite(sd[h]) else 0.0
        gap = (lt - logits[h]) / math.sqrt(1.0 + np.pi / 8.0 * (sh * sh + st * st))
        p[h] = math.exp(-gap) if math.isfinite(gap) else 0.0
        tot += p[h]
    for h in range(nh):
        belief_out[b, h] = p[h] / tot
    for i in range(D):
        d0_out[b, i] = d0[i]
        for j in range(D):
            M_out[b, i, j] = M[i, j]


def _posterior(parallel: bool) -> Any:
    """``posterior_serial`` or ``posterior_parallel``: one body, compiled with or without threads.

    Renamed before it is compiled so that numba caches the two builds in two files (its
    cache key holds neither the ``parallel`` flag nor the defining scope).
    """

    def posterior(
        E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS, LS1,
        LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2, used, centre, p0_inv, grids, gsize,
        spacing, usable, n_samples, temperature, log_w, log_prior, evidence_error, chi2_upper,
        M_out, d0_out, theta_out, temper_out, disp_out, rho_out, vt_out, lbf_out, belief_out,
    ):  # fmt: skip
        for b in prange(E.shape[0]):  # a plain range when compiled without parallel
            # prange's index is unsigned: as an int64 both builds call one compiled _episode
            _episode(
                np.int64(b), E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12,
                L22, LeS, LSS, LS1, LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2, used,
                centre, p0_inv, grids, gsize, spacing, usable, n_samples, temperature, log_w,
                log_prior, evidence_error, chi2_upper, M_out, d0_out, theta_out, temper_out,
                disp_out, rho_out, vt_out, lbf_out, belief_out,
            )  # fmt: skip

    posterior.__name__ = posterior.__qualname__ = (
        "posterior_parallel" if parallel else "posterior_serial"
    )
    posterior.__doc__ = (
        "As :func:`posterior_serial`, episodes spread over numba's threads."
        if parallel
        else "The posterior of every episode (see the module docstring); outputs in ``*_out``."
    )
    return numba.njit(cache=True, parallel=parallel)(posterior)


posterior_serial = _posterior(False)
posterior_parallel = _posterior(True)


def _salt_cache() -> None:
    # numba keys a cached kernel by its own file only; these kernels hold no code of other
    # modules, but key them by the numpy posterior they reproduce, so that a change there
    # recompiles (and the regression test then compares the two)
    import sys

    from detectors._kernels import salt_module

    from . import _evidence, _posterior

    salt_module(sys.modules[__name__], _evidence, _posterior)


_salt_cache()
