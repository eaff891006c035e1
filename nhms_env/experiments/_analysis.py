"""Figs. 7-9's analysis of one residual record: the Eq. (36) scan, the Eq. (40) statistic
against the end time, Eq. (41)'s adaptive alarm and their detection numbers.

The simulated case (:mod:`.paper`) and the experiment-like case (:mod:`._experiment`) both
analyse their residuals here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from detectors import AdaptiveGLRT, detection_metrics, glrt_scan

from .scenarios import PAPER, PaperCase

__all__ = ["MODES", "CaseResult", "analyse_residual", "analyse_residuals"]

MODES = ("sliding", "growing")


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


def analyse_residuals(jobs: Sequence[Mapping[str, Any]]) -> list[CaseResult]:
    """:func:`analyse_residual` of each job's keyword arguments, in order, on up to two
    threads.

    The adaptive GLRT's kernel (most of an analysis' time) releases the GIL, so two records
    are analysed at once on two cores; each analysis has its own detector, so the results are
    those of the serial loop, bit for bit. The thread count follows nhms's kernel policy
    (:func:`nhms_env._threads.resolve_threads`: one thread inside ``NumbaThreads(1)`` or off
    numba's TBB layer).
    """
    from .._threads import resolve_threads

    n = min(2, len(jobs), resolve_threads())
    if n <= 1:
        return [analyse_residual(**job) for job in jobs]
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="nhms-analysis") as pool:
        return list(pool.map(lambda job: analyse_residual(**job), jobs))
