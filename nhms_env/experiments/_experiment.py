"""The paper's experiment-like case (Figs. 10-11): a PI loop holds the position of a test rig
that is not the model, and the leakage residual of the record goes through Figs. 7-9's
analysis (:func:`~nhms_env.experiments.paper.analyse_residual`, defined in :mod:`._analysis`)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from .._validate import finite_non_negative, number
from ..faults import LeakageFault
from ..model import steady_state
from ..params import NHMSParameters
from ..residuals import leakage_residual
from ..stepper import NHMSStepper
from ._analysis import MODES, CaseResult, analyse_residuals
from .scenarios import PAPER, PaperCase, plant_parameters

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "MODEL_EXACT_RIG",
    "ExperimentRig",
    "ExperimentRun",
    "PIDHold",
    "experiment_case",
    "holding_pressure",
]


@dataclass(frozen=True)
class PIDHold:
    """A discrete PI(D) position controller around the valve, the experiment's "PID".

    ``u = u_ff + Kp e + Ki sum(e) dt + Kd (e - e_prev) / dt`` with ``e = y_ref - y1`` [m], the
    valve command u [m] clipped to [0, 1e-2]. Gains are set from the local plant gain
    ``dy/dt per unit valve`` at the set point so that the loop crosses over at ``bandwidth``.

    Parameters
    ----------
    load_pressure : float
        Set point expressed as the load pressure that holds it at rest, bar.
    bandwidth : float
        Crossover angular frequency, rad/s.
    integral_ratio : float
        ``Ki = Kp * bandwidth / integral_ratio``.
    derivative : float
        ``Kd = Kp * derivative`` (s); 0 gives a PI controller.
    """

    load_pressure: float = 60.0
    bandwidth: float = 10.0
    integral_ratio: float = 4.0
    derivative: float = 0.0

    def gains(self, params: NHMSParameters, supply: float) -> tuple[float, float, float, float]:
        """Feed-forward valve [m] and Kp [m/m], Ki [m/(m s)], Kd [m s/m]."""
        if not 0.0 < self.load_pressure < supply:
            raise ValueError(
                f"load_pressure must lie in (0, supply = {supply}) bar, got {self.load_pressure}"
            )
        kq = params.flow_gain
        root = math.sqrt(supply - self.load_pressure)
        u_ff = params.cL * self.load_pressure / (kq * root)
        # Compliance seen by the oil: mechanical (spring + bristles) plus the oil's own.
        stiff = params.k + params.sigma0
        comp = params.A**2 / (10.0 * stiff) + params.Vt / (4.0 * params.beta)
        dy_dpl = params.A / (10.0 * stiff)
        plant = dy_dpl * kq * root / comp
        kp = self.bandwidth / plant
        return u_ff, kp, kp * self.bandwidth / self.integral_ratio, kp * self.derivative


@dataclass(frozen=True)
class ExperimentRig:
    """How the experiment-like case departs from the model: a test rig, not the model.

    The residual of a real experiment is computed with the nominal parameters while the rig's
    are uncertain (the paper, Sec. IV-A: "the valve parameters Cd, w and rho are uncertain",
    and the base leakage is only known as "0.9 L/min"). Each seed draws one rig: every listed
    plant parameter is multiplied by ``exp(rel_std * z)``, ``z ~ N(0, 1)``, once, and kept for
    the whole record; the controller and the residual use the nominal values.

    Parameters
    ----------
    cd_rel_std, w_rel_std, rho_rel_std : float
        Relative uncertainty (one standard deviation) of the discharge coefficient, the
        orifice width and the oil density (dimensionless).
    cl_rel_std : float
        Relative uncertainty of the base leakage cL (dimensionless).
    position_std : float
        Position-sensor (LVDT) noise seen by the PI loop, m.
    valve_std : float
        White noise of the spool position about the commanded opening, m (the residual uses
        the command, as a rig without a spool sensor would).
    settle : float
        Start-up period discarded before detection starts, s: the PI loop starts from the
        feed-forward guess on the mismatched plant, and the paper's record starts with the
        position already held.
    bandwidth : float
        PI crossover, rad/s (:class:`PIDHold`).
    """

    cd_rel_std: float = 0.05
    w_rel_std: float = 0.02
    rho_rel_std: float = 0.02
    cl_rel_std: float = 0.10
    position_std: float = 1e-5
    valve_std: float = 1e-6
    settle: float = 5.0
    bandwidth: float = 10.0

    def __post_init__(self) -> None:
        for f in (
            "cd_rel_std",
            "w_rel_std",
            "rho_rel_std",
            "cl_rel_std",
            "position_std",
            "valve_std",
            "settle",
        ):
            number(
                f"ExperimentRig.{f}", getattr(self, f), "a finite number >= 0", finite_non_negative
            )
        if not (math.isfinite(self.bandwidth) and self.bandwidth > 0.0):
            raise ValueError(f"ExperimentRig.bandwidth must be > 0 rad/s, got {self.bandwidth!r}")

    def draw(self, nominal: NHMSParameters, rng: np.random.Generator) -> NHMSParameters:
        """One rig: nominal parameters with Cd, w, rho and cL perturbed (drawn in that order)."""
        z = rng.standard_normal(4)
        return nominal.replace(
            Cd=nominal.Cd * math.exp(self.cd_rel_std * z[0]),
            w=nominal.w * math.exp(self.w_rel_std * z[1]),
            rho=nominal.rho * math.exp(self.rho_rel_std * z[2]),
            cL=nominal.cL * math.exp(self.cl_rel_std * z[3]),
        )


#: A rig that is the model: no mismatch, no valve noise, no settling discarded.
MODEL_EXACT_RIG = ExperimentRig(0.0, 0.0, 0.0, 0.0, 1e-5, 0.0, 0.0)


def _deprecated_mapping(instead: str) -> None:
    warnings.warn(
        f"experiment_case results are ExperimentRun objects, not dicts: use {instead}",
        DeprecationWarning,
        stacklevel=3,
    )


@dataclass(frozen=True)
class ExperimentRun:
    """One (rig seed, set point) run of the experiment-like case.

    Attributes
    ----------
    seed : int
        The rig's seed (its mismatch draw and its noise).
    set_point : float
        Holding load pressure, bar.
    params : NHMSParameters
        The drawn rig (the plant; controller and residual use the nominal parameters).
    t : ndarray
        Sample times after the settling period, s (simulation clock).
    y1, y2, u1 : ndarray
        Measured position [m], measured load pressure [bar], commanded valve opening [m].
    residual : ndarray
        Leakage residual, cm^3/s.
    fault_active : ndarray of bool
    analysis : CaseResult
        Figs. 7-9's analysis of the residual with the paper's experiment threshold h1 = 10.

    Notes
    -----
    ``run["seed"]``-style access of the former dict result still works, with a
    DeprecationWarning: use the attributes.
    """

    seed: int
    set_point: float
    params: NHMSParameters
    t: np.ndarray
    y1: np.ndarray
    y2: np.ndarray
    u1: np.ndarray
    residual: np.ndarray
    fault_active: np.ndarray
    analysis: CaseResult

    def __getitem__(self, key: str) -> Any:
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        _deprecated_mapping(f".{key} instead of [{key!r}]")
        return getattr(self, key)

    def __contains__(self, key: object) -> bool:
        _deprecated_mapping(f"hasattr(run, {key!r}) instead of {key!r} in run")
        return key in self.__dataclass_fields__

    def keys(self) -> list[str]:
        """The former dict's keys (deprecated: use the attributes)."""
        _deprecated_mapping("dataclasses.fields(run) instead of run.keys()")
        return list(self.__dataclass_fields__)

    def to_frame(self) -> pd.DataFrame:
        """One row per sample: time [s], y1 [m], y2 [bar], u1 [m], residual [cm^3/s],
        fault_active, Eq. (40) statistic, Eq. (41) g and the alarm."""
        import pandas as pd

        a = self.analysis
        return pd.DataFrame(
            {"time": self.t, "y1": self.y1, "y2": self.y2, "u1": self.u1,
             "residual": self.residual, "fault_active": self.fault_active, "glrt": a.glrt,
             "g": a.g, "alarm": a.alarm}
        )  # fmt: skip

    def summary(self) -> str:
        """Seed, set point, detection delay, reversion and false alarms, as one line."""
        n = self.analysis.numbers
        return (
            f"rig seed {self.seed}, holding {self.set_point:.3f} bar: detection delay "
            f"{n['adaptive_detection_delay']:.3f} s, reversion {n['adaptive_reversion_time']:.3f}"
            f" s, {n['adaptive_false_alarms']} false alarm(s)"
        )


def holding_pressure(x_v: float, case: PaperCase = PAPER) -> float:
    """Load pressure [bar] that a constant opening ``x_v`` [m] holds at rest with the nominal plant.

    The experiment-like case holds the position where the simulated case's valve opening
    puts it, so that both cases share the operating point (docs/MODEL.md#base-leakage: 0.9 L/min of
    base leakage at about 80 bar).
    """
    _, _, pL, _ = steady_state(x_v, case.supply, plant_parameters())
    return float(pL)


def experiment_case(
    set_points: Sequence[float],
    seeds: Sequence[int] | int,
    *,
    rig: ExperimentRig | None = None,
    mode: str = "growing",
    case: PaperCase = PAPER,
    duration: float = 30.0,
    progress: Callable[[int], Any] | None = None,
) -> list[ExperimentRun]:
    """The experiment-like case: position held by a PI loop, Delta cL = +0.2 over 22.5-25.6 s.

    Every (seed, set point) pair is one plant; all are stepped together with one
    :class:`NHMSStepper`. Seed ``s`` draws its rig (:meth:`ExperimentRig.draw`) and then the
    sensor and valve noise from ``numpy.random.default_rng(s)``; the set points of one seed
    share its rig. The first ``rig.settle`` seconds are discarded before the residual is
    analysed (:func:`analyse_residual` with ``h1 = case.exp_h1``); ``t`` keeps the simulation
    clock.

    Parameters
    ----------
    set_points : sequence of float
        Holding load pressures, bar (see :func:`holding_pressure`).
    seeds : int or sequence of int
        One rig and noise realisation per seed.
    rig : ExperimentRig, optional
        Mismatch, noise and settling (default ``ExperimentRig()``).
    mode : {"sliding", "growing"}
        Eq. (40) windowing (docs/MODEL.md#eq40-windowing).
    duration : float
        Simulated time, s (> 25.6 s plus the reversion).

    Returns
    -------
    list of ExperimentRun
        Per (seed, set point), seed-major.
    """
    rg = ExperimentRig() if rig is None else rig
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    seed_list = [int(seeds)] if isinstance(seeds, int | np.integer) else [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("seeds must name at least one seed")
    if not duration > case.exp_fault_end + 1.0:
        raise ValueError(
            f"duration must exceed the fault end + 1 s = {case.exp_fault_end + 1.0} s, "
            f"got {duration}"
        )
    if not rg.settle < case.exp_fault_start - case.window * case.dt:
        raise ValueError(
            f"rig.settle must leave a full window before the fault at {case.exp_fault_start} s, "
            f"got {rg.settle}"
        )
    nominal = plant_parameters()
    n = round(duration / case.dt)
    sps = [float(p) for p in set_points]
    m = len(seed_list) * len(sps)
    fault = LeakageFault(case.exp_fault_start, case.exp_fault_size, end=case.exp_fault_end)
    stepper = NHMSStepper(m, case.dt)
    # The controller is designed on the nominal model, as on a real rig.
    ctl = [PIDHold(p, rg.bandwidth).gains(nominal, case.supply) for p in sps] * len(seed_list)
    u_ff = np.array([c[0] for c in ctl])
    kp = np.array([c[1] for c in ctl])
    ki = np.array([c[2] for c in ctl])
    kd = np.array([c[3] for c in ctl])
    w1 = np.empty((n, m))
    w2 = np.empty((n, m))
    wv = np.empty((n, m))
    plants: list[NHMSParameters] = []
    ns = len(sps)
    for j, s in enumerate(seed_list):
        rng = np.random.default_rng(s)
        prm = rg.draw(nominal, rng)
        cols = slice(j * ns, (j + 1) * ns)
        # Fixed draw order per seed: rig, position noise, pressure noise, valve noise.
        w1[:, cols] = rng.standard_normal((n, ns)) * rg.position_std
        w2[:, cols] = rng.standard_normal((n, ns)) * case.pressure_std
        wv[:, cols] = rng.standard_normal((n, ns)) * rg.valve_std
        for i in range(ns):
            plants.append(prm)
            stepper.configure(
                j * ns + i, params=prm, faults=[fault], valve=float(u_ff[i]), supply=case.supply
            )
    # The set point is a position: where the nominal model holds the requested load pressure.
    y_ref = np.tile(
        [steady_state(float(u_ff[i]), case.supply, nominal)[0] for i in range(ns)], len(seed_list)
    )
    y = np.empty((n, m))
    pl = np.empty((n, m))
    u = np.empty((n, m))
    supply = np.full(m, case.supply)
    # The stepper's kernel is parallel over plants; for a handful of plants the thread hand-off
    # per sample costs 10-60x the step itself, so the loop runs single-threaded.
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        _pi_loop(stepper, n, y, pl, u, w1, wv, y_ref, u_ff, kp, ki, kd, supply, case.dt, progress)
    finally:
        numba.set_num_threads(threads)
    k0 = round(rg.settle / case.dt)
    t = np.arange(n) * case.dt
    active = fault.active(t)
    fig7_end = case.exp_fault_start + (case.fig7_end - case.fault_start) - k0 * case.dt
    y2s = [pl[:, c] + w2[:, c] for c in range(m)]
    rs = [
        leakage_residual(y2s[c][k0:], u[k0:, c], case.supply, nominal, noise_std=case.pressure_std)
        for c in range(m)
    ]
    analysed = analyse_residuals(
        [
            {"x": r.values, "fault_active": active[k0:], "mode": mode, "case": case,
             "h1": case.exp_h1, "fig7_end": fig7_end, "valid": r.valid,
             "validity": r.validity_ratio, "t0": k0 * case.dt}
            for r in rs
        ]
    )  # fmt: skip
    return [
        ExperimentRun(
            seed_list[c // ns],
            sps[c % ns],
            plants[c],
            t[k0:],
            (y[:, c] + w1[:, c])[k0:],
            y2s[c][k0:],
            u[k0:, c],
            rs[c].values,
            active[k0:],
            analysed[c],
        )
        for c in range(m)
    ]


def _pi_loop(
    stepper: NHMSStepper,
    n: int,
    y: np.ndarray,
    pl: np.ndarray,
    u: np.ndarray,
    w1: np.ndarray,
    wv: np.ndarray,
    y_ref: np.ndarray,
    u_ff: np.ndarray,
    kp: np.ndarray,
    ki: np.ndarray,
    kd: np.ndarray,
    supply: np.ndarray,
    dt: float,
    progress: Callable[[int], Any] | None,
) -> None:
    m = y_ref.size
    integ = np.zeros(m)
    e_prev = np.zeros(m)
    state = stepper.state
    for k in range(n):
        y[k] = state[:, 0]
        pl[k] = state[:, 2]
        e = y_ref - (state[:, 0] + w1[k])
        integ += e * dt
        cmd = u_ff + kp * e + ki * integ + kd * (e - e_prev) / dt
        e_prev = e
        u[k] = np.clip(cmd, 0.0, 1e-2)
        # clipped into the valve's range, from a finite state (a diverging one raises) and
        # finite noise: valid contiguous float64 commands, so the per-sample check is skipped
        state = stepper.step(np.clip(u[k] + wv[k], 0.0, 1e-2), supply, check=False)
        if progress is not None and k % 1000 == 999:
            progress(1000)
