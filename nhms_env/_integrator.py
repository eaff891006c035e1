"""Compiled stiff integrator for the NHMS.

Why a Rosenbrock method: near ``pL -> p`` the orifice gain ``dQ/dpL ~ 1/sqrt(p - pL)`` makes the
pressure equation arbitrarily stiff (MODEL_NOTES 5; eigenvalues below -1e4 /s at 1 kHz sampling),
so explicit schemes at the sample rate are unstable. We use the L-stable, linearly implicit
second-order Rosenbrock (W-)method of Shampine & Reichelt (1997, "The MATLAB ODE Suite", the
formula behind ode23s) with its embedded third-order error estimate and step-size control.
Each step solves three 4x4 linear systems with one LU factorisation; no Newton iteration can
fail to converge. The Jacobian is analytic with only its orifice entry floored at
``|dp| >= 1e-10`` bar (the model itself is never regularised).

Inputs are held over each sample interval (zero-order hold) and every fault event is a segment
boundary, so the integrator never steps across a discontinuity.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from ._schedule import SEG_BS, SEG_BV, SEG_CL, SEG_CL_SLOPE, SEG_FC, SEG_FS, SEG_GS, SEG_GV, SEG_S2
from .model import I_BETA, I_CL, I_FC, I_FS, I_S2, I_VT, jacobian_kernel, rhs_kernel

_D = 1.0 / (2.0 + math.sqrt(2.0))
_E32 = 6.0 + math.sqrt(2.0)
_H_MIN = 1e-13  # s; below this the state is diverging
_P_LIMIT = 1e5  # bar; a load pressure beyond this is a diverged state, not physics

# Status codes returned by the kernels.
OK, STEP_TOO_SMALL, NOT_FINITE = 0, 1, 2


@numba.njit(cache=True, error_model="numpy", inline="always")
def _lu_solve(W: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """Solve ``W out = b`` for an LU-factorised 4x4 ``W`` (unit lower, pivots in W[:, 4])."""
    n = 4
    for i in range(n):
        out[i] = b[int(W[i, 4])]
    for i in range(n):
        s = out[i]
        for k in range(i):
            s -= W[i, k] * out[k]
        out[i] = s
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= W[i, k] * out[k]
        out[i] = s / W[i, i]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _lu_factor(W: np.ndarray) -> None:
    """In-place LU with partial pivoting of the 4x4 block ``W[:, :4]``; row order in W[:, 4]."""
    n = 4
    for i in range(n):
        W[i, 4] = i
    for c in range(n):
        p = c
        big = abs(W[c, c])
        for r in range(c + 1, n):
            if abs(W[r, c]) > big:
                big = abs(W[r, c])
                p = r
        if p != c:
            for k in range(5):
                tmp = W[c, k]
                W[c, k] = W[p, k]
                W[p, k] = tmp
        piv = W[c, c]
        for r in range(c + 1, n):
            f = W[r, c] / piv
            W[r, c] = f
            for k in range(c + 1, n):
                W[r, k] -= f * W[c, k]


@numba.njit(cache=True, error_model="numpy")
def advance(
    x: np.ndarray,
    t0: float,
    t1: float,
    u1: float,
    u2: float,
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    nseg: int,
    j: int,
    h: float,
    rtol: float,
    atol: np.ndarray,
    wk: np.ndarray,
) -> tuple[int, int, float, float]:
    """Integrate ``x`` in place from ``t0`` to ``t1`` under held commands ``u1`` [m], ``u2`` [bar].

    ``j`` is the current fault segment and ``h`` the step-size proposal; both are returned
    updated with the status and the time reached (``t1`` on success, the failure time otherwise).
    ``wk`` is a (16, 5) scratch array.
    """
    J = wk[0:4, :]  # 4x4 Jacobian, then the LU of W in place (column 4: pivots)
    f0 = wk[4]
    f1 = wk[5]
    f2 = wk[6]
    k1 = wk[7]
    k2 = wk[8]
    k3 = wk[9]
    xn = wk[10]
    rb = wk[11]
    cp = 4.0 * P[I_BETA] / P[I_VT]
    t = t0
    while t < t1:
        while j + 1 < nseg and seg_t[j + 1] <= t:
            j += 1
        b = t1
        if j + 1 < nseg and seg_t[j + 1] < t1:
            b = seg_t[j + 1]
        sv = seg_v[j]
        xv = sv[SEG_GV] * u1 + sv[SEG_BV]
        p = sv[SEG_GS] * u2 + sv[SEG_BS]
        fc = P[I_FC] * sv[SEG_FC]
        fs = P[I_FS] * sv[SEG_FS]
        s2 = P[I_S2] * sv[SEG_S2]
        cl_a = P[I_CL] + sv[SEG_CL]
        slope = sv[SEG_CL_SLOPE]
        ts = seg_t[j]
        while t < b:
            hh = h
            last = False
            if t + hh >= b or t + 1.01 * hh >= b:
                hh = b - t
                last = True
            cl0 = cl_a + slope * (t - ts)
            cl_half = cl_a + slope * (t + 0.5 * hh - ts)
            cl1 = cl_a + slope * (t + hh - ts)
            tdot = -cp * slope  # d(pLdot)/dt per unit pL, from the leakage ramp
            rhs_kernel(x, xv, p, P, cl0, fc, fs, s2, f0)
            jacobian_kernel(x, xv, p, P, cl0, fc, fs, s2, J)
            hd = hh * _D
            for r in range(4):
                for c in range(4):
                    J[r, c] = -hd * J[r, c]
                J[r, r] += 1.0
            _lu_factor(J)
            for i in range(4):
                rb[i] = f0[i]
            rb[2] += hd * tdot * x[2]
            _lu_solve(J, rb, k1)
            for i in range(4):
                xn[i] = x[i] + 0.5 * hh * k1[i]
            rhs_kernel(xn, xv, p, P, cl_half, fc, fs, s2, f1)
            for i in range(4):
                rb[i] = f1[i] - k1[i]
            _lu_solve(J, rb, k2)
            for i in range(4):
                k2[i] += k1[i]
                xn[i] = x[i] + hh * k2[i]
            rhs_kernel(xn, xv, p, P, cl1, fc, fs, s2, f2)
            for i in range(4):
                rb[i] = f2[i] - _E32 * (k2[i] - f1[i]) - 2.0 * (k1[i] - f0[i])
            rb[2] += hd * tdot * x[2]
            _lu_solve(J, rb, k3)
            err = 0.0
            for i in range(4):
                e = hh / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i])
                sc = atol[i] + rtol * max(abs(x[i]), abs(xn[i]))
                q = abs(e) / sc
                if q > err or q != q:
                    err = q
            if err != err:  # NaN: retry much smaller
                h = 0.1 * hh
                if h < _H_MIN:
                    return NOT_FINITE, j, h, t
                continue
            if err <= 1.0:
                t = b if last else t + hh
                for i in range(4):
                    x[i] = xn[i]
                if not (abs(x[2]) < _P_LIMIT):
                    return NOT_FINITE, j, h, t
                fac = 0.8 * (1.0 / max(err, 1e-12)) ** (1.0 / 3.0)
                hnew = hh * min(5.0, fac)
                # a step clipped to land on b says nothing about the natural step size
                h = max(h, hnew) if last else hnew
            else:
                fac = 0.8 * (1.0 / err) ** (1.0 / 3.0)
                h = hh * max(0.1, fac)
                if h < _H_MIN:
                    return STEP_TOO_SMALL, j, h, t
    return OK, j, h, t


@numba.njit(cache=True, parallel=True, error_model="numpy")
def simulate_kernel(
    x0: np.ndarray,
    u1: np.ndarray,
    u2: np.ndarray,
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    nseg: np.ndarray,
    dt: float,
    h_max: float,
    rtol: float,
    atol: np.ndarray,
    out: np.ndarray,
    status: np.ndarray,
    fail_t: np.ndarray,
) -> None:
    """Simulate R runs of n samples: ``out[state, run, sample]`` (state at t_k = k dt)."""
    R, n = u1.shape
    for r in prange(R):
        wk = np.zeros((16, 5))
        x = x0[r].copy()
        for i in range(4):
            out[i, r, 0] = x[i]
        h = h_max
        j = 0
        for k in range(n - 1):
            st, j, h, tr = advance(
                x,
                k * dt,
                (k + 1) * dt,
                u1[r, k],
                u2[r, k],
                P[r],
                seg_t[r],
                seg_v[r],
                nseg[r],
                j,
                h,
                rtol,
                atol,
                wk,
            )
            h = min(h, h_max)
            if st != OK:
                status[r] = st
                fail_t[r] = tr
                for i in range(4):
                    out[i, r, k + 1] = x[i]
                break
            for i in range(4):
                out[i, r, k + 1] = x[i]


@numba.njit(cache=True, parallel=True, error_model="numpy")
def step_kernel(
    x: np.ndarray,
    k: np.ndarray,
    u1: np.ndarray,
    u2: np.ndarray,
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    nseg: np.ndarray,
    jseg: np.ndarray,
    h: np.ndarray,
    dt: float,
    h_max: float,
    rtol: float,
    atol: np.ndarray,
    status: np.ndarray,
    fail_t: np.ndarray,
) -> None:
    """Advance R independent plants by one sample each, in place (for the environments).

    ``x`` (R, 4) states at sample ``k`` (R,) are moved to sample ``k + 1``; ``jseg`` and ``h``
    carry each plant's fault segment and step-size proposal between calls.
    """
    R = x.shape[0]
    for r in prange(R):
        wk = np.zeros((16, 5))
        kk = k[r]
        st, jj, hh, tr = advance(
            x[r],
            kk * dt,
            (kk + 1) * dt,
            u1[r],
            u2[r],
            P[r],
            seg_t[r],
            seg_v[r],
            nseg[r],
            jseg[r],
            h[r],
            rtol,
            atol,
            wk,
        )
        jseg[r] = jj
        h[r] = min(hh, h_max)
        status[r] = st
        fail_t[r] = tr
