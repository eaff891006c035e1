"""The NHMS dynamic model, paper Eqs. (1)-(14), and its steady state.

State ``x = (y, ydot, pL, z)``: position [m], velocity [m/s], load pressure [bar] and LuGre
bristle deflection [m]. Inputs: valve opening ``x_v`` [m] and supply pressure ``p`` [bar].

The orifice law uses the physically reversing flow ``sign(dp) * sqrt(|dp|)`` with
``dp = p - sign(x_v) * pL`` (docs/MODEL.md#orifice-sign), so the right-hand side is defined
for every state.
The compiled kernels take the parameters as a vector ``P`` in
:data:`nhms_env.params.PARAMETER_NAMES` order; the effective (fault-modified) leakage and
friction values are passed separately so that the same kernel serves faulty plants.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._validate import real_array, real_number
from .params import NHMSParameters

__all__ = [
    "friction_steady",
    "rhs",
    "steady_state",
    "valve_flow",
]

# Indices into the parameter vector (PARAMETER_NAMES order).
I_M, I_K, I_D, I_A, I_BETA, I_VT, I_RHO, I_W, I_CD, I_CL = range(10)
I_S0, I_S1, I_S2, I_FC, I_FS, I_VS = range(10, 16)

# The orifice Jacobian 1/sqrt(|dp|) is unbounded at dp = 0. The Jacobian (never the model) floors
# |dp| to stay finite; a fixed larger floor (such as 1e-10 bar) understates the stiffness at
# rest with tiny leakage. The integrator raises the floor to the pressure change of the step
# (see jacobian_scalar), which at rest is near 0 again.
_JAC_DP_FLOOR = 1e-300


@numba.njit(cache=True, error_model="numpy")
def _sign(a: float) -> float:
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return 0.0


@numba.njit(cache=True, error_model="numpy")
def flow_gain(P: np.ndarray) -> float:
    """``1e5 sqrt(10) Cd w / sqrt(rho)`` in cm^3/s per m per sqrt(bar) (Eq. 1 times 50/3)."""
    return 1e5 * math.sqrt(10.0) * P[I_CD] * P[I_W] / math.sqrt(P[I_RHO])


@numba.njit(cache=True, error_model="numpy")
def _valve_flow(xv: float, p: float, pL: float, kq: float) -> float:
    dp = p - _sign(xv) * pL
    return kq * xv * _sign(dp) * math.sqrt(abs(dp))


Constants = tuple[float, float, float, float, float, float, float, float, float]


@numba.njit(cache=True, error_model="numpy")
def model_constants(P: np.ndarray) -> Constants:
    """Per-plant constants of the kernels, computed once per integration call.

    ``(kq, cp, A/10, k, d, 1/M, 1/vs, sigma0, sigma1)``: the orifice gain :func:`flow_gain`
    [cm^3/s per m per sqrt(bar)], ``4 beta / Vt`` [bar/cm^3], and reciprocals so the stages
    multiply instead of divide.
    """
    return (
        flow_gain(P),
        4.0 * P[I_BETA] / P[I_VT],
        P[I_A] / 10.0,
        P[I_K],
        P[I_D],
        1.0 / P[I_M],
        1.0 / P[I_VS],
        P[I_S0],
        P[I_S1],
    )


@numba.njit(cache=True, error_model="numpy")
def rhs_scalar(
    y: float,
    v: float,
    pL: float,
    z: float,
    xv: float,
    p: float,
    C: Constants,
    A: float,
    cL: float,
    Fc: float,
    Fs: float,
    s2: float,
) -> tuple[float, float, float, float]:
    """Time derivative of the state from scalars; ``C`` from :func:`model_constants`.

    ``A`` is the piston area [mm^2]. Scalars in and out so that the compiled integrator keeps
    every stage in registers.
    """
    kq, cp, a10, k, d, inv_m, inv_vs, s0, s1 = C
    q = _valve_flow(xv, p, pL, kq)
    av = abs(v)
    gs = Fc + (Fs - Fc) * math.exp(-av * inv_vs)  # sigma0 * g(ydot), N
    zdot = v - av * s0 * z / gs
    f_fric = s0 * z + s1 * zdot + s2 * v
    vdot = (a10 * pL - k * y - d * v - f_fric) * inv_m
    pdot = cp * (q - A * v - cL * pL)
    return v, vdot, pdot, zdot


@numba.njit(cache=True, error_model="numpy")
def jacobian_scalar(
    v: float,
    pL: float,
    z: float,
    xv: float,
    p: float,
    C: Constants,
    A: float,
    cL: float,
    Fc: float,
    Fs: float,
    s2: float,
    dp_min: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """The state Jacobian's entries that are not constant.

    Returns ``(J10, J11, J12, J13, J21, J22, J31, J33)``; the others are ``J01 = 1`` and 0
    (y enters only through the spring, pL only through the piston and the orifice).
    The orifice slope is taken at ``max(|dp|, dp_min)`` [bar]. At ``dp = 0`` exactly the true
    slope is infinite, and a linearly implicit step with it cannot move pL at all: pL = p is
    then a false fixed point (cL = 0 plant at rest, then a leak opens). The integrator passes
    the pressure change of the step, ``h |pLdot|``, so the slope is the one over the step's
    reach; where |dp| exceeds it (all regular operation) the Jacobian is exact.
    """
    kq, cp, a10, k, d, inv_m, inv_vs, s0, s1 = C
    av = abs(v)
    sv = _sign(v)
    ex = math.exp(-av * inv_vs)
    gs = Fc + (Fs - Fc) * ex
    dgs_dv = -(Fs - Fc) * inv_vs * ex * sv
    dzd_dz = -av * s0 / gs
    dzd_dv = 1.0 - sv * s0 * z / gs + av * s0 * z * dgs_dv / (gs * gs)
    dF_dz = s0 + s1 * dzd_dz
    dF_dv = s1 * dzd_dv + s2
    dp = p - _sign(xv) * pL
    dq_dpl = -kq * abs(xv) / (2.0 * math.sqrt(max(abs(dp), dp_min, _JAC_DP_FLOOR)))
    return (
        -k * inv_m,
        (-d - dF_dv) * inv_m,
        a10 * inv_m,
        -dF_dz * inv_m,
        -cp * A,
        cp * (dq_dpl - cL),
        dzd_dv,
        dzd_dz,
    )


@numba.njit(cache=True, error_model="numpy")
def rhs_kernel(
    x: np.ndarray,
    xv: float,
    p: float,
    P: np.ndarray,
    cL: float,
    Fc: float,
    Fs: float,
    s2: float,
    out: np.ndarray,
) -> None:
    """Time derivative of the state, written into ``out`` (compiled, allocation-free)."""
    f = rhs_scalar(x[0], x[1], x[2], x[3], xv, p, model_constants(P), P[I_A], cL, Fc, Fs, s2)
    for i in range(4):
        out[i] = f[i]


@numba.njit(cache=True, error_model="numpy")
def jacobian_kernel(
    x: np.ndarray,
    xv: float,
    p: float,
    P: np.ndarray,
    cL: float,
    Fc: float,
    Fs: float,
    s2: float,
    J: np.ndarray,
) -> None:
    """Analytic Jacobian of :func:`rhs_kernel` with respect to the state, into ``J`` (4x4)."""
    C = model_constants(P)
    e = jacobian_scalar(x[1], x[2], x[3], xv, p, C, P[I_A], cL, Fc, Fs, s2, 0.0)
    J[:, :] = 0.0
    J[0, 1] = 1.0
    J[1, 0], J[1, 1], J[1, 2], J[1, 3] = e[0], e[1], e[2], e[3]
    J[2, 1], J[2, 2] = e[4], e[5]
    J[3, 1], J[3, 3] = e[6], e[7]


def _params(params: NHMSParameters | None) -> NHMSParameters:
    if params is None:
        return NHMSParameters()
    if not isinstance(params, NHMSParameters):
        raise ValueError(f"params must be an NHMSParameters instance or None, got {type(params)!r}")
    return params


def rhs(
    t: float,
    state: np.ndarray,
    x_v: float,
    p: float,
    params: NHMSParameters | None = None,
) -> np.ndarray:
    """Right-hand side of Eqs. (1)-(14) for a fault-free plant.

    Parameters
    ----------
    t : float
        Time, s (the model is autonomous; kept for ``solve_ivp``-style signatures).
    state : array_like, shape (4,)
        ``(y [m], ydot [m/s], pL [bar], z [m])``.
    x_v : float
        Valve opening, m.
    p : float
        Supply pressure, bar.
    params : NHMSParameters, optional
        Defaults to Table I.

    Returns
    -------
    numpy.ndarray, shape (4,)
        ``(ydot [m/s], yddot [m/s^2], pLdot [bar/s], zdot [m/s])``.
    """
    prm = _params(params)
    x = real_array("state", state)
    if x.shape != (4,):
        raise ValueError(f"state must be 4 numbers (y, ydot, pL, z), got shape {x.shape}")
    xv = real_number("x_v", x_v, "m")
    pp = real_number("p", p, "bar")
    out = np.empty(4)
    rhs_kernel(x, xv, pp, prm.as_array(), prm.cL, prm.Fc, prm.Fs, prm.sigma2, out)
    return out


def valve_flow(
    x_v: np.ndarray | float,
    p: np.ndarray | float,
    pL: np.ndarray | float,
    params: NHMSParameters | None = None,
) -> np.ndarray:
    """Orifice flow ``Q_L * 50/3`` of Eq. (1), cm^3/s, with reversing flow for ``dp < 0``.

    Parameters
    ----------
    x_v : array_like
        Valve opening, m.
    p : array_like
        Supply pressure, bar.
    pL : array_like
        Load pressure, bar.
    params : NHMSParameters, optional
        Defaults to Table I.
    """
    prm = _params(params)
    xv = real_array("x_v", x_v, "m")
    dp = real_array("p", p, "bar") - np.sign(xv) * real_array("pL", pL, "bar")
    return np.asarray(prm.flow_gain * xv * np.sign(dp) * np.sqrt(np.abs(dp)))


def steady_pressure(x_v: float, p: float, cL: float, kq: float) -> float:
    """Load pressure at rest solving ``kq x_v sqrt(p - sign(x_v) pL) = cL pL``, bar.

    With ``u = sqrt(p - |pL|)`` the balance is the quadratic ``cL u^2 + kq |x_v| u - cL p = 0``,
    solved in the cancellation-free form ``u = 2 cL p / (kq |x_v| + sqrt((kq x_v)^2 + 4 cL^2 p))``.
    ``cL = 0`` gives ``pL = sign(x_v) p``; a closed valve gives ``pL = 0``.
    """
    if x_v == 0.0:
        return 0.0
    a = kq * abs(x_v)
    if a == 0.0 and cL == 0.0:
        return 0.0  # no valve flow and no leakage: the limit of cL -> 0 at kq = 0
    # Both coefficients scaled by the power of two nearest the larger one, so that a huge
    # leakage (2 cL p) or valve gain cannot overflow to inf/inf; scaling by a power of two is
    # exact, so every other input gives the bits of the unscaled formula. hypot keeps tiny
    # coefficients from underflowing to 0/0.
    e = -math.frexp(max(a, cL))[1]
    a, c = math.ldexp(a, e), math.ldexp(cL, e)
    u = 2.0 * c * p / (a + math.hypot(a, 2.0 * c * math.sqrt(p)))
    u = min(u, math.sqrt(p))
    return math.copysign(p - u * u, x_v)


def steady_state(
    x_v: float, p: float, params: NHMSParameters | None = None
) -> tuple[float, float, float, float]:
    """Rest equilibrium ``(y, ydot, pL, z)`` for constant valve opening and supply pressure.

    At rest (``ydot = 0``, ``z = 0``) the flow balance Eq. (21) fixes ``pL`` and the force
    balance Eq. (20) ``y = A pL / (10 k)``. This equilibrium is exact for the dynamic model.

    Parameters
    ----------
    x_v : float
        Valve opening, m.
    p : float
        Supply pressure, bar (>= 0).
    params : NHMSParameters, optional
        Defaults to Table I (note: ``cL = 0`` then gives ``pL = p``).

    Returns
    -------
    tuple of float
        ``(y [m], 0.0 [m/s], pL [bar], 0.0 [m])``.
    """
    prm = _params(params)
    try:
        xv = real_number("x_v", x_v, "m")
        pp = real_number("p", p, "bar")
    except ValueError as exc:
        raise ValueError(f"steady_state: {exc}") from None
    if pp < 0.0:
        raise ValueError(f"steady_state: p (supply pressure) must be >= 0 bar, got {pp}")
    pL = steady_pressure(xv, pp, prm.cL, prm.flow_gain)
    if prm.k == 0.0:
        raise ValueError("steady_state needs a spring (params.k > 0) to fix the rest position")
    y = prm.A / (10.0 * prm.k) * pL  # the ratio first: A pL overflows at extreme pressures
    if not math.isfinite(y):
        raise ValueError(f"steady_state: p = {pp} bar puts the rest position beyond 1e308 m")
    return (y, 0.0, pL, 0.0)


def friction_steady(
    v: np.ndarray | float,
    params: NHMSParameters | None = None,
    *,
    Fc: float | None = None,
    Fs: float | None = None,
    sigma2: float | None = None,
) -> np.ndarray:
    """Steady-state LuGre friction force at constant velocity, N (docs/MODEL.md#eq18-sigma0).

    ``F = (Fc + (Fs - Fc) exp(-|v|/vs)) sign(v) + sigma2 v``.
    """
    prm = _params(params)
    fc = prm.Fc if Fc is None else real_number("Fc", Fc, "N")
    fs = prm.Fs if Fs is None else real_number("Fs", Fs, "N")
    s2 = prm.sigma2 if sigma2 is None else real_number("sigma2", sigma2, "N s/m")
    vv = real_array("v", v, "m/s")
    return np.asarray((fc + (fs - fc) * np.exp(-np.abs(vv) / prm.vs)) * np.sign(vv) + s2 * vv)
