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
from ..simulator import simulate_batch
from ..stepper import NHMSStepper
from .scenarios import PAPER, PAPER_VALUES, PaperCase, plant_parameters

__all__ = [
    "MODEL_EXACT_RIG",
    "MODES",
    "CaseResult",
    "ExperimentRig",
    "PIDHold",
    "analyse_residual",
    "experiment_case",
    "holding_pressure",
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
    """The validity ratio ``sigma / (p - pL)`` at the fault-free equilibrium (dimensionless).

    See docs/MODEL.md#validity-ratio.
    """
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
    t0: float = 0.0,
) -> CaseResult:
    """Figs. 7-9 on one residual record sampled at ``case.dt`` from t = 0.

    Parameters
    ----------
    x : ndarray
        Residual, cm^3/s.
    fault_active : ndarray of bool
        Ground truth per sample.
    mode : {"sliding", "growing"}
        Windowing reading of Eq. (40) (docs/MODEL.md#eq40-windowing): the last ``case.window``
        samples, or all data since t = 0 with candidates in the last ``case.window`` samples.
    h1 : float, optional
        Rising alarm threshold on g (default ``case.h1``; h2 = h1 / 2).
    fig7_end : float, optional
        End time of the Fig. 7 record, s from the record's start (default ``case.fig7_end``).
    t0 : float
        Clock time of the record's first sample, s; added to the returned times only.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    dt = case.dt
    w = case.window
    t = t0 + np.arange(x.size) * dt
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
        "glrt_argmax_time": t0 + float(times[int(np.argmax(scan.statistic))]),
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
        numbers, t, x, t0 + times, scan.statistic, glrt, res.statistic, res.alarm, fault_active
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
            v = getattr(self, f)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"ExperimentRig.{f} must be a finite number >= 0, got {v!r}")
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
) -> list[dict[str, Any]]:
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
    list of dict
        Per (seed, set point), seed-major: ``seed``, ``set_point``, ``params`` (the drawn rig),
        arrays ``t``, ``y1``, ``y2``, ``u1`` (commanded), ``residual``, ``fault_active`` after
        the settling period, and ``analysis`` (:class:`CaseResult`).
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
    out = []
    for c in range(m):
        y2 = pl[:, c] + w2[:, c]
        r = leakage_residual(y2[k0:], u[k0:, c], case.supply, nominal, noise_std=case.pressure_std)
        res = analyse_residual(
            r.values,
            active[k0:],
            mode=mode,
            case=case,
            h1=case.exp_h1,
            fig7_end=fig7_end,
            valid=r.valid,
            validity=r.validity_ratio,
            t0=k0 * case.dt,
        )
        out.append(
            {
                "seed": seed_list[c // ns],
                "set_point": sps[c % ns],
                "params": plants[c],
                "t": t[k0:],
                "y1": (y[:, c] + w1[:, c])[k0:],
                "y2": y2[k0:],
                "u1": u[k0:, c],
                "residual": r.values,
                "fault_active": active[k0:],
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
        state = stepper.step(np.clip(u[k] + wv[k], 0.0, 1e-2), supply)
        if progress is not None and k % 1000 == 999:
            progress(1000)
