"""Detection performance from alarm sequences and ground-truth fault intervals.

Ground truth is either a boolean array per sample (True while a fault is
active) or a list of ``(start, end)`` sample intervals (``end`` exclusive).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from ._checks import positive
from ._result import rising_edges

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
        ``detected`` (bool), ``detection_index``, ``detection_delay`` [s] (first
        alarm sample within the interval minus its start), ``missed``,
        ``reverted`` (alarm off again before the next fault / end of record),
        ``reversion_index``, ``reversion_time`` [s] (first alarm-off sample at
        or after the fault end minus the end; NaN if missed or never reverted).
    false_alarms : int
        Alarms raised (False -> True) at samples outside every fault interval.
    fault_free_time : float
        Duration without an active fault [s].
    dt : float
        Sampling interval [s].
    """

    faults: pd.DataFrame
    false_alarms: int
    fault_free_time: float
    dt: float

    @property
    def false_alarm_rate_per_hour(self) -> float:
        """False alarms per hour of fault-free operation (NaN without fault-free time)."""
        if self.fault_free_time <= 0:
            return float("nan")
        return self.false_alarms / (self.fault_free_time / 3600.0)

    def summary(self) -> pd.DataFrame:
        """One-row table: faults, detected, missed, mean delay [s], mean reversion [s],
        false alarms and their rate per hour."""
        f = self.faults
        return pd.DataFrame(
            {
                "faults": [len(f)],
                "detected": [int(f["detected"].sum())],
                "missed": [int(f["missed"].sum())],
                "mean_detection_delay_s": [float(f["detection_delay"].mean())],
                "mean_reversion_time_s": [float(f["reversion_time"].mean())],
                "false_alarms": [self.false_alarms],
                "false_alarm_rate_per_hour": [self.false_alarm_rate_per_hour],
            }
        )

    def to_frame(self) -> pd.DataFrame:
        """The per-fault table."""
        return self.faults


def detection_metrics(alarm: ArrayLike, fault_active: Any, *, dt: float = 1e-3) -> DetectionMetrics:
    """Detection delay, missed detections, reversion time and false alarms.

    Parameters
    ----------
    alarm : array_like of bool, shape (samples,)
        Alarm state per sample (e.g. ``DetectionResult.alarm``).
    fault_active : array_like of bool, shape (samples,), or list of (start, end)
        Ground truth: True while a fault is active, or sample intervals (end exclusive).
    dt : float
        Sampling interval [s].

    Returns
    -------
    DetectionMetrics
    """
    a = _alarm_array(alarm)
    step = positive(dt, "dt")
    n = a.shape[0]
    ivs = _intervals(fault_active, n)
    rows = []
    inside = np.zeros(n, dtype=bool)
    for i, (s, e) in enumerate(ivs):
        inside[s:e] = True
        hits = np.flatnonzero(a[s:e])
        detected = hits.size > 0
        det_idx = s + int(hits[0]) if detected else -1
        rev_idx = -1
        if detected:
            limit = ivs[i + 1][0] if i + 1 < len(ivs) else n
            off = np.flatnonzero(~a[e:limit])
            if off.size:
                rev_idx = e + int(off[0])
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
            }
        )
    cols = [
        "start",
        "end",
        "detected",
        "missed",
        "detection_index",
        "detection_delay",
        "reverted",
        "reversion_index",
        "reversion_time",
    ]
    faults = pd.DataFrame(rows, columns=cols)
    raised = rising_edges(a)
    false_alarms = int(np.count_nonzero(~inside[raised]))
    return DetectionMetrics(faults, false_alarms, float(np.count_nonzero(~inside)) * step, step)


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
    """Average run length with a confidence interval.

    Without censoring the interval is the Student-t interval of the mean
    (run lengths are near-geometric, so n >= 30 runs are advisable). With
    censored runs (no alarm before the end of the record) the ARL is the
    exponential maximum-likelihood estimate ``sum(lengths) / alarms`` with the
    chi-square interval for a time-censored exponential sample.

    Parameters
    ----------
    run_lengths : array_like of int
        Samples up to and including the alarm, one per run (>= 1).
    confidence : float
        Two-sided confidence level in (0, 1).
    censored : array_like of bool, optional
        True for runs that ended without an alarm.

    Returns
    -------
    pandas.DataFrame
        One row: ``n_runs``, ``n_alarms``, ``arl``, ``std``, ``se``, ``ci_low``,
        ``ci_high``, ``confidence``, ``method``.
    """
    rl = np.asarray(run_lengths, dtype=float)
    if rl.ndim != 1 or rl.size < 2:
        raise ValueError(
            f"run_lengths must be a 1-D array of at least 2 runs, got shape {rl.shape}"
        )
    if not np.all(np.isfinite(rl)) or np.any(rl < 1):
        raise ValueError("run_lengths must be finite and >= 1 (samples up to the alarm)")
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    alpha = 1.0 - c
    cens = np.zeros(rl.shape, bool) if censored is None else np.asarray(censored, dtype=bool)
    if cens.shape != rl.shape:
        raise ValueError("censored must have the same shape as run_lengths")
    n = rl.size
    d = int(np.count_nonzero(~cens))
    if not cens.any():
        mean = float(rl.mean())
        std = float(rl.std(ddof=1))
        se = std / np.sqrt(n)
        q = float(stats.t.ppf(1 - alpha / 2, n - 1))
        # a run length is at least one sample, so the t interval is cut at 1
        lo, hi, method = max(1.0, mean - q * se), mean + q * se, "t"
    else:
        total = float(rl.sum())
        mean = total / d if d else float("inf")
        std = float("nan")
        se = mean / np.sqrt(d) if d else float("inf")
        lo = 2 * total / stats.chi2.ppf(1 - alpha / 2, 2 * d + 2)
        hi = 2 * total / stats.chi2.ppf(alpha / 2, 2 * d) if d else float("inf")
        method = "exponential-censored"
    return pd.DataFrame(
        {
            "n_runs": [n],
            "n_alarms": [d],
            "arl": [mean],
            "std": [std],
            "se": [se],
            "ci_low": [lo],
            "ci_high": [hi],
            "confidence": [c],
            "method": [method],
        }
    )
