"""Compiled stiff integrator for the NHMS.

Why a Rosenbrock method: near ``pL -> p`` the orifice gain ``dQ/dpL ~ 1/sqrt(p - pL)`` makes the
pressure equation arbitrarily stiff (docs/MODEL.md#orifice-sign; eigenvalues below -1e4 /s at
1 kHz sampling),
so explicit schemes at the sample rate are unstable. We use Rodas3 (Sandu et al. 1997,
"Benchmarking stiff ODE solvers for atmospheric chemistry problems II"): a linearly implicit
Rosenbrock method of order 3 with an embedded order-2 solution for step-size control, L-stable
and stiffly accurate, four stages for three right-hand-side evaluations and one Jacobian. The
second-order ode23s formula needs ~4x the steps (13 per sample under a valve input that
changes every sample, at a larger error). No Newton iteration can fail to
converge. The Jacobian is analytic; only its orifice slope is taken at
``max(|dp|, h |pLdot|)`` (see :func:`nhms_env.model.jacobian_scalar`); the model itself is
never regularised.

The Jacobian's sparsity (y only through the spring, pL only through piston and orifice, z only
through the bristles) makes ``W = I - gamma h J`` solvable by eliminating pL and z onto the
velocity row: one scalar pivot ``1 + O(h)`` instead of a pivoted 4x4 LU. The pivot tends to 1 as
the step shrinks, so a step whose pivot degenerates is rejected by the error test and retried
smaller, never left singular. The stages live in scalars (registers), not arrays.

Inputs are held over each sample interval (zero-order hold) and every fault event is a segment
boundary, so the integrator never steps across a discontinuity. Faults act through
:mod:`nhms_env._schedule`'s effective parameters and inputs, whatever their target.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba import prange

from ._schedule import segment_constants, segment_targets
from ._threads import compile_twice
from .model import jacobian_scalar, model_constants, rhs_scalar

# Rodas3 (Sandu et al. 1997): order 3, embedded order 2, L-stable and stiffly accurate, in the
# transformed form (I/(gamma h) - J) k_i = f(x + sum a_ij k_j) + sum c_ij k_j / h + g_i h f_t.
_GAMMA = 0.5
_A31, _A41, _A43 = 2.0, 2.0, 1.0
_C21, _C31, _C32, _C41, _C42, _C43 = 4.0, 1.0, -1.0, 1.0, -1.0, -8.0 / 3.0
_G1, _G2 = 0.5, 1.5
_H_MIN = 1e-13  # s; below this the state is diverging
_P_LIMIT = 1e5  # bar; a load pressure beyond this is a diverged state, not physics

# Compile cost: numba's ``inline="always"`` inlines at the level of numba's IR, and every
# inlined call is typed again inside its caller; with the model's helpers inlined at about 30
# sites, compiling ``advance`` took 24 s of CPU (most of a cold ``nhms reproduce``'s
# compilation). Called as ordinary compiled functions, LLVM inlines them anyway: the same
# trajectories bit for bit, at the same speed, for 8 s. Only ``_steps`` stays inlined, into
# its two specialisations below (a literal ``general`` removes the general ramp's code), and
# ``_schedule.effective_value`` (called with literal target indices, which would otherwise
# each compile a specialisation of its own).

# Status codes returned by the kernels.
OK, STEP_TOO_SMALL, NOT_FINITE = 0, 1, 2


# Large outputs are allocated here, not by numpy: numpy advises transparent huge pages for big
# arrays, and where the kernel then compacts memory on every fault (THP "defrag=madvise", as on
# the benchmark VM) first touching 164 MB took 0.51 s instead of 0.06 s.
@numba.njit(cache=True)
def empty_states(runs: int, n: int) -> np.ndarray:
    """Uninitialised (4, runs, n) float64 array for the kernel's states."""
    return np.empty((4, runs, n))


@numba.njit(cache=True)
def empty_rows(runs: int, n: int) -> np.ndarray:
    """Uninitialised (runs, n) float64 array."""
    return np.empty((runs, n))


@numba.njit(cache=True, error_model="numpy")
def _w_solve(
    W: tuple[float, float, float, float, float, float, float, float, float, float],
    b0: float,
    b1: float,
    b2: float,
    b3: float,
) -> tuple[float, float, float, float]:
    """Solve ``W k = b`` for the NHMS-structured ``W = I - gh J`` (see the module docstring)."""
    gh, w10, _w11, w12, w13, w21, i22, w31, i33, is_ = W
    k1 = (b1 - w10 * b0 - w12 * i22 * b2 - w13 * i33 * b3) * is_
    return b0 + gh * k1, k1, (b2 - w21 * k1) * i22, (b3 - w31 * k1) * i33


@numba.njit(cache=True, error_model="numpy", inline="always")
def _steps(
    general: bool, y: float, v: float, pL: float, z: float, t: float, b: float, h: float,
    ts: float, P: np.ndarray, sv: np.ndarray, u1: float, u2: float, seg: Any, rtol: float,
    atol: np.ndarray,
) -> tuple[float, float, float, float, float, float, int]:  # fmt: skip
    """Rodas3 steps from ``t`` to the segment's end ``b`` (see :func:`advance`); returns the
    state, the time reached, the step-size proposal and the status."""
    a0, a1, a2, a3 = atol[0], atol[1], atol[2], atol[3]
    _, C, A, fc, fs, s2, xv, p, cl_a, slope = seg
    cp = C[1]
    C1, A1, fc1, fs1, s21, xv1, p1 = C, A, fc, fs, s2, xv, p
    status = OK
    while t < b:
        hh = h
        last = False
        if t + hh >= b or t + 1.01 * hh >= b:
            hh = b - t
            last = True
        if not (t + hh > t):
            # below the resolution of t itself (huge times): the step cannot advance
            status = STEP_TOO_SMALL
            break
        cl0 = cl_a + slope * (t - ts)
        cl1 = cl_a + slope * (t + hh - ts)
        if general:  # every target at the stage's own time
            C, A, cl0, fc, fs, s2, xv, p = segment_targets(P, sv, t - ts, u1, u2)
            C1, A1, cl1, fc1, fs1, s21, xv1, p1 = segment_targets(P, sv, t + hh - ts, u1, u2)
        f0 = rhs_scalar(y, v, pL, z, xv, p, C, A, cl0, fc, fs, s2)
        jac = jacobian_scalar(v, pL, z, xv, p, C, A, cl0, fc, fs, s2, hh * abs(f0[2]))
        gh = _GAMMA * hh
        w10, w11, w12, w13 = -gh * jac[0], 1.0 - gh * jac[1], -gh * jac[2], -gh * jac[3]
        w21, w31 = -gh * jac[4], -gh * jac[6]
        i22 = 1.0 / (1.0 - gh * jac[5])
        i33 = 1.0 / (1.0 - gh * jac[7])
        is_ = 1.0 / (w11 + gh * w10 - w12 * w21 * i22 - w13 * w31 * i33)
        W = (gh, w10, w11, w12, w13, w21, i22, w31, i33, is_)
        # the explicit time dependence, gamma h^2 f_t: analytic for the c_L ramp alone
        # (d(pLdot)/dt = -cp slope pL), a difference over the step for a general ramp
        ft0, ft1, ft2, ft3 = 0.0, 0.0, -cp * slope * pL * gh * hh, 0.0
        if general:
            fx = rhs_scalar(y, v, pL, z, xv1, p1, C1, A1, cl1, fc1, fs1, s21)
            ft0, ft1 = gh * (fx[0] - f0[0]), gh * (fx[1] - f0[1])
            ft2, ft3 = gh * (fx[2] - f0[2]), gh * (fx[3] - f0[3])
        # stages 1 and 2 share the argument (t, x); stages 3 and 4 are at t + h
        k1 = _w_solve(
            W,
            gh * f0[0] + _G1 * ft0,
            gh * f0[1] + _G1 * ft1,
            gh * f0[2] + _G1 * ft2,
            gh * f0[3] + _G1 * ft3,
        )
        k2 = _w_solve(
            W,
            gh * f0[0] + _GAMMA * _C21 * k1[0] + _G2 * ft0,
            gh * f0[1] + _GAMMA * _C21 * k1[1] + _G2 * ft1,
            gh * f0[2] + _GAMMA * _C21 * k1[2] + _G2 * ft2,
            gh * f0[3] + _GAMMA * _C21 * k1[3] + _G2 * ft3,
        )
        f1 = rhs_scalar(
            y + _A31 * k1[0],
            v + _A31 * k1[1],
            pL + _A31 * k1[2],
            z + _A31 * k1[3],
            xv1,
            p1,
            C1,
            A1,
            cl1,
            fc1,
            fs1,
            s21,
        )
        k3 = _w_solve(
            W,
            gh * f1[0] + _GAMMA * (_C31 * k1[0] + _C32 * k2[0]),
            gh * f1[1] + _GAMMA * (_C31 * k1[1] + _C32 * k2[1]),
            gh * f1[2] + _GAMMA * (_C31 * k1[2] + _C32 * k2[2]),
            gh * f1[3] + _GAMMA * (_C31 * k1[3] + _C32 * k2[3]),
        )
        yn = y + _A41 * k1[0] + _A43 * k3[0]
        vn = v + _A41 * k1[1] + _A43 * k3[1]
        pn = pL + _A41 * k1[2] + _A43 * k3[2]
        zn = z + _A41 * k1[3] + _A43 * k3[3]
        f2 = rhs_scalar(yn, vn, pn, zn, xv1, p1, C1, A1, cl1, fc1, fs1, s21)
        k4 = _w_solve(
            W,
            gh * f2[0] + _GAMMA * (_C41 * k1[0] + _C42 * k2[0] + _C43 * k3[0]),
            gh * f2[1] + _GAMMA * (_C41 * k1[1] + _C42 * k2[1] + _C43 * k3[1]),
            gh * f2[2] + _GAMMA * (_C41 * k1[2] + _C42 * k2[2] + _C43 * k3[2]),
            gh * f2[3] + _GAMMA * (_C41 * k1[3] + _C42 * k2[3] + _C43 * k3[3]),
        )
        # stiffly accurate: the solution is the last stage's argument plus k4, and k4 is
        # its difference to the embedded second-order solution
        yn += k4[0]
        vn += k4[1]
        pn += k4[2]
        zn += k4[3]
        err = max(
            abs(k4[0]) / (a0 + rtol * max(abs(y), abs(yn))),
            abs(k4[1]) / (a1 + rtol * max(abs(v), abs(vn))),
            abs(k4[2]) / (a2 + rtol * max(abs(pL), abs(pn))),
            abs(k4[3]) / (a3 + rtol * max(abs(z), abs(zn))),
        )
        if not (err <= 1.0):
            # rejected, or not finite (max() drops NaN operands, so test the stages too)
            if err != err or not (abs(pn) + abs(vn) + abs(yn) + abs(zn) < math.inf):
                h = 0.1 * hh
                if h < _H_MIN:
                    status = NOT_FINITE
                    break
                continue
            h = hh * max(0.1, 0.8 * (1.0 / err) ** (1.0 / 3.0))
            if h < _H_MIN:
                status = STEP_TOO_SMALL
                break
            continue
        t = b if last else t + hh
        y, v, pL, z = yn, vn, pn, zn
        if not (abs(pL) < _P_LIMIT):
            status = NOT_FINITE
            break
        hnew = hh * min(5.0, 0.8 * (1.0 / max(err, 1e-12)) ** (1.0 / 3.0))
        # a step clipped to land on b says nothing about the natural step size
        h = max(h, hnew) if last else hnew
    return y, v, pL, z, t, h, status


# Two specialisations of one body: the plain one (only c_L may ramp) compiles without the
# general ramp's code, which would otherwise slow every step by about 10 %.
@numba.njit(cache=True, error_model="numpy")
def _plain_steps(
    y: float, v: float, pL: float, z: float, t: float, b: float, h: float, ts: float,
    P: np.ndarray, sv: np.ndarray, u1: float, u2: float, seg: Any, rtol: float, atol: np.ndarray,
) -> tuple[float, float, float, float, float, float, int]:  # fmt: skip
    return _steps(False, y, v, pL, z, t, b, h, ts, P, sv, u1, u2, seg, rtol, atol)


@numba.njit(cache=True, error_model="numpy")
def _general_steps(
    y: float, v: float, pL: float, z: float, t: float, b: float, h: float, ts: float,
    P: np.ndarray, sv: np.ndarray, u1: float, u2: float, seg: Any, rtol: float, atol: np.ndarray,
) -> tuple[float, float, float, float, float, float, int]:  # fmt: skip
    return _steps(True, y, v, pL, z, t, b, h, ts, P, sv, u1, u2, seg, rtol, atol)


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
) -> tuple[int, int, float, float]:
    """Integrate ``x`` in place from ``t0`` to ``t1`` under held commands ``u1`` [m], ``u2`` [bar].

    ``j`` is the current fault segment and ``h`` the step-size proposal; both are returned
    updated with the status and the time reached (``t1`` on success, the failure time otherwise).
    """
    C0 = model_constants(P)
    y, v, pL, z = x[0], x[1], x[2], x[3]
    t = t0
    status = OK
    while t < t1 and status == OK:
        while j + 1 < nseg and seg_t[j + 1] <= t:
            j += 1
        b = t1
        if j + 1 < nseg and seg_t[j + 1] < t1:
            b = seg_t[j + 1]
        sv = seg_v[j]
        ts = seg_t[j]
        # within a segment only c_L may change (its slope enters f_t analytically) unless a
        # fault ramps another target: then every stage takes the targets at its own time
        seg = segment_constants(P, sv, u1, u2, C0)
        if seg[0]:
            y, v, pL, z, t, h, status = _general_steps(
                y, v, pL, z, t, b, h, ts, P, sv, u1, u2, seg, rtol, atol
            )
        else:
            y, v, pL, z, t, h, status = _plain_steps(
                y, v, pL, z, t, b, h, ts, P, sv, u1, u2, seg, rtol, atol
            )
    x[0], x[1], x[2], x[3] = y, v, pL, z
    return status, j, h, t


@numba.njit(cache=True, error_model="numpy")
def _simulate_run(
    r: int | np.int64, x0: np.ndarray, u1: np.ndarray, u2: np.ndarray, P: np.ndarray,
    seg_t: np.ndarray, seg_v: np.ndarray, nseg: np.ndarray, dt: float, h_max: float, rtol: float,
    atol: np.ndarray, out: np.ndarray, status: np.ndarray, fail_t: np.ndarray,
) -> None:  # fmt: skip
    """Run ``r`` of :func:`simulate_kernel`: all its samples, stopping at a failure."""
    n = u1.shape[1]
    # a command shared by every run is passed as one row (see _runner._kernel_rows)
    r1 = r if u1.shape[0] > 1 else 0
    r2 = r if u2.shape[0] > 1 else 0
    x = x0[r].copy()
    for i in range(4):
        out[i, r, 0] = x[i]
    h = h_max
    # not the literal 0: a literal start makes numba type the loop-carried j as
    # Literal[int](0) first and compile advance twice (about 30 s of a cold start)
    j = int(np.int64(0))
    for k in range(n - 1):
        st, j, h, tr = advance(
            x, k * dt, (k + 1) * dt, u1[r1, k], u2[r2, k], P[r], seg_t[r], seg_v[r], nseg[r],
            j, h, rtol, atol,
        )  # fmt: skip
        h = min(h, h_max)
        for i in range(4):
            out[i, r, k + 1] = x[i]
        if st != OK:
            status[r] = st
            fail_t[r] = tr
            break


def _simulate_kernel(
    x0: np.ndarray, u1: np.ndarray, u2: np.ndarray, P: np.ndarray, seg_t: np.ndarray,
    seg_v: np.ndarray, nseg: np.ndarray, dt: float, h_max: float, rtol: float, atol: np.ndarray,
    out: np.ndarray, status: np.ndarray, fail_t: np.ndarray,
) -> None:  # fmt: skip
    """Simulate R runs of n samples: ``out[state, run, sample]`` (state at t_k = k dt); the
    commands ``u1``, ``u2`` are (R, n), or (1, n) for one shared by every run.

    Runs are spread over numba's threads; :func:`simulate_kernel_serial` is the same loop on
    the calling thread (see :mod:`nhms_env._threads` for which one runs).
    """
    for r in prange(x0.shape[0]):
        # prange's index is unsigned: as an int64 both builds call one compiled run
        _simulate_run(
            np.int64(r), x0, u1, u2, P, seg_t, seg_v, nseg, dt, h_max, rtol, atol, out, status,
            fail_t,
        )  # fmt: skip


simulate_kernel, simulate_kernel_serial = compile_twice(_simulate_kernel, error_model="numpy")


@numba.njit(cache=True, error_model="numpy")
def _step_plant(
    r: int | np.int64, x: np.ndarray, k: np.ndarray, u1: np.ndarray, u2: np.ndarray, P: np.ndarray,
    seg_t: np.ndarray, seg_v: np.ndarray, nseg: np.ndarray, jseg: np.ndarray, h: np.ndarray,
    dt: float, h_max: float, rtol: float, atol: np.ndarray, status: np.ndarray,
    fail_t: np.ndarray,
) -> None:  # fmt: skip
    kk = k[r]
    st, jj, hh, tr = advance(
        x[r], kk * dt, (kk + 1) * dt, u1[r], u2[r], P[r], seg_t[r], seg_v[r], nseg[r], jseg[r],
        h[r], rtol, atol,
    )  # fmt: skip
    jseg[r] = jj
    h[r] = min(hh, h_max)
    status[r] = st
    fail_t[r] = tr


#: One plant's step of :func:`step_kernel` (row ``r`` of its arrays), for kernels elsewhere
#: that step plants in their own loops (the isolator's replay).
step_plant = _step_plant


def _step_kernel(
    x: np.ndarray, k: np.ndarray, u1: np.ndarray, u2: np.ndarray, P: np.ndarray,
    seg_t: np.ndarray, seg_v: np.ndarray, nseg: np.ndarray, jseg: np.ndarray, h: np.ndarray,
    dt: float, h_max: float, rtol: float, atol: np.ndarray, status: np.ndarray,
    fail_t: np.ndarray,
) -> None:  # fmt: skip
    """Advance R independent plants by one sample each, in place (for the environments).

    ``x`` (R, 4) states at sample ``k`` (R,) are moved to sample ``k + 1``; ``jseg`` and ``h``
    carry each plant's fault segment and step-size proposal between calls.
    """
    for r in prange(x.shape[0]):
        _step_plant(
            np.int64(r), x, k, u1, u2, P, seg_t, seg_v, nseg, jseg, h, dt, h_max, rtol, atol,
            status, fail_t,
        )  # fmt: skip


step_kernel, step_kernel_serial = compile_twice(_step_kernel, error_model="numpy")


def _salt_cache() -> None:
    # numba keys a cached kernel by its own file only: these kernels also hold compiled code
    # and constants from model.py and _schedule.py, so key them by those sources too
    import sys

    from detectors._kernels import salt_module

    from . import _schedule, model

    salt_module(sys.modules[__name__], model, _schedule)


_salt_cache()
