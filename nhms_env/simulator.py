"""Simulation of the NHMS with fault schedules and sensor noise.

Sampling convention: samples at ``t_k = k dt`` for ``k = 0 .. n-1`` with ``n = duration / dt``;
the commands ``u1[k]`` (valve, m) and ``u2[k]`` (supply, bar) are held over ``[t_k, t_k + dt)``
(zero-order hold, as a digital controller applies them); ``y1[k]``, ``y2[k]`` measure the state
at ``t_k``. ``u1``, ``u2`` in a :class:`Trajectory` are the commands as applied to the actuators
(before actuator faults); the valve opening and supply pressure the plant actually saw are
``x_v`` and ``p``.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numba
import numpy as np

from . import _integrator as _ig
from ._schedule import (
    SEG_BS,
    SEG_BV,
    SEG_CL,
    SEG_CL_SLOPE,
    SEG_FC,
    SEG_FS,
    SEG_GS,
    SEG_GV,
    SEG_S2,
    check_faults,
    compile_schedule,
)
from .faults import Fault, SensorFault
from .model import steady_pressure
from .params import NHMSParameters

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "BatchTrajectory",
    "SensorNoise",
    "SimulationError",
    "Trajectory",
    "simulate",
    "simulate_batch",
    "simulate_reference",
]

#: Valve openings beyond this are rejected: a servo-valve stroke is ~1e-3 m (MODEL_NOTES).
VALVE_LIMIT = 1e-2
#: Supply pressures beyond this are rejected, bar.
SUPPLY_LIMIT = 1e3
#: Integrator tolerances (relative; absolute per state y [m], ydot [m/s], pL [bar], z [m]).
#: Chosen from the accuracy study in benchmarks/simulator.py against Radau at rtol=1e-9. The
#: velocity's absolute tolerance is balanced against the pressure's: a local velocity error dv
#: moves pL by (4 beta / Vt) A dv h per step, ~5e-6 bar for 3e-7 m/s at h = 0.3 ms, below the
#: pressure's own 1e-5 bar. (1e-7 m/s made the velocity bind and cost 1.3x the steps.)
RTOL = 1e-6
ATOL = np.array([1e-8, 3e-7, 1e-5, 1e-8])

#: The per-sample signals of a Trajectory (states, measurements, inputs, active parameters).
SIGNALS = ("y", "v", "pL", "z", "y1", "y2", "u1", "u2", "x_v", "p", "cL", "Fc", "Fs", "sigma2")

InputLike = float | np.ndarray | Sequence[float] | Callable[[np.ndarray], Any]


class SimulationError(RuntimeError):
    """The integration failed (a diverging or non-finite state); the message names t and x."""


@dataclass(frozen=True)
class SensorNoise:
    """White Gaussian measurement noise.

    Parameters
    ----------
    position_std : float
        Standard deviation of the position noise w1n, m. Default 1e-5 m (10 micrometres),
        a typical LVDT noise floor; the paper does not report it.
    pressure_std : float
        Standard deviation of the load-pressure noise w2n, bar. Default 0.0963 bar (Sec. V).
    """

    position_std: float = 1e-5
    pressure_std: float = 0.0963

    def __post_init__(self) -> None:
        for name in ("position_std", "pressure_std"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.floating):
                raise ValueError(f"SensorNoise.{name} must be a real number, got {v!r}")
            if not math.isfinite(v) or v < 0.0:
                raise ValueError(f"SensorNoise.{name} must be finite and >= 0, got {v}")
            object.__setattr__(self, name, float(v))


@dataclass(frozen=True)
class Trajectory:
    """One simulated run. Arrays have one entry per sample.

    Attributes
    ----------
    t : time, s. y, v, pL, z : true states (m, m/s, bar, m). y1, y2 : measured position (m) and
    load pressure (bar). u1, u2 : commanded valve opening (m) and supply pressure (bar).
    x_v, p : valve opening and supply pressure applied to the plant (after actuator faults).
    cL, Fc, Fs, sigma2 : active leakage (cm^3/s/bar) and friction parameters (N, N, N s/m).
    fault_names : label of each fault in ``faults``; fault_mask : (n_faults, n) activity.
    labels : per-sample label string, faults joined with "+" ("" when fault-free).
    """

    t: np.ndarray
    y: np.ndarray
    v: np.ndarray
    pL: np.ndarray
    z: np.ndarray
    y1: np.ndarray
    y2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    x_v: np.ndarray
    p: np.ndarray
    cL: np.ndarray
    Fc: np.ndarray
    Fs: np.ndarray
    sigma2: np.ndarray
    faults: tuple[Fault, ...]
    fault_mask: np.ndarray
    params: NHMSParameters
    dt: float
    fault_names: tuple[str, ...] = field(default=())

    @property
    def fault_active(self) -> np.ndarray:
        """True where any fault is active."""
        if self.fault_mask.shape[0] == 0:
            return np.zeros(self.t.size, dtype=bool)
        return np.asarray(self.fault_mask.any(axis=0))

    @property
    def labels(self) -> np.ndarray:
        """Per-sample fault label ("" when fault-free, "a+b" for overlapping faults)."""
        out = np.full(self.t.size, "", dtype=object)
        for name, mask in zip(self.fault_names, self.fault_mask, strict=True):
            sel = mask & (out != "")
            out[sel] = out[sel] + "+" + name
            out[mask & (out == "")] = name
        return out.astype(str)

    def to_frame(self) -> pd.DataFrame:
        """All per-sample arrays as a pandas DataFrame indexed by time (s)."""
        import pandas as pd

        cols = SIGNALS
        df = pd.DataFrame({c: getattr(self, c) for c in cols}, index=pd.Index(self.t, name="t"))
        df["fault_active"] = self.fault_active
        df["label"] = self.labels
        return df

    def plot(self) -> Figure:
        """Measurements, inputs and leakage coefficient against time."""
        from matplotlib.figure import Figure

        fig = Figure(figsize=(9, 7), layout="constrained")
        axs = fig.subplots(4, 1, sharex=True)
        axs[0].plot(self.t, self.y1, lw=0.5, label="y1 (measured)")
        axs[0].plot(self.t, self.y, lw=1.0, label="y")
        axs[0].set_ylabel("position [m]")
        axs[1].plot(self.t, self.y2, lw=0.5, label="y2 (measured)")
        axs[1].plot(self.t, self.pL, lw=1.0, label="pL")
        axs[1].set_ylabel("load pressure [bar]")
        axs[2].plot(self.t, self.u1 * 1e3, lw=0.8)
        axs[2].set_ylabel("valve [mm]")
        axs[3].plot(self.t, self.cL, lw=1.0)
        axs[3].set_ylabel("c_L [cm³/s/bar]")
        axs[3].set_xlabel("time [s]")
        for ax in axs[:2]:
            ax.legend(loc="best", fontsize=8)
        if self.fault_active.any():
            for ax in axs:
                ax.fill_between(
                    self.t,
                    0,
                    1,
                    where=self.fault_active,
                    color="red",
                    alpha=0.1,
                    transform=ax.get_xaxis_transform(),
                    lw=0,
                )
        return fig


@dataclass(frozen=True)
class BatchTrajectory:
    """Many independent runs; every array is shaped (runs, samples). ``run(i)`` gives one.

    A command shared by all runs (``valve`` or ``supply`` given once) is stored as one row
    broadcast over the runs: ``u1``/``u2`` are then read-only views, not R copies.
    """

    t: np.ndarray
    y: np.ndarray
    v: np.ndarray
    pL: np.ndarray
    z: np.ndarray
    y1: np.ndarray
    y2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    faults: tuple[tuple[Fault, ...], ...]
    params: tuple[NHMSParameters, ...]
    dt: float
    _preps: tuple[_Prepared, ...] = field(default=(), repr=False, compare=False)

    @property
    def n_runs(self) -> int:
        return int(self.y.shape[0])

    # The applied inputs, active parameters and fault activity follow from the fault schedule;
    # they are computed on first access so a large Monte Carlo batch only pays for what it reads.
    @functools.cached_property
    def _derived_arrays(self) -> dict[str, np.ndarray]:
        # one pass over each distinct schedule for all six (runs may share a preparation)
        distinct = {id(p): _derived(p) for p in self._preps}
        per_run = [distinct[id(p)] for p in self._preps]
        return {k: _stack_rows([d[k] for d in per_run], shared=False) for k in per_run[0]}

    def _derived_array(self, name: str) -> np.ndarray:
        return self._derived_arrays[name]

    @functools.cached_property
    def x_v(self) -> np.ndarray:
        """Valve opening applied to the plant (after actuator faults), m."""
        return self._derived_array("x_v")

    @functools.cached_property
    def p(self) -> np.ndarray:
        """Supply pressure applied to the plant (after actuator faults), bar."""
        return self._derived_array("p")

    @functools.cached_property
    def cL(self) -> np.ndarray:
        """Active leakage coefficient, cm^3/s/bar."""
        return self._derived_array("cL")

    @functools.cached_property
    def Fc(self) -> np.ndarray:
        """Active Coulomb friction, N."""
        return self._derived_array("Fc")

    @functools.cached_property
    def Fs(self) -> np.ndarray:
        """Active stiction, N."""
        return self._derived_array("Fs")

    @functools.cached_property
    def sigma2(self) -> np.ndarray:
        """Active viscous friction, N s/m."""
        return self._derived_array("sigma2")

    @functools.cached_property
    def fault_active(self) -> np.ndarray:
        """True where any fault of the run is active, (runs, samples)."""
        out = np.zeros(self.y.shape, dtype=bool)
        for i, fl in enumerate(self.faults):
            out[i] = _fault_mask(fl, self.t).any(axis=0)
        return out

    def run(self, i: int) -> Trajectory:
        """Run ``i`` as a :class:`Trajectory`."""
        faults = self.faults[i]
        mask = _fault_mask(faults, self.t)
        return Trajectory(
            t=self.t,
            **{n: getattr(self, n)[i] for n in SIGNALS},
            faults=faults,
            fault_mask=mask,
            params=self.params[i],
            dt=self.dt,
            fault_names=tuple(f.label for f in faults),
        )


# ----------------------------------------------------------------------------- input handling


def _fault_mask(faults: Sequence[Fault], t: np.ndarray) -> np.ndarray:
    mask = np.zeros((len(faults), t.size), dtype=bool)
    for i, f in enumerate(faults):
        mask[i] = f.active(t)
    return mask


def _check_time(duration: object, dt: object) -> tuple[float, int]:
    for name, v in (("duration", duration), ("dt", dt)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
            raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
        if not math.isfinite(float(v)) or float(v) <= 0.0:
            raise ValueError(f"{name} must be a positive finite number of seconds, got {v}")
    d, h = float(duration), float(dt)  # type: ignore[arg-type]
    n = round(d / h)
    if n < 2 or abs(n * h - d) > 1e-9 * d:
        raise ValueError(f"duration ({d} s) must be a whole number (>= 2) of samples of dt ({h} s)")
    return h, n


def _input_array(
    name: str, value: InputLike, t: np.ndarray, lo: float, hi: float, unit: str
) -> np.ndarray:
    n = t.size
    if callable(value):
        try:
            arr = np.asarray(value(t), dtype=np.float64)
            if arr.shape not in ((), (n,)):
                raise ValueError
        except (TypeError, ValueError):
            try:
                arr = np.array([float(value(tk)) for tk in t.tolist()])
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"{name} callable must return a number per time (or one per sample) in "
                    f"{unit}: {exc}"
                ) from exc
        arr = np.broadcast_to(arr, (n,)).astype(np.float64)
    else:
        if isinstance(value, str | bytes) or np.asarray(value).dtype.kind in "USO":
            raise ValueError(f"{name} must be numeric (not text), got {value!r:.40}")
        arr = np.array(value, dtype=np.float64)  # a copy: results never alias the caller's array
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


def _check_params(params: object) -> NHMSParameters:
    if params is None:
        return NHMSParameters()
    if not isinstance(params, NHMSParameters):
        raise ValueError(f"params must be an NHMSParameters instance or None, got {params!r}")
    return params


def _initial_state(
    initial_state: object, u1: float, u2: float, prm: NHMSParameters, seg_v0: np.ndarray
) -> np.ndarray:
    if initial_state is None:
        xv = seg_v0[SEG_GV] * u1 + seg_v0[SEG_BV]
        p = seg_v0[SEG_GS] * u2 + seg_v0[SEG_BS]
        cl = prm.cL + seg_v0[SEG_CL]
        pL = steady_pressure(xv, p, cl, prm.flow_gain)
        return np.array([prm.A * pL / (10.0 * prm.k) if prm.k > 0 else 0.0, 0.0, pL, 0.0])
    x0 = np.asarray(initial_state, dtype=np.float64)
    if x0.shape != (4,) or not np.isfinite(x0).all():
        raise ValueError(
            "initial_state must be 4 finite numbers (y [m], ydot [m/s], pL [bar], z [m]), "
            f"got {initial_state!r}"
        )
    return x0


@dataclass(frozen=True)
class _Prepared:
    t: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    faults: tuple[Fault, ...]
    params: NHMSParameters
    seg_t: np.ndarray
    seg_v: np.ndarray
    x0: np.ndarray


def _prepare(
    duration: float,
    dt: float,
    valve: InputLike,
    supply: InputLike,
    faults: object,
    params: object,
    initial_state: object,
) -> _Prepared:
    h, n = _check_time(duration, dt)
    t = np.arange(n) * h
    prm = _check_params(params)
    u1 = _input_array("valve", valve, t, -VALVE_LIMIT, VALVE_LIMIT, "m")
    u2 = _input_array("supply", supply, t, 0.0, SUPPLY_LIMIT, "bar")
    fl = check_faults(faults)
    seg_t, seg_v = compile_schedule(fl, h, n * h, prm.cL)
    _check_applied_inputs(seg_t, seg_v, t, u1, u2)
    x0 = _initial_state(initial_state, u1[0], u2[0], prm, seg_v[0])
    return _Prepared(t, u1, u2, fl, prm, seg_t, seg_v, x0)


def _check_applied_inputs(
    seg_t: np.ndarray,
    seg_v: np.ndarray,
    t: np.ndarray,
    u1: np.ndarray,
    u2: np.ndarray,
) -> None:
    """Actuator faults must leave the applied inputs inside the ranges the commands obey."""
    if np.any(seg_v[:, [SEG_GV, SEG_BV, SEG_GS, SEG_BS]] != [1.0, 0.0, 1.0, 0.0]):
        rows = _segment_values(seg_t, seg_v, t)
        for name, applied, lo, hi, unit in (
            ("valve", rows[:, SEG_GV] * u1 + rows[:, SEG_BV], -VALVE_LIMIT, VALVE_LIMIT, "m"),
            ("supply", rows[:, SEG_GS] * u2 + rows[:, SEG_BS], 0.0, SUPPLY_LIMIT, "bar"),
        ):
            out = np.flatnonzero((applied < lo) | (applied > hi))
            if out.size:
                k = int(out[0])
                raise ValueError(
                    f"actuator faults push the applied {name} to {applied[k]:.6g} {unit} at "
                    f"t = {t[k]:.6g} s, outside [{lo:g}, {hi:g}] {unit}"
                )


def _segment_values(seg_t: np.ndarray, seg_v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Per-sample segment rows (n, cols), with the leakage ramp evaluated at each sample."""
    idx = np.searchsorted(seg_t, t, side="right") - 1
    rows = seg_v[idx]  # fancy indexing copies
    rows[:, SEG_CL] += rows[:, SEG_CL_SLOPE] * (t - seg_t[idx])
    return rows


def _rng(seed: object) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    try:
        return np.random.default_rng(seed)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"seed must be None, a non-negative int, a SeedSequence or a Generator, got {seed!r}"
        ) from exc


def _check_noise(noise: object) -> None:
    if noise is not None and not isinstance(noise, SensorNoise):
        raise ValueError(f"noise must be a SensorNoise or None, got {noise!r}")


def _measure(
    prep: _Prepared,
    y: np.ndarray,
    pL: np.ndarray,
    noise: SensorNoise | None,
    rng: np.random.Generator,
    y1: np.ndarray,
    y2: np.ndarray,
) -> None:
    """Write the measurements into ``y1``, ``y2`` (in place, so a batch fills its rows).

    White noise (position drawn first, then pressure) scaled by sensor faults, plus the states
    and the sensor-fault offsets.
    """
    for out, std in (
        (y1, None if noise is None else noise.position_std),
        (y2, None if noise is None else noise.pressure_std),
    ):
        if std is None:
            out[:] = 0.0
        else:
            rng.standard_normal(out=out)
            out *= std
    sensor = [
        (f, f.active(prep.t), y1 if f.sensor == "position" else y2)
        for f in prep.faults
        if isinstance(f, SensorFault)
    ]
    for f, on, row in sensor:
        row *= np.where(on, f.noise_scale, 1.0)
    y1 += y
    y2 += pL
    for f, on, row in sensor:
        row += np.where(on, f.bias + f.drift * (prep.t - f.start), 0.0)


def _raise_failure(code: int, t_fail: float, x: np.ndarray, run: int | None = None) -> None:
    where = "" if run is None else f" in run {run}"
    what = "a non-finite or diverging state" if code == _ig.NOT_FINITE else "step size underflow"
    raise SimulationError(
        f"integration failed{where} at t = {t_fail:.9g} s ({what}); state y = {x[0]:.6g} m, "
        f"ydot = {x[1]:.6g} m/s, pL = {x[2]:.6g} bar, z = {x[3]:.6g} m"
    )


def _run_kernel(
    preps: Sequence[_Prepared],
    dt: float,
    u1: np.ndarray | None = None,
    u2: np.ndarray | None = None,
) -> np.ndarray:
    """States (4, runs, samples); ``u1``/``u2`` may pass the already stacked commands."""
    R = len(preps)
    n = preps[0].t.size
    S = max(p.seg_t.size for p in preps)
    seg_t = np.full((R, S), np.inf)
    seg_v = np.zeros((R, S, preps[0].seg_v.shape[1]))
    nseg = np.zeros(R, dtype=np.int64)
    for i, p in enumerate(preps):
        m = p.seg_t.size
        seg_t[i, :m] = p.seg_t
        seg_v[i, :m] = p.seg_v
        nseg[i] = m
    if u1 is None or u2 is None:
        u1 = np.stack([p.u1 for p in preps])
        u2 = np.stack([p.u2 for p in preps])
    P = np.stack([p.params.as_array() for p in preps])
    x0 = np.stack([p.x0 for p in preps])
    out = _ig.empty_states(R, n)
    status = np.zeros(R, dtype=np.int64)
    fail_t = np.zeros(R)
    _ig.simulate_kernel(x0, u1, u2, P, seg_t, seg_v, nseg, dt, dt, RTOL, ATOL, out, status, fail_t)
    bad = np.flatnonzero(status)
    if bad.size:
        r = int(bad[0])
        k = min(int(fail_t[r] / dt) + 1, n - 1)
        _raise_failure(int(status[r]), float(fail_t[r]), out[:, r, k], r if R > 1 else None)
    return out


def _stack_rows(rows: list[np.ndarray], shared: bool) -> np.ndarray:
    """(runs, samples) array of per-run rows; a shared row is broadcast (read-only view)."""
    if shared:
        return np.broadcast_to(rows[0], (len(rows), rows[0].size))
    return np.stack(rows, out=_ig.empty_rows(len(rows), rows[0].size))


def _derived(prep: _Prepared) -> dict[str, np.ndarray]:
    rows = _segment_values(prep.seg_t, prep.seg_v, prep.t)
    prm = prep.params
    return {
        "x_v": rows[:, SEG_GV] * prep.u1 + rows[:, SEG_BV],
        "p": rows[:, SEG_GS] * prep.u2 + rows[:, SEG_BS],
        "cL": prm.cL + rows[:, SEG_CL],
        "Fc": prm.Fc * rows[:, SEG_FC],
        "Fs": prm.Fs * rows[:, SEG_FS],
        "sigma2": prm.sigma2 * rows[:, SEG_S2],
    }


def _trajectory(
    prep: _Prepared,
    states: np.ndarray,
    noise: SensorNoise | None,
    rng: np.random.Generator,
    dt: float,
) -> Trajectory:
    y, v, pL, z = states
    y1 = np.empty_like(y)
    y2 = np.empty_like(pL)
    _measure(prep, y, pL, noise, rng, y1, y2)
    mask = _fault_mask(prep.faults, prep.t)
    return Trajectory(
        t=prep.t,
        y=y,
        v=v,
        pL=pL,
        z=z,
        y1=y1,
        y2=y2,
        u1=prep.u1,
        u2=prep.u2,
        **_derived(prep),
        faults=prep.faults,
        fault_mask=mask,
        params=prep.params,
        dt=dt,
        fault_names=tuple(f.label for f in prep.faults),
    )


# ----------------------------------------------------------------------------- public API


def simulate(
    duration: float,
    *,
    dt: float = 1e-3,
    valve: InputLike,
    supply: InputLike = 80.0,
    faults: Sequence[Fault] = (),
    params: NHMSParameters | None = None,
    noise: SensorNoise | None = SensorNoise(),
    seed: int | np.random.Generator | np.random.SeedSequence | None = None,
    initial_state: Sequence[float] | np.ndarray | None = None,
) -> Trajectory:
    """Simulate the NHMS, Eqs. (1)-(14), with faults and measurement noise.

    Parameters
    ----------
    duration : float
        Length of the run, s; a whole number (>= 2) of samples.
    dt : float
        Sample interval, s (default 1 ms, the test rig's 1 kHz).
    valve : float, array or callable
        Valve opening command u1, m: a constant, one value per sample, or a function of time
        (called with the array of sample times, or per sample if it only takes scalars).
        Must lie in [-1e-2, 1e-2] m.
    supply : float, array or callable
        Supply pressure command u2, bar, in [0, 1000].
    faults : sequence of Fault
        :class:`LeakageFault`, :class:`FrictionFault`, :class:`SensorFault`,
        :class:`ActuatorFault`; overlapping faults compose.
    params : NHMSParameters, optional
        Plant parameters (default Table I; note ``cL = 0``, see
        :meth:`NHMSParameters.with_base_leakage`).
    noise : SensorNoise or None
        Measurement noise; None gives noise-free measurements.
    seed : int, SeedSequence or Generator, optional
        Seeds the noise; the same seed gives bit-identical results.
    initial_state : (y, ydot, pL, z), optional
        Default: the rest equilibrium of the inputs (and active faults) at t = 0, z = 0.

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError
        On bad input (nothing is simulated).
    SimulationError
        If the state diverges or becomes non-finite; names the time and the state.
    """
    h, _ = _check_time(duration, dt)
    prep = _prepare(duration, dt, valve, supply, faults, params, initial_state)
    rng = _rng(seed)
    _check_noise(noise)
    out = _run_kernel([prep], h)
    return _trajectory(prep, out[:, 0, :], noise, rng, h)


def simulate_batch(
    duration: float,
    *,
    dt: float = 1e-3,
    valve: InputLike | Sequence[InputLike],
    supply: InputLike | Sequence[InputLike] = 80.0,
    faults: Sequence[Fault] | Sequence[Sequence[Fault]] = (),
    params: NHMSParameters | Sequence[NHMSParameters] | None = None,
    noise: SensorNoise | None = SensorNoise(),
    seeds: Sequence[int | np.random.SeedSequence] | np.ndarray | np.random.Generator | None = None,
    n_runs: int | None = None,
    initial_state: Sequence[float] | np.ndarray | None = None,
) -> BatchTrajectory:
    """Simulate many independent runs at once (compiled, parallel over runs).

    Every argument may be given once for all runs or as a per-run list: ``valve`` and
    ``supply`` as a list of per-run inputs or a (runs, samples) array, ``faults`` as a list of
    fault lists, ``params`` as a list of :class:`NHMSParameters`, ``initial_state`` as a
    (runs, 4) array, ``seeds`` as one seed per run (or one Generator, whose ``spawn(runs)``
    children seed the runs). Run ``i`` equals ``simulate(..., seed=seeds[i])`` with that run's
    arguments, bit for bit. A flat list of ``n_samples`` numbers is one input per sample shared
    by all runs; give per-run inputs as a (runs, samples) array or a list of per-run inputs.

    Parameters
    ----------
    n_runs : int, optional
        Number of runs when no argument is per-run (then ``seeds`` must have that length or be
        None, which draws fresh entropy).

    Returns
    -------
    BatchTrajectory
        Arrays shaped (runs, samples).
    """
    h, n = _check_time(duration, dt)

    def per_run(name: str, value: Any, is_single: Callable[[Any], bool]) -> list[Any] | None:
        if is_single(value):
            return None
        vals = list(value)
        return vals

    def single_input(v: Any) -> bool:
        if callable(v):
            return True
        # A list mixing constants, arrays and callables is per-run (np.ndim cannot take it).
        if isinstance(v, list | tuple) and any(callable(e) or np.ndim(e) > 0 for e in v):
            return False
        if np.ndim(v) == 0:
            return True
        arr = np.asarray(v, dtype=object)
        return arr.ndim == 1 and arr.size == n and not any(callable(e) or np.ndim(e) for e in arr)

    def single_faults(v: Any) -> bool:
        v = list(v) if v is not None and not isinstance(v, Fault) else v
        return v is None or isinstance(v, Fault) or all(isinstance(f, Fault) for f in v)

    lists = {
        "valve": per_run("valve", valve, single_input),
        "supply": per_run("supply", supply, single_input),
        "faults": per_run("faults", faults, single_faults),
        "params": per_run("params", params, lambda v: v is None or isinstance(v, NHMSParameters)),
        # (runs, 4) initial states are per run; one 4-vector (or None) serves every run.
        "initial_state": per_run(
            "initial_state", initial_state, lambda v: v is None or np.ndim(v) == 1
        ),
    }
    spawn_from: np.random.Generator | None = None
    if isinstance(seeds, np.random.Generator):
        spawn_from, seed_list = seeds, None
    else:
        seed_list = None if seeds is None else list(np.atleast_1d(np.asarray(seeds, dtype=object)))
    sizes = {k: len(v) for k, v in lists.items() if v is not None}
    if seed_list is not None:
        sizes["seeds"] = len(seed_list)
    if n_runs is not None:
        if isinstance(n_runs, bool) or not isinstance(n_runs, int | np.integer) or n_runs < 1:
            raise ValueError(f"n_runs must be a positive integer, got {n_runs!r}")
        sizes["n_runs"] = int(n_runs)
    if not sizes:
        raise ValueError("simulate_batch needs n_runs, seeds or a per-run argument list")
    if len(set(sizes.values())) != 1:
        raise ValueError(f"per-run arguments disagree on the number of runs: {sizes}")
    R = next(iter(sizes.values()))
    if R < 1:
        raise ValueError("simulate_batch needs at least one run")
    if spawn_from is not None:
        seed_list = list(spawn_from.spawn(R))  # independent child generators, one per run
    elif seed_list is None:
        seed_list = list(np.random.SeedSequence().spawn(R))

    # A shared input is converted once (a callable is called once), so every run's preparation
    # holds the same command row.
    t = np.arange(n) * h
    if lists["valve"] is None:
        valve = _input_array("valve", cast(InputLike, valve), t, -VALVE_LIMIT, VALVE_LIMIT, "m")
    if lists["supply"] is None:
        supply = _input_array("supply", cast(InputLike, supply), t, 0.0, SUPPLY_LIMIT, "bar")
    # Runs that share every argument share one preparation (inputs, schedule, x0).
    prepared: dict[tuple[int, ...], _Prepared] = {}
    preps = []
    for i in range(R):
        picked: dict[str, Any] = {
            key: default if (vals := lists[key]) is None else vals[i]
            for key, default in (
                ("valve", valve),
                ("supply", supply),
                ("faults", faults),
                ("params", params),
                ("initial_state", initial_state),
            )
        }
        key = tuple(id(v) for v in picked.values())
        if key not in prepared:
            prepared[key] = _prepare(duration, dt, **picked)
        preps.append(prepared[key])
    # A shared command is one read-only row broadcast over the runs, not R copies.
    u1 = _stack_rows([p.u1 for p in preps], shared=lists["valve"] is None)
    u2 = _stack_rows([p.u2 for p in preps], shared=lists["supply"] is None)
    rngs = [_rng(sd) for sd in seed_list]  # bad seeds or noise fail before the integration
    _check_noise(noise)
    out = _run_kernel(preps, h, u1, u2)
    y1 = _ig.empty_rows(R, n)
    y2 = _ig.empty_rows(R, n)

    def measure(runs: list[int]) -> None:
        for i in runs:
            _measure(preps[i], out[0, i], out[2, i], noise, rngs[i], y1[i], y2[i])

    # numpy's generators release the GIL while filling, so threads share the noise work. Runs
    # drawing from one Generator form one task, in run order, so its draws stay deterministic;
    # the thread count follows numba's (a Monte Carlo worker pinned to one core stays on one).
    tasks: dict[int, list[int]] = {}
    for i, g in enumerate(rngs):
        tasks.setdefault(id(g), []).append(i)
    workers = min(len(tasks), numba.get_num_threads())
    if workers <= 1:
        measure(list(range(R)))
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(measure, tasks.values()))
    return BatchTrajectory(
        t=preps[0].t,
        y=out[0],
        v=out[1],
        pL=out[2],
        z=out[3],
        y1=y1,
        y2=y2,
        u1=u1,
        u2=u2,
        faults=tuple(p.faults for p in preps),
        params=tuple(p.params for p in preps),
        dt=h,
        _preps=tuple(preps),
    )


def simulate_reference(
    duration: float,
    *,
    dt: float = 1e-3,
    valve: InputLike,
    supply: InputLike = 80.0,
    faults: Sequence[Fault] = (),
    params: NHMSParameters | None = None,
    initial_state: Sequence[float] | np.ndarray | None = None,
    method: str = "Radau",
    rtol: float = 1e-9,
    atol: float | np.ndarray | None = None,
) -> np.ndarray:
    """Noise-free reference states from :func:`scipy.integrate.solve_ivp`, (4, n).

    Integrates piecewise between every sample instant (inputs are held per sample) and every
    fault event, with the same model and fault schedule as :func:`simulate`. Slow; for
    accuracy checks.
    """
    from scipy.integrate import solve_ivp

    from .model import rhs_kernel

    h, n = _check_time(duration, dt)
    prep = _prepare(duration, dt, valve, supply, faults, params, initial_state)
    P = prep.params.as_array()
    at = np.array([1e-12, 1e-11, 1e-9, 1e-12]) if atol is None else atol
    out = np.empty((4, n))
    x = prep.x0.copy()
    out[:, 0] = x
    seg_t, seg_v = prep.seg_t, prep.seg_v
    buf = np.empty(4)
    t = prep.t
    # Pieces with constant inputs and one fault segment: input changes and events cut them.
    change = np.flatnonzero((np.diff(prep.u1) != 0) | (np.diff(prep.u2) != 0)) + 1
    cuts = np.unique(
        np.concatenate([[0.0], t[change], seg_t[(seg_t > 0) & (seg_t < t[-1])], [t[-1]]])
    )
    for a, b in itertools.pairwise(cuts):
        k = round(a / h) if abs(a / h - round(a / h)) < 1e-9 else int(a // h)
        j = int(np.searchsorted(seg_t, a, side="right") - 1)
        sv = seg_v[j]
        xv = sv[SEG_GV] * prep.u1[k] + sv[SEG_BV]
        p = sv[SEG_GS] * prep.u2[k] + sv[SEG_BS]
        fc, fs = prep.params.Fc * sv[SEG_FC], prep.params.Fs * sv[SEG_FS]
        s2 = prep.params.sigma2 * sv[SEG_S2]
        cl_a, slope, ts = prep.params.cL + sv[SEG_CL], sv[SEG_CL_SLOPE], seg_t[j]

        def f(
            tt: float,
            xx: np.ndarray,
            xv: float = xv,
            p: float = p,
            fc: float = fc,
            fs: float = fs,
            s2: float = s2,
            cl_a: float = cl_a,
            slope: float = slope,
            ts: float = ts,
        ) -> np.ndarray:
            rhs_kernel(xx, xv, p, P, cl_a + slope * (tt - ts), fc, fs, s2, buf)
            return buf.copy()

        sel = np.flatnonzero((t > a) & (t <= b))
        sol = solve_ivp(f, (a, b), x, method=method, rtol=rtol, atol=at, t_eval=t[sel])
        if not sol.success:
            raise SimulationError(f"reference {method} failed at t = {a:.9g} s: {sol.message}")
        out[:, sel] = sol.y
        x = (
            sol.y[:, -1]
            if sel.size and t[sel[-1]] == b
            else _end_state(sol, f, a, b, x, method, rtol, at)
        )
    return out


def _end_state(
    sol: Any,
    f: Callable[..., np.ndarray],
    a: float,
    b: float,
    x: np.ndarray,
    method: str,
    rtol: float,
    atol: Any,
) -> np.ndarray:
    """State at ``b`` when ``b`` is not a sample instant (a fault event between samples)."""
    from scipy.integrate import solve_ivp

    s = solve_ivp(f, (a, b), x, method=method, rtol=rtol, atol=atol)
    return np.asarray(s.y[:, -1])
