"""The paper's simulated and experiment-like cases as functions of an operating point.

Everything here returns numbers computed from runs; :mod:`.reproduce` assembles them into the
figures, ``REPORT.md`` and ``results.json``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from detectors import AdaptiveGLRT, detection_metrics, glrt_scan

from ..faults import LeakageFault
from ..model import steady_state
from ..params import NHMSParameters
from ..residuals import leakage_residual
from ..simulator import SensorNoise, simulate_batch
from ..stepper import NHMSStepper
from .scenarios import PAPER, PAPER_VALUES, PaperCase, plant_parameters

__all__ = [
    "MODES",
    "CaseResult",
    "PIDHold",
    "analyse_residual",
    "experiment_case",
    "score",
    "simulated_case",
    "validity_ratio",
]

MODES = ("sliding", "growing")

#: Keys of the simulated case that the operating-point search compares with the paper.
SEARCH_KEYS = (
    "glrt_max",
    "fixed_threshold_delay",
    "adaptive_detection_delay",
    "adaptive_reversion_time",
)


@dataclass(frozen=True)
class CaseResult:
    """One analysed run: the numbers and the arrays behind the figures.

    Attributes
    ----------
    numbers : dict
        ``glrt_max``, ``glrt_argmax_time`` [s], ``fixed_threshold_delay`` [s],
        ``fixed_threshold_reversion`` [s], ``fixed_false_alarms``, ``adaptive_detection_delay``
        [s], ``adaptive_reversion_time`` [s], ``adaptive_false_alarms``, ``valid_fraction``,
        ``median_validity_ratio``.
    t : ndarray
        Sample times, s.
    residual : ndarray
        Leakage residual, cm^3/s.
    fig7_times, fig7_stat : ndarray
        Candidate jump times [s] and Eq. (36) statistic for the data ending at ``fig7_end``.
    glrt : ndarray
        Eq. (40) against end time (Fig. 8).
    g, alarm : ndarray
        Eq. (41) statistic and the hysteresis alarm (Fig. 9).
    fault_active : ndarray of bool
    """

    numbers: dict[str, float]
    t: np.ndarray
    residual: np.ndarray
    fig7_times: np.ndarray
    fig7_stat: np.ndarray
    glrt: np.ndarray
    g: np.ndarray
    alarm: np.ndarray
    fault_active: np.ndarray


def validity_ratio(
    x_v: float, params: NHMSParameters | None = None, case: PaperCase = PAPER
) -> float:
    """MODEL_NOTES 7 at rest: ``sigma / (p - pL)`` at the fault-free equilibrium (dimensionless)."""
    prm = plant_parameters() if params is None else params
    _, _, pL, _ = steady_state(x_v, case.supply, prm)
    dp = case.supply - pL
    return math.inf if dp <= 0 else case.pressure_std / dp


def analyse_residual(
    x: np.ndarray,
    fault_active: np.ndarray,
    *,
    mode: str = "sliding",
    case: PaperCase = PAPER,
    h1: float | None = None,
    fig7_end: float | None = None,
    valid: np.ndarray | None = None,
    validity: np.ndarray | None = None,
) -> CaseResult:
    """Figs. 7-9 on one residual record sampled at ``case.dt`` from t = 0.

    Parameters
    ----------
    x : ndarray
        Residual, cm^3/s.
    fault_active : ndarray of bool
        Ground truth per sample.
    mode : {"sliding", "growing"}
        Windowing reading of Eq. (40) (MODEL_NOTES 11): the last ``case.window`` samples, or
        all data since t = 0 with candidates in the last ``case.window`` samples.
    h1 : float, optional
        Rising alarm threshold on g (default ``case.h1``; h2 = h1 / 2).
    fig7_end : float, optional
        End time of the Fig. 7 record, s (default ``case.fig7_end``).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    dt = case.dt
    w = case.window
    t = np.arange(x.size) * dt
    end = case.fig7_end if fig7_end is None else fig7_end
    k_end = round(end / dt)
    if mode == "sliding":
        seg = x[k_end - w + 1 : k_end + 1]
        scan = glrt_scan(seg, 2, w - 2)
        times = (k_end - w + 1 + scan.candidates) * dt
    else:
        seg = x[: k_end + 1]
        scan = glrt_scan(seg, k_end - w + 3, k_end - 1)
        times = scan.candidates * dt
    hh1 = case.h1 if h1 is None else h1
    det = AdaptiveGLRT(
        case.delta, case.h, case.gamma0, hh1, hh1 / 2.0, window=w, n0_min=2, mode=mode
    )
    res, glrt = det.run_with_glrt(x)
    fixed = detection_metrics(glrt > case.fixed_threshold, fault_active, dt=dt)
    adapt = detection_metrics(res.alarm, fault_active, dt=dt)
    f, a = fixed.faults.iloc[0], adapt.faults.iloc[0]
    numbers = {
        "glrt_max": scan.max,
        "glrt_argmax_time": float(times[int(np.argmax(scan.statistic))]),
        "fixed_threshold_delay": float(f["detection_delay"]),
        "fixed_threshold_reversion": float(f["reversion_time"]),
        "fixed_false_alarms": int(fixed.false_alarms),
        "adaptive_detection_delay": float(a["detection_delay"]),
        "adaptive_reversion_time": float(a["reversion_time"]),
        "adaptive_false_alarms": int(adapt.false_alarms),
    }
    if valid is not None:
        numbers["valid_fraction"] = float(np.mean(valid))
    if validity is not None:
        numbers["median_validity_ratio"] = float(np.median(validity))
    return CaseResult(
        numbers, t, x, times, scan.statistic, glrt, res.statistic, res.alarm, fault_active
    )


def simulated_case(
    x_v: float,
    seeds: Sequence[int],
    modes: Sequence[str] = MODES,
    *,
    case: PaperCase = PAPER,
    params: NHMSParameters | None = None,
) -> dict[tuple[str, int], CaseResult]:
    """The Sec. VI simulation at constant valve opening ``x_v`` [m], one result per (mode, seed)."""
    prm = plant_parameters() if params is None else params
    batch = simulate_batch(
        case.duration,
        dt=case.dt,
        valve=x_v,
        supply=case.supply,
        faults=[case.fault],
        params=prm,
        noise=case.noise,
        seeds=list(seeds),
    )
    out: dict[tuple[str, int], CaseResult] = {}
    for i, s in enumerate(seeds):
        r = leakage_residual(
            batch.y2[i], batch.u1[i], batch.u2[i], prm, noise_std=case.pressure_std
        )
        for m in modes:
            out[(m, int(s))] = analyse_residual(
                r.values,
                batch.fault_active[i],
                mode=m,
                case=case,
                valid=r.valid,
                validity=r.validity_ratio,
            )
    return out


def score(numbers: dict[str, float], dt: float = PAPER.dt) -> float:
    """Distance to the paper: sum over :data:`SEARCH_KEYS` of ``|ln(ours / paper)|``.

    Values are floored at one sample (``dt``) so a zero delay stays finite; a missed detection
    (NaN) costs ``ln 10``. False alarms add 0.1 each (the paper reports none).
    """
    total = 0.0
    for k in SEARCH_KEYS:
        v = numbers[k]
        if not math.isfinite(v):
            total += math.log(10.0)
        else:
            total += abs(math.log(max(v, dt) / PAPER_VALUES[k]))
    return total + 0.1 * (numbers["fixed_false_alarms"] + numbers["adaptive_false_alarms"])


# ----------------------------------------------------------------------------- experiment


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


def experiment_case(
    set_points: Sequence[float],
    seed: int,
    *,
    case: PaperCase = PAPER,
    duration: float = 30.0,
    bandwidth: float = 10.0,
    noise: SensorNoise | None = None,
    progress: Callable[[int], Any] | None = None,
) -> list[dict[str, Any]]:
    """The experiment-like case: position held by a PI loop, Delta cL = +0.2 over 22.5-25.6 s.

    All set points are stepped together with one :class:`NHMSStepper`. Returns, per set point,
    the arrays (``t``, ``y1``, ``y2``, ``u1``, ``residual``, ``fault_active``) and the analysis
    of :func:`analyse_residual` with ``h1 = case.exp_h1``.
    """
    prm = plant_parameters()
    nz = SensorNoise(pressure_std=case.pressure_std) if noise is None else noise
    n = round(duration / case.dt)
    m = len(set_points)
    fault = LeakageFault(case.exp_fault_start, case.exp_fault_size, end=case.exp_fault_end)
    stepper = NHMSStepper(m, case.dt)
    ctl = [PIDHold(float(p), bandwidth).gains(prm, case.supply) for p in set_points]
    u_ff = np.array([c[0] for c in ctl])
    kp = np.array([c[1] for c in ctl])
    ki = np.array([c[2] for c in ctl])
    kd = np.array([c[3] for c in ctl])
    for i in range(m):
        stepper.configure(i, params=prm, faults=[fault], valve=float(u_ff[i]), supply=case.supply)
    y_ref = stepper.state[:, 0].copy()
    rng = np.random.default_rng(seed)
    # One generator, drawn in a fixed order (position noise per step, then pressure noise).
    w1 = rng.standard_normal((n, m)) * nz.position_std
    w2 = rng.standard_normal((n, m)) * nz.pressure_std
    y = np.empty((n, m))
    pl = np.empty((n, m))
    u = np.empty((n, m))
    supply = np.full(m, case.supply)
    # The stepper's kernel is parallel over plants; for a handful of plants the thread hand-off
    # per sample costs 10-60x the step itself, so the loop runs single-threaded.
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        _pi_loop(stepper, n, y, pl, u, w1, y_ref, u_ff, kp, ki, kd, supply, case.dt, progress)
    finally:
        numba.set_num_threads(threads)
    t = np.arange(n) * case.dt
    active = fault.active(t)
    out = []
    for i in range(m):
        y2 = pl[:, i] + w2[:, i]
        r = leakage_residual(y2, u[:, i], case.supply, prm, noise_std=case.pressure_std)
        res = analyse_residual(
            r.values,
            active,
            mode="sliding",
            case=case,
            h1=case.exp_h1,
            fig7_end=case.exp_fault_start + (case.fig7_end - case.fault_start),
            valid=r.valid,
            validity=r.validity_ratio,
        )
        out.append(
            {
                "set_point": float(set_points[i]),
                "t": t,
                "y1": y[:, i] + w1[:, i],
                "y2": y2,
                "u1": u[:, i],
                "residual": r.values,
                "fault_active": active,
                "analysis": res,
            }
        )
    return out


def _pi_loop(
    stepper: NHMSStepper,
    n: int,
    y: np.ndarray,
    pl: np.ndarray,
    u: np.ndarray,
    w1: np.ndarray,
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
        state = stepper.step(u[k], supply)
        if progress is not None and k % 1000 == 999:
            progress(1000)
