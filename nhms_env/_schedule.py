"""Compile a list of faults into segments, and the one function that applies a segment.

The effect of faults on the dynamics is a table: one row per segment (the time between two
fault events), four columns per dynamic target (every parameter of ``NHMSParameters``, then
the valve and supply inputs; :data:`DYN_TARGETS`): a scale ``S0 + S1 tau`` and an addition
``A0 + A1 tau``, linear in the time ``tau`` since the segment's start. The effective value of
a target with nominal value ``x`` is ``x (S0 + S1 tau) + A0 + A1 tau``
(:func:`effective_value`); every loop that integrates or reports the plant goes through
:func:`effective_params` and :func:`effective_inputs`, so a fault on any target needs no code
of its own. Measurement targets (``y1``, ``y2``) act on the sensors, not on the dynamics
(:mod:`nhms_env.measurement`).

Every fault event is a segment boundary, so the integrator steps exactly onto it. Event times
within 1e-9 sample of a sample instant are snapped onto ``k * dt`` so that ``14.0`` and
``14000 * 1e-3`` are the same instant (no sliver sub-steps).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numba
import numpy as np

from .faults import INPUTS, MEASUREMENTS, Effect, Fault
from .model import I_A, I_CL, I_FC, I_FS, I_S2, model_constants
from .params import PARAMETER_NAMES, NHMSParameters

#: The targets of the segment table, in column order: the parameters, then the inputs.
DYN_TARGETS: tuple[str, ...] = (*PARAMETER_NAMES, *INPUTS)
N_PARAMS = len(PARAMETER_NAMES)
I_VALVE, I_SUPPLY = N_PARAMS, N_PARAMS + 1
#: Flag columns: 1.0 if a target other than c_L changes within the segment (a general ramp);
#: 1.0 if a parameter of the model's constants (all but cL, Fc, Fs, sigma2) is changed.
SEG_GENERAL = 4 * len(DYN_TARGETS)
SEG_CONSTANTS = SEG_GENERAL + 1
N_SEG_COLS = SEG_GENERAL + 2
# Parameters the integrator takes apart from the model's constants.
_NOT_CONSTANTS = ("cL", "Fc", "Fs", "sigma2")
# Named columns of the built-in kinds' targets (scale S0 or addition A0, and the c_L slope).
_I = {name: i for i, name in enumerate(DYN_TARGETS)}
SEG_CL, SEG_CL_SLOPE = 4 * _I["cL"] + 2, 4 * _I["cL"] + 3
SEG_FC, SEG_FS, SEG_S2 = 4 * _I["Fc"], 4 * _I["Fs"], 4 * _I["sigma2"]
SEG_GV, SEG_BV = 4 * I_VALVE, 4 * I_VALVE + 2
SEG_GS, SEG_BS = 4 * I_SUPPLY, 4 * I_SUPPLY + 2
# Parameters that may be zero (NHMSParameters' rule); all others must stay > 0.
_MAY_BE_ZERO = ("k", "d", "cL", "sigma1", "sigma2")
#: A fault may take a parameter to at most this many times its nominal value (or 1, if the
#: nominal is smaller): far beyond any physical fault, and it keeps the model's products
#: finite (c_L = 1e308 overflowed the integrator).
MAX_FACTOR = 1e6


def identity_row() -> np.ndarray:
    """A segment row without faults: every scale 1, every slope and addition 0."""
    row = np.zeros(N_SEG_COLS)
    row[0:SEG_GENERAL:4] = 1.0
    return row


#: One parameter's four cells (scale, scale slope, addition, addition slope) without faults.
_IDENTITY_CELLS = np.array([1.0, 0.0, 0.0, 0.0])


@numba.njit(cache=True, error_model="numpy", inline="always")
def effective_value(x: float, sv: np.ndarray, k: int, tau: float) -> float:
    """Target ``k`` of nominal value ``x`` under segment row ``sv``, ``tau`` s into it."""
    c = 4 * k
    return x * (sv[c] + sv[c + 1] * tau) + sv[c + 2] + sv[c + 3] * tau


@numba.njit(cache=True, error_model="numpy")
def effective_params(P: np.ndarray, sv: np.ndarray, tau: float, out: np.ndarray) -> None:
    """Effective parameter vector of nominal ``P`` under row ``sv``, ``tau`` s in, into ``out``."""
    for k in range(P.shape[0]):
        out[k] = effective_value(P[k], sv, k, tau)


@numba.njit(cache=True, error_model="numpy")
def effective_inputs(u1: float, u2: float, sv: np.ndarray, tau: float) -> tuple[float, float]:
    """Applied valve opening [m] and supply pressure [bar] of commands ``u1``, ``u2``."""
    return effective_value(u1, sv, I_VALVE, tau), effective_value(u2, sv, I_SUPPLY, tau)


@numba.njit(cache=True, error_model="numpy")
def gain_and_bias(sv: np.ndarray, k: int, tau: float) -> tuple[float, float]:
    """Target ``k``'s total scale and addition under row ``sv``, ``tau`` s in."""
    c = 4 * k
    return sv[c] + sv[c + 1] * tau, sv[c + 2] + sv[c + 3] * tau


@numba.njit(cache=True, error_model="numpy")
def effective_tuple(P: np.ndarray, sv: np.ndarray, tau: float) -> tuple[float, ...]:
    """:func:`effective_params` as a tuple (no allocation; the model's functions take it)."""
    return (
        effective_value(P[0], sv, 0, tau),
        effective_value(P[1], sv, 1, tau),
        effective_value(P[2], sv, 2, tau),
        effective_value(P[3], sv, 3, tau),
        effective_value(P[4], sv, 4, tau),
        effective_value(P[5], sv, 5, tau),
        effective_value(P[6], sv, 6, tau),
        effective_value(P[7], sv, 7, tau),
        effective_value(P[8], sv, 8, tau),
        effective_value(P[9], sv, 9, tau),
        effective_value(P[10], sv, 10, tau),
        effective_value(P[11], sv, 11, tau),
        effective_value(P[12], sv, 12, tau),
        effective_value(P[13], sv, 13, tau),
        effective_value(P[14], sv, 14, tau),
        effective_value(P[15], sv, 15, tau),
    )


assert N_PARAMS == 16, "effective_tuple lists every parameter"


@numba.njit(cache=True, error_model="numpy")
def segment_targets(
    P: np.ndarray, sv: np.ndarray, tau: float, u1: float, u2: float
) -> tuple[Any, float, float, float, float, float, float, float]:
    """The model's constants, A, c_L, Fc, Fs, sigma2 and the applied inputs, ``tau`` s into
    the segment of row ``sv``."""
    Pe = effective_tuple(P, sv, tau)
    xv, p = effective_inputs(u1, u2, sv, tau)
    C = model_constants(Pe)  # type: ignore[arg-type]  # numba compiles it for a tuple too
    return C, Pe[I_A], Pe[I_CL], Pe[I_FC], Pe[I_FS], Pe[I_S2], xv, p


@numba.njit(cache=True, error_model="numpy")
def segment_constants(
    P: np.ndarray, sv: np.ndarray, u1: float, u2: float, C0: Any
) -> tuple[bool, Any, float, float, float, float, float, float, float, float]:
    """What the stages of segment row ``sv`` share: whether a target other than c_L ramps,
    the model's constants (``C0``, those of ``P``, unless a fault changes them), A, Fc, Fs,
    sigma2, the applied inputs, and c_L at the segment's start with its slope (effective_value's
    terms in its order of operations, valid without a general ramp)."""
    C, A = C0, P[I_A]
    if sv[SEG_CONSTANTS] != 0.0:
        C, A, _, _, _, _, _, _ = segment_targets(P, sv, 0.0, u1, u2)
    xv, p = effective_inputs(u1, u2, sv, 0.0)
    return (
        sv[SEG_GENERAL] != 0.0,
        C,
        A,
        effective_value(P[I_FC], sv, I_FC, 0.0),
        effective_value(P[I_FS], sv, I_FS, 0.0),
        effective_value(P[I_S2], sv, I_S2, 0.0),
        xv,
        p,
        effective_value(P[I_CL], sv, I_CL, 0.0),
        P[I_CL] * sv[4 * I_CL + 1] + sv[4 * I_CL + 3],
    )


@numba.njit(cache=True, error_model="numpy")
def sample_values(
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    t: np.ndarray,
    u1: np.ndarray,
    u2: np.ndarray,
    out: np.ndarray,
) -> None:
    """Effective parameters and inputs at sample times ``t`` [s] into ``out`` (n, P + 2)."""
    j = 0
    npar = P.shape[0]
    for i in range(t.shape[0]):
        while j + 1 < seg_t.shape[0] and seg_t[j + 1] <= t[i]:
            j += 1
        tau = t[i] - seg_t[j]
        sv = seg_v[j]
        for k in range(npar):
            out[i, k] = effective_value(P[k], sv, k, tau)
        out[i, npar] = effective_value(u1[i], sv, I_VALVE, tau)
        out[i, npar + 1] = effective_value(u2[i], sv, I_SUPPLY, tau)


def check_faults(faults: object) -> tuple[Fault, ...]:
    """Validate a fault list (any iterable of Fault objects)."""
    if isinstance(faults, Fault):
        return (faults,)
    if faults is None:
        return ()
    if not isinstance(faults, Iterable) or isinstance(faults, str | bytes):
        raise ValueError(f"faults must be a sequence of fault objects, got {faults!r}")
    out = tuple(faults)
    for f in out:
        if not isinstance(f, Fault):
            raise ValueError(
                "faults must contain LeakageFault, FrictionFault, SensorFault, ActuatorFault "
                f"or other Fault objects, got {f!r}"
            )
    return out


def snap(t: float, dt: float) -> float:
    """Snap an event time onto the sample grid when it is within 1e-9 sample of it."""
    r = t / dt
    if not abs(r) < 2**53:  # far beyond any run (or not finite): nothing to snap onto
        return t
    k = round(r)
    return k * dt if abs(t - k * dt) <= 1e-9 * dt else t


def _dynamic(f: Fault) -> list[Effect]:
    return [e for e in f.effects() if e.target not in MEASUREMENTS]


def _fill_row(row: np.ndarray, faults: Sequence[Fault], t0: float, mid: float) -> None:
    """Accumulate the active faults' effects on the segment starting at ``t0``."""
    ramping: dict[int, tuple[Fault, Effect]] = {}
    for f in faults:
        if not bool(f.active(mid)):
            continue
        for e in _dynamic(f):
            c = 4 * _I[e.target]
            on_ramp = e.ramp > 0.0 and mid < f.start + e.ramp
            frac = min(max((t0 - f.start) / e.ramp, 0.0), 1.0) if on_ramp else 1.0
            if e.mode == "add":
                if on_ramp:
                    row[c + 2] += e.magnitude * frac if f.start <= t0 else 0.0
                    row[c + 3] += e.magnitude / e.ramp
                else:
                    row[c + 2] += e.magnitude
                if e.rate != 0.0:
                    row[c + 2] += e.rate * (t0 - f.start)
                    row[c + 3] += e.rate
            elif on_ramp:
                if c in ramping:
                    raise ValueError(
                        f"{ramping[c][0]!r} and {f!r} both ramp a scale of {e.target} at "
                        f"t = {t0:.6g} s; let one ramp finish before the other starts"
                    )
                ramping[c] = (f, e)
            else:
                row[c] *= e.magnitude
    for c, (f, e) in ramping.items():  # the one ramping factor of a target, after the steps
        frac = min(max((t0 - f.start) / e.ramp, 0.0), 1.0)
        row[c + 1] = row[c] * (e.magnitude - 1.0) / e.ramp
        row[c] *= 1.0 + (e.magnitude - 1.0) * frac
    slopes = row[1:SEG_GENERAL:2].copy()
    slopes[(SEG_CL_SLOPE - 1) // 2] = 0.0
    row[SEG_GENERAL] = 1.0 if slopes.any() else 0.0
    row[SEG_CONSTANTS] = 0.0
    for name in PARAMETER_NAMES:
        c = 4 * _I[name]
        if name not in _NOT_CONSTANTS and (row[c : c + 4] != (1.0, 0.0, 0.0, 0.0)).any():
            row[SEG_CONSTANTS] = 1.0


def check_row(row: np.ndarray, base: NHMSParameters, t0: float, t1: float) -> None:
    """Raise ValueError if segment ``row`` (from ``t0`` to ``t1``, s) takes a parameter of
    ``base`` out of its allowed range (bounded factor, positive, c_L >= 0)."""
    cells = row[: 4 * N_PARAMS].reshape(N_PARAMS, 4)
    touched = np.flatnonzero((cells != _IDENTITY_CELLS).any(axis=1)).tolist()
    for k in touched:
        name = PARAMETER_NAMES[k]
        for tt in (t0, t1):
            nominal = getattr(base, name)
            v = float(effective_value(nominal, row, k, tt - t0))
            bound = MAX_FACTOR * max(abs(nominal), 1.0)
            if abs(v) > bound:
                raise ValueError(
                    f"faults make the plant's {name} {v:.4g} at t = {tt:.6g} s, more than "
                    f"{MAX_FACTOR:g} times its nominal {nominal:g} (bound {bound:g})"
                )
            if name == "cL":
                c = base.cL + row[SEG_CL] + row[SEG_CL_SLOPE] * (tt - t0)
                if c < -1e-12:
                    raise ValueError(
                        f"faults make the total leakage coefficient negative ({c:.4g} cm^3/s/bar "
                        f"at t = {tt:.6g} s); c_L must stay >= 0"
                    )
                continue
            rule = ">= 0" if name in _MAY_BE_ZERO else "> 0"
            if not (v >= 0.0 if name in _MAY_BE_ZERO else v > 0.0) or not np.isfinite(v):
                raise ValueError(
                    f"faults make the plant's {name} {v:.4g} at t = {tt:.6g} s; "
                    f"NHMSParameters.{name} must stay finite and {rule}"
                )


def compile_schedule(
    faults: Sequence[Fault], dt: float, duration: float, base: NHMSParameters | float
) -> tuple[np.ndarray, np.ndarray]:
    """Segment start times (S,) and effect table (S, N_SEG_COLS) for one run.

    ``base`` is the nominal plant (a float: its c_L, the rest nominal) against which the
    effective parameters are checked.
    """
    prm = base if isinstance(base, NHMSParameters) else NHMSParameters(cL=float(base))
    events = {0.0}
    for f in faults:
        if not _dynamic(f):
            continue  # measurement only: no effect on the dynamics
        for te in f.event_times():
            te = snap(te, dt)
            if 0.0 < te < duration:
                events.add(te)
    seg_t = np.array(sorted(events), dtype=np.float64)
    seg_v = np.tile(identity_row(), (seg_t.size, 1))
    ends = np.append(seg_t[1:], duration)
    for j, (t0, t1) in enumerate(zip(seg_t, ends, strict=True)):
        mid = 0.5 * (t0 + t1) if t1 > t0 else t0
        _fill_row(seg_v[j], faults, float(t0), float(mid))
        check_row(seg_v[j], prm, float(t0), float(t1))
    return seg_t, seg_v
