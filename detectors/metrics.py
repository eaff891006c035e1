"""Detection performance from alarm sequences and ground-truth fault intervals.

Ground truth is either a boolean array per sample (True while a fault is
active) or a list of ``(start, end)`` sample intervals (``end`` exclusive).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._checks import positive
from ._result import DetectionResult, alarm_events
from .arl import arl_interval

__all__ = ["DetectionMetrics", "arl_estimate", "detection_metrics", "run_lengths"]


def _alarm_array(alarm: ArrayLike, name: str = "alarm") -> NDArray:
    a = np.asarray(alarm)
    if a.ndim != 1:
        raise ValueError(
            f"{name} must be a 1-D boolean array (one value per sample), got {a.ndim}-D"
        )
    if a.dtype != bool:
        if not np.issubdtype(a.dtype, np.number) or not np.all(np.isin(a, (0, 1))):
            raise ValueError(f"{name} must be boolean (or 0/1) per sample")
        a = a.astype(bool)
    return a


def _intervals(fault_active: Any, n: int) -> list[tuple[int, int]]:
    if isinstance(fault_active, list | tuple):
        return _interval_list(fault_active, n)
    arr = np.asarray(fault_active)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ValueError(
            "fault_active must be a boolean array with one value per sample "
            f"(shape ({n},)) or a list of (start, end) sample intervals, got shape {arr.shape}"
        )
    b = _alarm_array(arr, "fault_active")
    d = np.diff(np.concatenate(([False], b, [False])).astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _interval_list(items: Sequence[Any], n: int) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for iv in items:
        if not isinstance(iv, Sequence | np.ndarray) or len(iv) != 2:
            raise ValueError(f"each fault interval must be a (start, end) pair, got {iv!r}")
        s, e = int(iv[0]), int(iv[1])
        if not 0 <= s < e <= n:
            raise ValueError(
                f"fault interval (start, end) must satisfy 0 <= start < end <= {n}, got {iv!r}"
            )
        out.append((s, e))
    out.sort()
    for (_, e0), (s1, _) in itertools.pairwise(out):
        if s1 < e0:
            raise ValueError(f"fault intervals must not overlap, got {out}")
    return out


@dataclass(frozen=True)
class DetectionMetrics:
    """Per-fault detection table and false-alarm summary.

    Attributes
    ----------
    faults : pandas.DataFrame
        One row per fault interval: ``start``, ``end`` (samples, end exclusive),
        ``detected`` (bool), ``detection_index``, ``detection_delay`` [s] (first alarm event
        in ``[start, end + grace)`` minus ``start``), ``missed``, ``reverted`` (the alarm is
        off for good before the next fault or the end of the record), ``reversion_index``
        (first sample of that final off stretch), ``reversion_time`` [s]
        (``reversion_index - end``: negative when the alarm dropped out before the fault
        ended; NaN if missed or never reverted), ``early_reversion`` (bool).
    false_alarms : int
        Alarm events (see :func:`detection_metrics`) outside every fault interval and its
        grace window.
    fault_free_time : float
        Duration outside the faults and their grace windows [s].
    dt : float
        Sampling interval [s].
    grace : float
        Grace window after each fault end within which a first alarm is still a (late)
        detection [s].
    restarts : bool
        Whether every alarm sample was counted as an event.
    false_alarm_indices : ndarray of int
        Sample indices of the false alarms.
    """

    faults: pd.DataFrame
    false_alarms: int
    fault_free_time: float
    dt: float
    grace: float = 0.0
    restarts: bool = False
    false_alarm_indices: NDArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def false_alarm_rate_per_hour(self) -> float:
        """False alarms per hour of fault-free operation (NaN without fault-free time)."""
        if self.fault_free_time <= 0:
            return float("nan")
        return self.false_alarms / (self.fault_free_time / 3600.0)

    def summary_frame(self) -> pd.DataFrame:
        """One-row table: faults, detected, missed, mean delay [s], mean reversion [s],
        early reversions, false alarms and their rate per hour."""
        f = self.faults
        return pd.DataFrame(
            {
                "faults": [len(f)],
                "detected": [int(f["detected"].sum())],
                "missed": [int(f["missed"].sum())],
                "mean_detection_delay_s": [float(f["detection_delay"].mean())],
                "mean_reversion_time_s": [float(f["reversion_time"].mean())],
                "early_reversions": [int(f["early_reversion"].sum())],
                "false_alarms": [self.false_alarms],
                "false_alarm_rate_per_hour": [self.false_alarm_rate_per_hour],
            }
        )

    def summary(self) -> str:
        """The detection and false-alarm figures as text (the table: :meth:`summary_frame`)."""
        f = self.faults
        delay = float(f["detection_delay"].mean())
        reversion = float(f["reversion_time"].mean())
        return (
            f"{len(f)} fault(s): {int(f['detected'].sum())} detected, {int(f['missed'].sum())} "
            f"missed; mean delay {delay:.4g} s, mean reversion {reversion:.4g} s "
            f"({int(f['early_reversion'].sum())} early); {self.false_alarms} false alarm(s) in "
            f"{self.fault_free_time:.4g} s fault-free ({self.false_alarm_rate_per_hour:.4g} per h)"
        )

    def to_frame(self) -> pd.DataFrame:
        """The per-fault table."""
        return self.faults

    def plot(self, *, ax: Any = None) -> Any:
        """Fault intervals (shaded) and alarm events (ticks) against time [s]."""
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (8, 2.5))
        f = self.faults
        for s, e, hit, at in zip(
            f["start"], f["end"], f["detected"], f["detection_index"], strict=True
        ):
            ax.axvspan(float(s) * self.dt, float(e) * self.dt, color="tab:orange", alpha=0.25)
            if hit:
                ax.axvline(float(at) * self.dt, color="tab:green", lw=1.2)
        for i in self.false_alarm_indices:
            ax.axvline(i * self.dt, color="tab:red", lw=0.8)
        ax.set_yticks([])
        ax.set_xlabel("time [s]")
        return fig


def _events(alarm: Any, restarts: Any) -> tuple[NDArray, NDArray, bool]:
    """Alarm array, event indices and the restart flag, from an array or a DetectionResult."""
    if isinstance(alarm, DetectionResult):
        flag = alarm.restarts if restarts is None else restarts
        a = _alarm_array(alarm.alarm)
        initial = bool(np.asarray(alarm.initial_alarm).reshape(-1)[0]) if a.size else False
    else:
        flag = False if restarts is None else restarts
        a = _alarm_array(alarm)
        initial = False
    if not isinstance(flag, bool | np.bool_):
        raise ValueError(f"restarts must be True, False or None, got {restarts!r}")
    return a, alarm_events(a, initial, bool(flag)), bool(flag)


def _reversion(a: NDArray, detected_at: int, limit: int) -> int:
    # first sample of the final off stretch in [detected_at, limit), or -1 if on at the limit
    if a[limit - 1]:
        return -1
    on = np.flatnonzero(a[detected_at:limit])
    return detected_at + int(on[-1]) + 1 if on.size else detected_at


def detection_metrics(
    alarm: Any,
    fault_active: Any,
    *,
    dt: float = 1e-3,
    grace: float = 0.0,
    restarts: bool | None = None,
) -> DetectionMetrics:
    """Detection delay, missed detections, reversion time and false alarms.

    Alarm *events* are counted, not alarm samples: the rising edges of a level alarm, or
    every alarm sample of a detector that restarts after each alarm (the CUSUM family,
    EWMA), as ``DetectionResult.alarms`` lists them. A fault is detected by the first event
    in ``[start, end + grace)``; an alarm already on when the fault starts is not a
    detection (it rose before the fault) unless it falls and rises again inside.

    Parameters
    ----------
    alarm : DetectionResult or array_like of bool, shape (samples,)
        The detector's 1-D result (its ``restarts`` and initial state are used) or the
        alarm state per sample.
    fault_active : array_like of bool, shape (samples,), or list of (start, end)
        Ground truth: True while a fault is active, or sample intervals (end exclusive).
    dt : float
        Sampling interval [s].
    grace : float
        Grace window after each fault end [s]: a first event in it is a late detection,
        and events in it are not false alarms (it stops at the next fault's start).
    restarts : bool, optional
        Count every alarm sample as an event; default: the result's own flag for a
        DetectionResult, False for a plain array.

    Returns
    -------
    DetectionMetrics
    """
    a, events, flag = _events(alarm, restarts)
    step = positive(dt, "dt")
    n = a.shape[0]
    # a grace beyond the record covers all of it (and round(inf) would raise)
    extra = round(min(positive(grace, "grace", allow_zero=True) / step, float(n)))
    ivs = _intervals(fault_active, n)
    rows = []
    covered = np.zeros(n, dtype=bool)
    for i, (s, e) in enumerate(ivs):
        limit = ivs[i + 1][0] if i + 1 < len(ivs) else n
        stop = min(e + extra, limit)
        covered[s:stop] = True
        inside = events[(events >= s) & (events < stop)]
        detected = inside.size > 0
        det_idx = int(inside[0]) if detected else -1
        rev_idx = _reversion(a, det_idx, limit) if detected else -1
        rows.append(
            {
                "start": s,
                "end": e,
                "detected": detected,
                "missed": not detected,
                "detection_index": det_idx,
                "detection_delay": (det_idx - s) * step if detected else np.nan,
                "reverted": rev_idx >= 0,
                "reversion_index": rev_idx,
                "reversion_time": (rev_idx - e) * step if rev_idx >= 0 else np.nan,
                "early_reversion": 0 <= rev_idx < e,
            }
        )
    faults = pd.DataFrame(rows, columns=_COLUMNS)
    false_idx = events[~covered[events]]
    return DetectionMetrics(
        faults,
        int(false_idx.size),
        float(np.count_nonzero(~covered)) * step,
        step,
        extra * step,
        flag,
        false_idx,
    )


_COLUMNS = [
    "start",
    "end",
    "detected",
    "missed",
    "detection_index",
    "detection_delay",
    "reverted",
    "reversion_index",
    "reversion_time",
    "early_reversion",
]


def run_lengths(alarm: ArrayLike) -> tuple[NDArray, NDArray]:
    """Run length (samples up to and including the first alarm) of each run.

    Parameters
    ----------
    alarm : array_like of bool, shape (samples,) or (runs, samples)

    Returns
    -------
    lengths : ndarray of int
        First alarm index + 1, or the number of samples for runs without alarm.
    censored : ndarray of bool
        True for runs that ended without an alarm.
    """
    a = np.asarray(alarm, dtype=bool)
    if a.ndim not in (1, 2) or a.shape[-1] == 0:
        raise ValueError(
            f"alarm must be a non-empty 1-D or 2-D (runs, samples) array, got shape {a.shape}"
        )
    a2 = np.atleast_2d(a)
    any_ = a2.any(axis=1)
    first = np.where(any_, a2.argmax(axis=1) + 1, a2.shape[1])
    return np.asarray(first), np.asarray(~any_)


def arl_estimate(
    run_lengths: ArrayLike,
    confidence: float = 0.95,
    *,
    censored: ArrayLike | None = None,
) -> pd.DataFrame:
    """Average run length with a confidence interval, as a one-row table.

    ``arl_interval(run_lengths, confidence, censored=censored).to_frame()``: the exact
    interval for geometric run lengths without censoring (coverage >= 0.95 from 5 runs;
    the Student-t interval used before covered 0.886 at 5 runs), the time-censored
    exponential interval with censoring (see :func:`detectors.arl_interval`).

    Returns
    -------
    pandas.DataFrame
        One row: ``n_runs``, ``n_alarms``, ``arl``, ``std``, ``se``, ``ci_low``,
        ``ci_high``, ``confidence``, ``method``.
    """
    return arl_interval(run_lengths, confidence, censored=censored).to_frame()
