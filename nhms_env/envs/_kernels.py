"""One compiled call per env step for all plants: actions, PID, integration, measurement, reward.

Written in Python, a vector step costs more than the integration itself (command checks,
state copies for failure recovery, a PID, sensor-fault arithmetic and clipping as some thirty
numpy calls). Here each plant's step is one function, :func:`_plant_step`, run by a
serial and a parallel driver; both drivers run the same body, so a plant's result does not
depend on the batch size or on the number of threads.

A step is all-or-nothing: states, PID rows, observations, commands, clipped actions and rewards
are computed into scratch rows and committed only when every plant integrated, so a failing
plant leaves the whole batch at the previous sample.

Layout of ``cfg`` (float64): valve [m], valve_range [m], supply [bar], supply_range [bar],
energy_weight, dt [s], has_pid (0/1), kp [m/m], ki [m/(m s)], kd [m s/m], limit [m], alpha
(derivative filter pole), setpoint [m]. ``pid`` rows: integral [m s], filtered derivative
[m/s], previous measured position [m], last correction [m]. Sensor-fault rows ``sf``: first
and end sample, magnitude, rate [unit/s], ramp [s], sensor (0 position, 1 pressure) and mode
(:data:`SF_MODES`): one row per measurement effect of a fault (``Fault.effects``).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import prange

from .._integrator import OK, advance
from .._threads import compile_twice

N_CFG = 13
(
    C_VALVE,
    C_VALVE_RANGE,
    C_SUPPLY,
    C_SUPPLY_RANGE,
    C_ENERGY,
    C_DT,
    C_HAS_PID,
    C_KP,
    C_KI,
    C_KD,
    C_LIMIT,
    C_ALPHA,
    C_SETPOINT,
) = range(N_CFG)

#: Columns of a measurement-effect row, and its modes (add, scale, noise) by code.
N_SF = 7
SF_MODES = ("add", "scale", "noise")

# scratch columns: new state (4), PID row (4), observation (4), h, segment, commands (2),
# clipped actions (2), reward
_X, _PID, _OBS, _H, _J, _U, _A, _R = 0, 4, 8, 12, 13, 14, 16, 18
_NS = 19


@numba.njit(cache=True, error_model="numpy", inline="always")
def _plant_step(
    i: int,
    action: np.ndarray,
    cfg: np.ndarray,
    pid: np.ndarray,
    obs: np.ndarray,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    noise: np.ndarray,
    npos: np.ndarray,
    std: np.ndarray,
    sf: np.ndarray,
    state: np.ndarray,
    k: np.ndarray,
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    nseg: np.ndarray,
    jseg: np.ndarray,
    h: np.ndarray,
    rtol: float,
    atol: np.ndarray,
    status: np.ndarray,
    fail_t: np.ndarray,
    new: np.ndarray,
) -> None:
    dt = cfg[C_DT]
    a0 = min(max(action[i, 0], -1.0), 1.0)
    a1 = min(max(action[i, 1], -1.0), 1.0)
    row = new[i]
    row[_A] = a0
    row[_A + 1] = a1
    u0 = cfg[C_VALVE] + cfg[C_VALVE_RANGE] * a0
    integ, deriv, prev, corr = pid[i, 0], pid[i, 1], pid[i, 2], pid[i, 3]
    if cfg[C_HAS_PID] != 0.0:
        # position loop on the last measured position; conditional integration at saturation
        y1 = obs[i, 0]
        alpha = cfg[C_ALPHA]
        lim = cfg[C_LIMIT]
        e = cfg[C_SETPOINT] - y1
        deriv = alpha * deriv - (1.0 - alpha) * (y1 - prev) / dt
        prev = y1
        integ_new = integ + e * dt
        raw = cfg[C_KP] * e + cfg[C_KI] * integ_new + cfg[C_KD] * deriv
        if not (abs(raw) > lim):
            integ = integ_new
        raw = cfg[C_KP] * e + cfg[C_KI] * integ + cfg[C_KD] * deriv
        corr = min(max(raw, -lim), lim)
        u0 += corr
    u1 = cfg[C_SUPPLY] + cfg[C_SUPPLY_RANGE] * a1
    row[_U] = u0
    row[_U + 1] = u1
    row[_R] = (-cfg[C_ENERGY] * 0.5) * (a0 * a0 + a1 * a1)
    x = new[i, _X : _X + 4]
    for c in range(4):
        x[c] = state[i, c]
    kk = k[i]
    st, jj, hh, tr = advance(
        x, kk * dt, (kk + 1) * dt, u0, u1, P[i], seg_t[i], seg_v[i], nseg[i], jseg[i], h[i],
        rtol, atol,
    )  # fmt: skip
    status[i] = st
    fail_t[i] = tr
    new[i, _H] = min(hh, dt)
    new[i, _J] = jj
    new[i, _PID] = integ
    new[i, _PID + 1] = deriv
    new[i, _PID + 2] = prev
    new[i, _PID + 3] = corr
    _observe(i, kk + 1, x[0], x[2], u0, u1, dt, noise, npos, std, sf, obs_low, obs_high, new[i])


@numba.njit(cache=True, error_model="numpy", inline="always")
def _observe(
    i: int,
    k: int,
    y: float,
    pL: float,
    u0: float,
    u1: float,
    dt: float,
    noise: np.ndarray,
    npos: np.ndarray,
    std: np.ndarray,
    sf: np.ndarray,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    row: np.ndarray,
) -> None:
    """Observation of plant i at sample k into ``row[_OBS:_OBS + 4]``: measurements (white noise
    scaled and offset by the active sensor faults) and the applied commands, clipped."""
    kn = float(k)
    off0 = 0.0
    off1 = 0.0
    s0 = 1.0
    s1 = 1.0
    g0 = 1.0
    g1 = 1.0
    for f in range(sf.shape[1]):
        r = sf[i, f]
        if kn >= r[0] and kn < r[1]:
            el = kn * dt - r[0] * dt  # time since the fault's first sample, s
            size = r[2]
            if r[4] > 0.0:
                frac = min(max(el / r[4], 0.0), 1.0)
                size = r[2] * frac if r[6] == 0.0 else 1.0 + (r[2] - 1.0) * frac
            if r[6] == 0.0:
                off = size + r[3] * el
                if r[5] == 1.0:
                    off1 += off
                else:
                    off0 += off
            elif r[6] == 1.0:
                if r[5] == 1.0:
                    g1 *= size
                else:
                    g0 *= size
            elif r[5] == 1.0:
                s1 *= size
            else:
                s0 *= size
    w = noise[i, npos[i]]
    vals = ((y * g0 + off0) + s0 * (w[0] * std[0]), (pL * g1 + off1) + s1 * (w[1] * std[1]), u0, u1)
    for c in range(4):
        row[_OBS + c] = min(max(vals[c], obs_low[c]), obs_high[c])


@numba.njit(cache=True, error_model="numpy")
def observe_plant(
    i: int,
    cfg: np.ndarray,
    obs: np.ndarray,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    noise: np.ndarray,
    npos: np.ndarray,
    std: np.ndarray,
    sf: np.ndarray,
    state: np.ndarray,
    k: np.ndarray,
    u: np.ndarray,
) -> None:
    """Observe plant i at its current sample into ``obs[i]`` (at reset), using one noise draw."""
    row = np.empty(_NS)
    _observe(
        i, k[i], state[i, 0], state[i, 2], u[i, 0], u[i, 1], cfg[C_DT], noise, npos, std, sf,
        obs_low, obs_high, row,
    )  # fmt: skip
    for c in range(4):
        obs[i, c] = row[_OBS + c]
    npos[i] += 1


@numba.njit(cache=True, error_model="numpy")
def _commit(
    pid: np.ndarray,
    obs: np.ndarray,
    npos: np.ndarray,
    state: np.ndarray,
    k: np.ndarray,
    jseg: np.ndarray,
    h: np.ndarray,
    u: np.ndarray,
    a_out: np.ndarray,
    reward: np.ndarray,
    status: np.ndarray,
    new: np.ndarray,
) -> int:
    """Commit every plant's new row, or none; returns the first failing plant (or -1)."""
    n = state.shape[0]
    for i in range(n):
        if status[i] != OK:
            return i
    for i in range(n):
        for c in range(4):
            state[i, c] = new[i, _X + c]
            pid[i, c] = new[i, _PID + c]
            obs[i, c] = new[i, _OBS + c]
        for c in range(2):
            u[i, c] = new[i, _U + c]
            a_out[i, c] = new[i, _A + c]
        reward[i] = new[i, _R]
        h[i] = new[i, _H]
        jseg[i] = int(new[i, _J])
        k[i] += 1
        npos[i] += 1
    return -1


def _env_step(
    action: np.ndarray,
    cfg: np.ndarray,
    pid: np.ndarray,
    obs: np.ndarray,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    noise: np.ndarray,
    npos: np.ndarray,
    std: np.ndarray,
    sf: np.ndarray,
    state: np.ndarray,
    k: np.ndarray,
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    nseg: np.ndarray,
    jseg: np.ndarray,
    h: np.ndarray,
    rtol: float,
    atol: np.ndarray,
    u: np.ndarray,
    a_out: np.ndarray,
    reward: np.ndarray,
    status: np.ndarray,
    fail_t: np.ndarray,
    new: np.ndarray,
) -> int:
    """Step every plant, spread over numba's threads; returns the first failing plant or -1
    (committed)."""
    for i in prange(state.shape[0]):  # a plain range when compiled without parallel
        _plant_step(
            i, action, cfg, pid, obs, obs_low, obs_high, noise, npos, std, sf, state, k, P,
            seg_t, seg_v, nseg, jseg, h, rtol, atol, status, fail_t, new,
        )  # fmt: skip
    return _commit(pid, obs, npos, state, k, jseg, h, u, a_out, reward, status, new)


env_step, env_step_serial = compile_twice(_env_step, error_model="numpy")


def _salt_cache() -> None:
    # numba keys a cached kernel by its own file only: these kernels also hold compiled code
    # and constants from the integrator and the model, so key them by those sources too
    import sys

    from detectors._kernels import salt_module

    from .. import _integrator, _schedule, model

    salt_module(sys.modules[__name__], _integrator, model, _schedule)


_salt_cache()
