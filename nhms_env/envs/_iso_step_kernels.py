"""Compiled per-sample bookkeeping of the batched isolator: detection CUSUMs and running sums.

One call each per step for all episodes, state in arrays passed explicitly:

* :func:`detect` runs the four one-sided CUSUMs of every watched episode on the standardised
  innovations of its nuisance-adapted no-fault model. The recursion is the one of
  ``detectors.CUSUM(k, h, two_sided=False)`` (Page's: ``S = max(0, S + z - k)``, alarm when
  ``S > h``, then restart), tested equal to it;
* :func:`accumulate` adds one sample's increments (:func:`._evidence.increments`, in the same
  arithmetic order) to the running sums and the current block's sums, and moves the lag
  state on; :func:`signatures` and :func:`resum` give the bank's signatures and re-sum a
  replayed history (the replay itself: :mod:`._replay_kernels`).

Sums layout as in :mod:`._iso_kernels`.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def detect(
    watch, e, N, dhat, M, noise_var, k, cus, last_zero, onset_step, detection_step, detected,
    rebuilds, cusum_k, cusum_h, alarmed,
):  # fmt: skip
    """CUSUMs of the episodes in ``watch``; sets ``alarmed[b]`` for those that alarmed now
    (and their onset, detection and rebuild counters); returns how many alarmed."""
    n_al = 0
    D = dhat.shape[1]
    for b in range(e.shape[0]):
        alarmed[b] = False
        if not watch[b]:
            continue
        z = np.empty(2)
        for c in range(2):
            pred = 0.0
            var = 0.0
            for i in range(D):
                pred += dhat[b, i] * N[b, i, c]
                for j in range(D):
                    var += N[b, i, c] * M[b, i, j] * N[b, j, c]
            z[c] = (e[b, c] - pred) / math.sqrt(noise_var[b, c] + var)
        zb = (z[0], -z[0], z[1], -z[1])
        for i in range(4):
            s = cus[b, i] + zb[i] - cusum_k
            if s < 0.0:
                s = 0.0
            alarm = s > cusum_h
            cus[b, i] = 0.0 if alarm else s
            if s == 0.0:
                last_zero[b, i] = k[b]
            if alarm and not alarmed[b]:
                alarmed[b] = True
                onset_step[b] = last_zero[b, i] + 1
        if alarmed[b]:
            n_al += 1
            if not detected[b]:
                detection_step[b] = k[b]
            detected[b] = True
            rebuilds[b] += 1
            for i in range(4):
                cus[b, i] = 0.0
                last_zero[b, i] = k[b]
    return n_al


@numba.njit(cache=True)
def drive(v, s, k, u_hist, R, valve_limit, supply_limit, u1, u2):
    """Store every episode's applied commands ``v`` (m), ``s`` (bar) in its history at sample
    ``k - 1`` (the last slot for k = 0, as numpy's index -1) and repeat them for its ``R``
    bank rows in ``u1``, ``u2``; returns whether all are finite and within the stepper's
    limits (|v| <= valve_limit, 0 <= s <= supply_limit)."""
    ok = True
    cap = u_hist.shape[1]
    for b in range(v.shape[0]):
        x = v[b]
        y = s[b]
        if not (abs(x) <= valve_limit and 0.0 <= y <= supply_limit):
            ok = False
        j = k[b] - 1 if k[b] >= 1 else cap - 1
        u_hist[b, j, 0] = x
        u_hist[b, j, 1] = y
        for r in range(R):
            u1[b * R + r] = x
            u2[b * R + r] = y
    return ok


@numba.njit(cache=True)
def prepare(
    mask, y, c, N, k, yh, Nh, ch, w0, dsum, dn, fresh, pe, detected, rebuilds, max_rebuilds,
    dec, e, nv, watch,
):  # fmt: skip
    """Per masked episode: the innovation ``e = y - c``, the history at sample ``k`` (``yh``,
    ``Nh``, ``ch``), the noise-variance update (``dsum``, ``dn``: ``(e - pe)^2 / 2``
    winsorised at 16 x the current estimate, from the second sample on), the estimate after
    it in ``nv`` (the nominal ``1 / w0`` until 20 differences are in) and which episodes
    the detection CUSUMs ``watch`` (undetected, or a detection the data did not confirm while
    rebuilds are left): the isolator's numpy bookkeeping before :func:`detect`, in its
    arithmetic."""
    D = N.shape[1]
    for b in range(y.shape[0]):
        watch[b] = False
        if not mask[b]:
            continue
        kb = k[b]
        for ch_ in range(2):
            e[b, ch_] = y[b, ch_] - c[b, ch_]
            yh[b, kb, ch_] = y[b, ch_]
            ch[b, kb, ch_] = c[b, ch_]
            for i in range(D):
                Nh[b, kb, i, ch_] = N[b, i, ch_]
        if not fresh[b]:
            for ch_ in range(2):
                cur = dsum[b, ch_] / dn[b] if dn[b] >= 20 else 1.0 / w0[ch_]
                x = e[b, ch_] - pe[b, ch_]
                d = 0.5 * (x * x)
                lim = 16.0 * cur
                dsum[b, ch_] += d if d < lim else lim
            dn[b] += 1.0
        for ch_ in range(2):
            nv[b, ch_] = dsum[b, ch_] / dn[b] if dn[b] >= 20 else 1.0 / w0[ch_]
        watch[b] = (not detected[b]) or (rebuilds[b] < max_rebuilds and dec[b] == 0)


@numba.njit(cache=True)
def due(mask, n_samples, detection_step, detected, alarmed, recentre_at, relin_after, out):
    """Count the masked episodes' new sample and list (ascending, in ``out``) those to
    rebuild now: an alarm, a re-centring sample while undetected, a re-linearisation sample
    after a detection; returns how many."""
    m = 0
    for b in range(n_samples.shape[0]):
        if not mask[b]:
            if alarmed[b]:
                out[m] = b
                m += 1
            continue
        n_samples[b] += 1
        ns = n_samples[b]
        todo = alarmed[b]
        if not detected[b]:
            for r in recentre_at:
                todo |= ns == r
        else:
            since = ns - detection_step[b] - 1
            for r in relin_after:
                todo |= since == r
        if todo:
            out[m] = b
            m += 1
    return m


@numba.njit(cache=True)
def decide(mask, belief, k, detected, confidence, min_dwell, tie_rtol, dec, dwell, dwell_h,
           isolation_step, isolated):  # fmt: skip
    """Every episode's most probable hypothesis ``dec`` (ties to the first within
    ``tie_rtol``), and for the masked ones the sequential decision: isolate once a fault's
    belief held >= ``confidence`` for ``min_dwell`` samples after detection."""
    for b in range(belief.shape[0]):
        top = belief[b, 0]
        for h in range(1, belief.shape[1]):
            if belief[b, h] > top:
                top = belief[b, h]
        top = top * (1.0 - tie_rtol)
        j = 0
        for h in range(belief.shape[1]):
            if belief[b, h] >= top:
                j = h
                break
        dec[b] = j
        if not mask[b]:
            continue
        conf = detected[b] and j > 0 and belief[b, j] >= confidence
        if conf and j == dwell_h[b]:
            dwell[b] += 1
        else:
            dwell[b] = 1 if conf else 0
        dwell_h[b] = j if conf else -1
        if isolation_step[b] < 0 and dwell[b] >= min_dwell:
            isolation_step[b] = k[b]
            isolated[b] = j


@numba.njit(cache=True)
def accumulate(
    mask, w, e, N, S1, S2, pe, pN, p1, p2, fresh, blk,
    E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS, LS1, LS2,
    bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2,
):  # fmt: skip
    """Add sample increments of the episodes in ``mask`` to the sums and to block ``blk[b]``;
    the lag terms are zero for a ``fresh`` episode (its first sample). Moves ``pe, pN, p1,
    p2`` to this sample and clears ``fresh``."""
    D = N.shape[1]
    V = S1.shape[1]
    for b in range(e.shape[0]):
        if not mask[b]:
            continue
        q = blk[b]
        w0 = w[b, 0]
        w1 = w[b, 1]
        we0 = e[b, 0] * w0
        we1 = e[b, 1] * w1
        E[b] += e[b, 0] * we0 + e[b, 1] * we1
        for i in range(D):
            x = N[b, i, 0] * we0 + N[b, i, 1] * we1
            be[b, i] += x
            bbe[b, q, i] += x
            for j in range(D):
                x = (N[b, i, 0] * w0) * N[b, j, 0] + (N[b, i, 1] * w1) * N[b, j, 1]
                A[b, i, j] += x
                bA[b, q, i, j] += x
        for v in range(V):
            s10 = S1[b, v, 0]
            s11 = S1[b, v, 1]
            s20 = S2[b, v, 0]
            s21 = S2[b, v, 1]
            x = s10 * we0 + s11 * we1
            b1[b, v] += x
            bb1[b, q, v] += x
            x = s20 * we0 + s21 * we1
            b2[b, v] += x
            bb2[b, q, v] += x
            x = (s10 * w0) * s10 + (s11 * w1) * s11
            a11[b, v] += x
            ba11[b, q, v] += x
            x = (s10 * w0) * s20 + (s11 * w1) * s21
            a12[b, v] += x
            ba12[b, q, v] += x
            x = (s20 * w0) * s20 + (s21 * w1) * s21
            a22[b, v] += x
            ba22[b, q, v] += x
            for i in range(D):
                nw0 = N[b, i, 0] * w0
                nw1 = N[b, i, 1] * w1
                x = nw0 * s10 + nw1 * s11
                c1[b, v, i] += x
                bc1[b, q, v, i] += x
                x = nw0 * s20 + nw1 * s21
                c2[b, v, i] += x
                bc2[b, q, v, i] += x
        if not fresh[b]:
            wpe0 = pe[b, 0] * w0
            wpe1 = pe[b, 1] * w1
            Lee[b] += e[b, 0] * wpe0 + e[b, 1] * wpe1
            for v in range(V):
                s10 = S1[b, v, 0]
                s11 = S1[b, v, 1]
                s20 = S2[b, v, 0]
                s21 = S2[b, v, 1]
                q10 = p1[b, v, 0]
                q11 = p1[b, v, 1]
                q20 = p2[b, v, 0]
                q21 = p2[b, v, 1]
                Le1[b, v] += (s10 * wpe0 + s11 * wpe1) + (q10 * we0 + q11 * we1)
                Le2[b, v] += (s20 * wpe0 + s21 * wpe1) + (q20 * we0 + q21 * we1)
                L11[b, v] += (s10 * w0) * q10 + (s11 * w1) * q11
                L12[b, v] += ((s10 * w0) * q20 + (s11 * w1) * q21) + (
                    (s20 * w0) * q10 + (s21 * w1) * q11
                )
                L22[b, v] += (s20 * w0) * q20 + (s21 * w1) * q21
                for i in range(D):
                    nw0 = N[b, i, 0] * w0
                    nw1 = N[b, i, 1] * w1
                    pw0 = pN[b, i, 0] * w0
                    pw1 = pN[b, i, 1] * w1
                    LS1[b, v, i] += (nw0 * q10 + nw1 * q11) + (pw0 * s10 + pw1 * s11)
                    LS2[b, v, i] += (nw0 * q20 + nw1 * q21) + (pw0 * s20 + pw1 * s21)
            for i in range(D):
                LeS[b, i] += (N[b, i, 0] * wpe0 + N[b, i, 1] * wpe1) + (
                    pN[b, i, 0] * we0 + pN[b, i, 1] * we1
                )
                for j in range(D):
                    LSS[b, i, j] += (N[b, i, 0] * w0) * pN[b, j, 0] + (N[b, i, 1] * w1) * pN[
                        b, j, 1
                    ]
        for c in range(2):
            pe[b, c] = e[b, c]
            for i in range(D):
                pN[b, i, c] = N[b, i, c]
            for v in range(V):
                p1[b, v, c] = S1[b, v, c]
                p2[b, v, c] = S2[b, v, c]
        fresh[b] = False


@numba.njit(cache=True)
def signatures(Y, cy, cp, steps, theta, k, onset, sim_index, channel, c, N, S1, S2):
    """Per episode, the centre outputs ``c`` (n, 2), nuisance sensitivities ``N`` (n, D, 2)
    and fault signatures ``S1, S2`` (n, V, 2) from the bank's copies ``Y`` (n, R, C), whose
    columns ``cy`` and ``cp`` hold position and load pressure, as ``ModelBank.signatures``
    (same arithmetic) at samples ``k``.

    ``sim_index[v]`` is fault kind v's index among the simulated kinds (-1 for a sensor
    bias, whose signature is exact: 1 on ``channel[v]``, from the onset for the onset model).
    """
    n = c.shape[0]
    D = steps.shape[0]
    nk = sim_index.shape[0]
    K = theta.shape[2]
    for b in range(n):
        c0 = Y[b, 0, cy]
        c1 = Y[b, 0, cp]
        c[b, 0] = c0
        c[b, 1] = c1
        for i in range(D):
            N[b, i, 0] = (Y[b, 1 + i, cy] - c0) / steps[i]
            N[b, i, 1] = (Y[b, 1 + i, cp] - c1) / steps[i]
        active = 1.0 if (k[b] >= onset[b] and onset[b] >= 0) else 0.0
        for model in range(2):
            base = 1 + D + model * 2 * K
            for v in range(nk):
                col = model * nk + v
                j = sim_index[v]
                if j >= 0:
                    t1 = theta[b, model, j, 0]
                    t2 = theta[b, model, j, 1]
                    den = t1 * t2 * (t2 - t1)
                    for ch in range(2):
                        cc = c0 if ch == 0 else c1
                        x = cy if ch == 0 else cp
                        d1 = Y[b, base + 2 * j, x] - cc
                        d2 = Y[b, base + 2 * j + 1, x] - cc
                        S1[b, col, ch] = (d1 * t2 * t2 - d2 * t1 * t1) / den
                        S2[b, col, ch] = (d2 * t1 - d1 * t2) / den
                else:
                    for ch in range(2):
                        S1[b, col, ch] = 0.0
                        S2[b, col, ch] = 0.0
                    S1[b, col, channel[v]] = 1.0 if model == 0 else active


@numba.njit(cache=True)
def resum(
    b, Y, yh, w, steps, theta, onset, sim_index, channel, block, c_h, N_h, pe, pN, p1, p2,
    E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS, LS1, LS2,
    bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2,
):  # fmt: skip
    """Rebuild episode ``b``'s sums, block sums, centre and sensitivity history and lag state
    from its replayed copy outputs ``Y`` (samples, R, 2) and measured outputs ``yh``
    (samples, 2), with the copies' ``theta`` (1, 2, K, 2), ``onset`` and weights ``w``
    (1, 2): :func:`signatures` and :func:`accumulate` sample by sample from zero."""
    for arr in (E, Lee):
        arr[b] = 0.0
    for arr2 in (be, b1, b2, a11, a12, a22, Le1, Le2, L11, L12, L22, LeS):
        arr2[b] = 0.0
    for arr3 in (A, c1, c2, LSS, LS1, LS2, bb1, bb2, ba11, ba12, ba22, bbe):
        arr3[b] = 0.0
    for arr4 in (bA, bc1, bc2):
        arr4[b] = 0.0
    D = N_h.shape[2]
    V = 2 * sim_index.shape[0]
    c = np.empty((1, 2))
    N = np.empty((1, D, 2))
    S1 = np.empty((1, V, 2))
    S2 = np.empty((1, V, 2))
    e = np.empty((1, 2))
    mask = np.ones(1, dtype=np.bool_)
    fresh = np.ones(1, dtype=np.bool_)
    kk = np.zeros(1, dtype=np.int64)
    on = np.full(1, onset, dtype=np.int64)
    blk = np.zeros(1, dtype=np.int64)
    s = slice(b, b + 1)
    # int64, not the literals 0 and 1: observe passes 0 and 2, and literal arguments would
    # make numba compile signatures once per call site
    cy, cp = np.int64(0), np.int64(1)
    for k in range(Y.shape[0]):
        kk[0] = k
        signatures(Y[k : k + 1], cy, cp, steps, theta, kk, on, sim_index, channel, c, N, S1, S2)
        e[0, 0] = yh[k, 0] - c[0, 0]
        e[0, 1] = yh[k, 1] - c[0, 1]
        blk[0] = k // block
        accumulate(
            mask, w, e, N, S1, S2, pe[s], pN[s], p1[s], p2[s], fresh, blk,
            E[s], be[s], A[s], b1[s], b2[s], a11[s], a12[s], a22[s], c1[s], c2[s], Lee[s],
            Le1[s], Le2[s], L11[s], L12[s], L22[s], LeS[s], LSS[s], LS1[s], LS2[s], bbe[s],
            bA[s], bb1[s], bb2[s], ba11[s], ba12[s], ba22[s], bc1[s], bc2[s],
        )  # fmt: skip
        c_h[b, k, 0] = c[0, 0]
        c_h[b, k, 1] = c[0, 1]
        for i in range(D):
            N_h[b, k, i, 0] = N[0, i, 0]
            N_h[b, k, i, 1] = N[0, i, 1]


@numba.njit(cache=True)
def observe(
    mask, y, Y, steps, theta, k, onset, sim_index, channel, c, N, S1, S2, yh, Nh, ch, w0,
    dsum, dn, fresh, detected, rebuilds, max_rebuilds, dec, e, nv, watch, dhat, M, cus,
    last_zero, onset_step, detection_step, cusum_k, cusum_h, alarmed, w, pe, pN, p1, p2,
    block, E, be, A, b1, b2, a11, a12, a22, c1, c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS,
    LS1, LS2, bbe, bA, bb1, bb2, ba11, ba12, ba22, bc1, bc2, n_samples, recentre_at,
    relin_after, todo,
):  # fmt: skip
    """One sample of the isolator before its posterior, in one call: :func:`signatures` of
    the bank's copies ``Y`` (n, R, 4) at samples ``k``, :func:`prepare`, :func:`detect`,
    :func:`accumulate` into block ``k // block`` and :func:`due` (returns how many episodes
    to rebuild, listed in ``todo``)."""
    cy, cp = np.int64(0), np.int64(2)  # position and load pressure; int64: see resum
    signatures(Y, cy, cp, steps, theta, k, onset, sim_index, channel, c, N, S1, S2)
    prepare(
        mask, y, c, N, k, yh, Nh, ch, w0, dsum, dn, fresh, pe, detected, rebuilds,
        max_rebuilds, dec, e, nv, watch,
    )  # fmt: skip
    detect(
        watch, e, N, dhat, M, nv, k, cus, last_zero, onset_step, detection_step, detected,
        rebuilds, cusum_k, cusum_h, alarmed,
    )  # fmt: skip
    blk = k // block
    accumulate(
        mask, w, e, N, S1, S2, pe, pN, p1, p2, fresh, blk, E, be, A, b1, b2, a11, a12, a22, c1,
        c2, Lee, Le1, Le2, L11, L12, L22, LeS, LSS, LS1, LS2, bbe, bA, bb1, bb2, ba11, ba12,
        ba22, bc1, bc2,
    )  # fmt: skip
    return due(mask, n_samples, detection_step, detected, alarmed, recentre_at, relin_after, todo)


def _salt_cache() -> None:
    # key the cached kernels by the numpy increments they reproduce too
    import sys

    from detectors._kernels import salt_module

    from . import _evidence

    salt_module(sys.modules[__name__], _evidence)


_salt_cache()
