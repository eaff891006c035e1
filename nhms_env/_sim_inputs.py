"""Checking and preparing one run's inputs for the simulator: time grid, commands, fault
schedule, plant, initial state, seeds, and the size of what a simulation would allocate."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._schedule import (
    I_SUPPLY,
    I_VALVE,
    N_PARAMS,
    SEG_GENERAL,
    check_faults,
    compile_schedule,
    effective_inputs,
    effective_params,
    identity_row,
    sample_values,
)
from ._validate import is_real, real_array, real_number, to_float
from .faults import Fault
from .measurement import SensorNoise
from .model import I_A, I_CL, I_K, flow_gain, steady_pressure
from .params import NHMSParameters

#: Valve openings beyond this are rejected, m: a servo-valve stroke is ~1e-3 m
#: (docs/MODEL.md, units).
VALVE_LIMIT = 1e-2
#: Supply pressures beyond this are rejected, bar.
SUPPLY_LIMIT = 1e3
#: Longest accepted run, s. float64 time resolves 1.2e-10 s at 1e6 s, still far below the
#: integrator's smallest sub-steps; much later times could not advance a step at all.
MAX_DURATION = 1e6
#: Largest estimated allocation of one ``simulate``/``simulate_batch`` call, bytes (4 GiB).
#: A module attribute so that a machine with the memory can raise it.
MEMORY_LIMIT = 4 * 2**30
#: float64 arrays per sample that ``simulate`` keeps (states, measurements, commands, applied
#: inputs, active parameters, time) and per run-sample that ``simulate_batch`` allocates at
#: once (states and measurements; the applied inputs and parameters follow on first access).
SIMULATE_ARRAYS = 16
BATCH_ARRAYS = 6

InputLike = float | np.ndarray | Sequence[float] | Callable[[np.ndarray], Any]


def check_time(duration: object, dt: object) -> tuple[float, int]:
    """(dt [s], number of samples) of a run of ``duration`` [s] sampled every ``dt`` [s]."""
    vals = []
    for name, v in (("duration", duration), ("dt", dt)):
        if not is_real(v) or not math.isfinite(to_float(v)) or to_float(v) <= 0.0:
            raise ValueError(f"{name} must be a positive finite number of seconds, got {v!r:.40}")
        vals.append(to_float(v))
    d, h = vals
    if d > MAX_DURATION:
        raise ValueError(
            f"duration must be at most {MAX_DURATION:g} s (float64 time cannot resolve the "
            f"integrator's sub-steps beyond it), got {d:g} s"
        )
    ratio = d / h
    if not ratio < 2**53:
        raise ValueError(f"duration / dt = {ratio:g} samples is too many to count (limit 2^53)")
    n = round(ratio)
    if n < 2 or abs(n * h - d) > 1e-9 * d:
        raise ValueError(f"duration ({d} s) must be a whole number (>= 2) of samples of dt ({h} s)")
    return h, n


def format_bytes(b: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= size:
            return f"{b / size:.4g} {unit}"
    return f"{b / 1e3:.4g} kB"


def check_memory(what: str, runs: int, n: int, arrays_per_sample: int) -> None:
    """Refuse a simulation whose arrays would exceed :data:`MEMORY_LIMIT` before allocating."""
    # read where users set it: nhms_env.simulator re-exports this module's default
    limit = getattr(sys.modules.get("nhms_env.simulator"), "MEMORY_LIMIT", MEMORY_LIMIT)
    need = 8.0 * arrays_per_sample * min(runs * n, 2**1000)  # within the float range
    if need > limit:
        size = f"{runs} runs x {n} samples" if runs > 1 else f"{n} samples"
        names = "n_runs, duration/dt" if runs > 1 else "duration/dt"
        raise ValueError(
            f"{names}: {what} of {size} would allocate about {format_bytes(need)} "
            f"({arrays_per_sample} float64 arrays per sample), above the limit of "
            f"{format_bytes(limit)} (nhms_env.simulator.MEMORY_LIMIT); use fewer runs, "
            "a shorter duration or a larger dt, or simulate in chunks"
        )


def input_array(
    name: str, value: InputLike, t: np.ndarray, lo: float, hi: float, unit: str
) -> np.ndarray:
    """A command as one float64 value per sample, checked to lie in [lo, hi] ``unit``."""
    n = t.size
    if callable(value):
        arr = _call_input(name, value, t, unit)
    else:
        arr = real_array(name, value, unit)  # a copy: results never alias the caller's array
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        elif arr.shape != (n,):
            raise ValueError(
                f"{name} must be a constant, a callable of time or an array with one value per "
                f"sample ({n} values), got shape {arr.shape}"
            )
    bad = ~np.isfinite(arr)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"{name} must be finite; sample {k} (t = {t[k]:.6g} s) is {arr[k]}")
    out = (arr < lo) | (arr > hi)
    if out.any():
        k = int(np.argmax(out))
        hint = " (x_v is in metres, not millimetres)" if name == "valve" else ""
        raise ValueError(
            f"{name} must lie in [{lo:g}, {hi:g}] {unit}{hint}; sample {k} is {arr[k]:g}"
        )
    return arr


def _call_input(name: str, value: Callable[[np.ndarray], Any], t: np.ndarray, unit: str) -> Any:
    n = t.size
    try:
        arr = real_array(name, value(t), unit)
        if arr.shape not in ((), (n,)):
            raise ValueError(f"{name} returned shape {arr.shape}")
    except (TypeError, ValueError, ArithmeticError):
        try:
            arr = np.array([real_number(name, value(tk), unit) for tk in t.tolist()])
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise ValueError(
                f"{name} callable must return a real number per time (or one per sample) in "
                f"{unit}: {exc}"
            ) from exc
    return np.broadcast_to(arr, (n,)).astype(np.float64)


def check_params(params: object, name: str = "params") -> NHMSParameters:
    if params is None:
        return NHMSParameters()
    if not isinstance(params, NHMSParameters):
        raise ValueError(f"{name} must be an NHMSParameters instance or None, got {params!r:.60}")
    return params


def check_noise(noise: object, name: str = "noise") -> SensorNoise | None:
    if noise is not None and not isinstance(noise, SensorNoise):
        raise ValueError(f"{name} must be a SensorNoise or None, got {noise!r:.60}")
    return noise


def check_initial_state(initial_state: object, name: str = "initial_state") -> np.ndarray | None:
    """None, or the 4 finite numbers (y [m], ydot [m/s], pL [bar], z [m]) as float64."""
    if initial_state is None:
        return None
    what = "4 finite numbers (y [m], ydot [m/s], pL [bar], z [m]) or None"
    try:
        x0 = real_array(name, initial_state)
    except ValueError as exc:
        raise ValueError(f"{name} must be {what}: {exc}") from None
    if x0.shape != (4,) or not np.isfinite(x0).all():
        raise ValueError(f"{name} must be {what}, got {initial_state!r:.80}")
    return x0


def rest_state(
    x0: np.ndarray | None, u1: float, u2: float, prm: NHMSParameters, seg_v0: np.ndarray
) -> np.ndarray:
    """``x0`` or, for None, the rest equilibrium of the commands and faults at t = 0."""
    if x0 is not None:
        return x0
    Pe = np.empty(N_PARAMS)
    effective_params(prm.as_array(), seg_v0, 0.0, Pe)
    xv, p = effective_inputs(float(u1), float(u2), seg_v0, 0.0)
    pL = steady_pressure(xv, p, Pe[I_CL], flow_gain(Pe))
    return np.array([Pe[I_A] * pL / (10.0 * Pe[I_K]) if Pe[I_K] > 0 else 0.0, 0.0, pL, 0.0])


def segment_values(
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    t: np.ndarray,
    u1: np.ndarray | float = 0.0,
    u2: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Effective parameters (``PARAMETER_NAMES`` order) and applied inputs (valve [m], supply
    [bar]) at the sample times ``t`` [s], (n, parameters + 2)."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    out = np.empty((t.size, N_PARAMS + 2))
    c1 = np.ascontiguousarray(np.broadcast_to(np.asarray(u1, dtype=np.float64), t.shape))
    c2 = np.ascontiguousarray(np.broadcast_to(np.asarray(u2, dtype=np.float64), t.shape))
    sample_values(np.ascontiguousarray(P, dtype=np.float64), seg_t, seg_v, t, c1, c2, out)
    return out


def check_applied_inputs(
    P: np.ndarray,
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    t: np.ndarray,
    u1: np.ndarray,
    u2: np.ndarray,
) -> None:
    """Faults must leave the applied inputs inside the ranges the commands obey."""
    ident = identity_row()[4 * I_VALVE : SEG_GENERAL]
    if not np.any(seg_v[:, 4 * I_VALVE : SEG_GENERAL] != ident):
        return
    vals = segment_values(P, seg_t, seg_v, t, u1, u2)
    for name, applied, lo, hi, unit in (
        ("valve", vals[:, I_VALVE], -VALVE_LIMIT, VALVE_LIMIT, "m"),
        ("supply", vals[:, I_SUPPLY], 0.0, SUPPLY_LIMIT, "bar"),
    ):
        out = np.flatnonzero(~((applied >= lo) & (applied <= hi)))
        if out.size:
            k = int(out[0])
            raise ValueError(
                f"actuator faults push the applied {name} to {applied[k]:.6g} {unit} at "
                f"t = {t[k]:.6g} s, outside [{lo:g}, {hi:g}] {unit}"
            )


@dataclass(frozen=True)
class Prepared:
    """One run's checked inputs: sample times [s], commands [m, bar], faults, plant, compiled
    fault schedule and initial state."""

    t: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    faults: tuple[Fault, ...]
    params: NHMSParameters
    seg_t: np.ndarray
    seg_v: np.ndarray
    x0: np.ndarray


def prepare_checked(
    t: np.ndarray,
    dt: float,
    u1: np.ndarray,
    u2: np.ndarray,
    faults: tuple[Fault, ...],
    params: NHMSParameters,
    x0: np.ndarray | None,
) -> Prepared:
    """A :class:`Prepared` run from inputs already checked one by one."""
    seg_t, seg_v = compile_schedule(faults, dt, t.size * dt, params)
    check_applied_inputs(params.as_array(), seg_t, seg_v, t, u1, u2)
    return Prepared(
        t, u1, u2, faults, params, seg_t, seg_v, rest_state(x0, u1[0], u2[0], params, seg_v[0])
    )


def make_rng(
    seed: object, where: str = ""
) -> tuple[np.random.Generator, np.random.SeedSequence | None]:
    """The noise Generator of a seed, and the SeedSequence it was made from (None if the
    Generator carries none); ``where`` locates the seed in error messages."""
    if isinstance(seed, np.random.Generator):
        ss = getattr(seed.bit_generator, "seed_seq", None)
        return seed, ss if isinstance(ss, np.random.SeedSequence) else None
    if isinstance(seed, bool | str | bytes):
        raise ValueError(
            f"seed must be None, a non-negative int, a SeedSequence or a Generator, got "
            f"{seed!r:.40}{where}"
        )
    try:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"seed must be None, a non-negative int, a SeedSequence or a Generator, got "
            f"{seed!r:.40}{where}"
        ) from exc
    return np.random.default_rng(ss), ss


def fault_mask(faults: Sequence[Fault], t: np.ndarray) -> np.ndarray:
    """(n_faults, samples) activity of each fault at the sample times ``t`` [s]."""
    mask = np.zeros((len(faults), t.size), dtype=bool)
    for i, f in enumerate(faults):
        mask[i] = f.active(t)
    return mask


def prepare(
    duration: object,
    dt: object,
    valve: InputLike,
    supply: InputLike,
    faults: object,
    params: object,
    initial_state: object,
    *,
    what: str = "simulate",
) -> Prepared:
    """Check one run's arguments (the size first) and prepare it."""
    h, n = check_time(duration, dt)
    check_memory(what, 1, n, SIMULATE_ARRAYS)
    t = np.arange(n) * h
    prm = check_params(params)
    u1 = input_array("valve", valve, t, -VALVE_LIMIT, VALVE_LIMIT, "m")
    u2 = input_array("supply", supply, t, 0.0, SUPPLY_LIMIT, "bar")
    x0 = check_initial_state(initial_state)
    return prepare_checked(t, h, u1, u2, check_faults(faults), prm, x0)
