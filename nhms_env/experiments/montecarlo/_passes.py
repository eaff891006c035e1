"""One run's detector passes and their scores (first alarms over the grid, nominal figures).

For a detector with ``threshold_crossing`` one pass with its threshold at ``inf`` gives the
statistic; the first alarm at threshold ``c`` is then the first sample whose statistic
exceeds ``c``, so the whole grid's false alarms cost one pass. A detector that reverts (a
level alarm) gets a second pass at the nominal threshold for its alarm level after the
fault, unless its statistic does not depend on the threshold at all (``threshold_free``: one
pass at the nominal threshold gives both). A detector without ``threshold_crossing`` is run
once per grid threshold and scored on its own alarms.

An alarm before the onset is a false alarm, never a detection (docs/benchmark.md, "How a
run is scored"). The detection at threshold ``c`` is the first alarm *raised* at or after
the onset: for a detector that restarts after an alarm (``restarts``), its first alarm at or
after the onset once restarted after its false alarm (a fresh detector at ``c`` run from the
sample after the false alarm, restarting after each of its alarms, as the ARL0's renewal
assumes); for a level alarm, the first rising edge at or after the onset (for a
threshold-crossing one: the statistic above ``c`` where the sample before was not). Without
a pre-onset alarm both are the first crossing after the onset, so only thresholds that
alarmed before the onset cost more than the one pass.

Passes are shared: a detector whose ``input`` is another detector's statistic reuses that
pass, and two specs that differ only in name, grid or nominal threshold share their statistic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._resolve import Resolved
from ._specs import DetectorSpec

__all__ = ["RunStreams", "Segments", "first_crossings", "first_rise", "score"]

#: A chunk's outputs: ``before``, ``after`` (first alarm per threshold) and ``nominal``.
_Out = Mapping[str, np.ndarray]


def first_crossings(stat: np.ndarray, grid: np.ndarray, start: int) -> np.ndarray:
    """Index (from ``start``) of the first sample exceeding each threshold; -1 if none."""
    seg = stat[start:]
    if seg.size == 0:
        return np.full(grid.size, -1)
    cm = np.maximum.accumulate(seg)
    idx = np.searchsorted(cm, grid, side="right")
    return np.where(idx < seg.size, idx, -1)


def _first_true(a: np.ndarray) -> int:
    hit = np.flatnonzero(a)
    return int(hit[0]) if hit.size else -1


def first_rise(level: np.ndarray, lo: int, hi: int) -> int:
    """Index (from ``lo``) of the first sample in ``[lo, hi)`` that is True while the sample
    before it is False (before sample 0: False); -1 if none."""
    seg = np.asarray(level[lo:hi], dtype=bool)
    if seg.size == 0:
        return -1
    prev = np.empty_like(seg)
    prev[0] = bool(level[lo - 1]) if lo > 0 else False
    prev[1:] = seg[:-1]
    return _first_true(seg & ~prev)


@dataclass(frozen=True)
class Segments:
    """Sample indices of a run's monitoring segment (counted from the monitoring start).

    ``warm`` is the GLRT warm-up every detector skips (so all are scored over the same
    time); ``end_pre`` ends the fault-free part; ``k_on``/``k_end`` bound the fault (None
    when fault-free).
    """

    warm: int
    end_pre: int
    k_on: int | None
    k_end: int | None

    @property
    def faulty(self) -> bool:
        return self.k_on is not None and self.k_end is not None


class RunStreams:
    """The residual of one run and every detector pass over it, each computed once."""

    def __init__(
        self, x: np.ndarray, mu: float, sigma: float, resolved: Mapping[Any, Resolved]
    ) -> None:
        self._x = x
        self._mu = mu
        self._sigma = sigma
        self._resolved = resolved
        self._z: np.ndarray | None = None
        self._stat: dict[Any, np.ndarray] = {}
        self._level: dict[Any, np.ndarray] = {}

    def resolved(self, spec: DetectorSpec) -> Resolved:
        return self._resolved[spec.identity()]

    def _input(self, spec: DetectorSpec, mode: str) -> np.ndarray:
        if spec.input is not None:
            s = self.statistic(spec.input)
            if spec.transform is None:
                return s
            try:
                return np.asarray(spec.transform(s), dtype=float)
            except Exception as exc:
                raise ValueError(
                    f"detector {spec.name!r}: the input transform failed: "
                    f"{type(exc).__name__}: {exc}"
                ) from exc
        if mode == "standardise":
            if self._z is None:
                self._z = (self._x - self._mu) / self._sigma
            return self._z
        return self._x

    def _feed(
        self, det: Any, spec: DetectorSpec, threshold: float, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        r = self.resolved(spec)
        try:
            res = det.run(x)
        except Exception as exc:
            raise ValueError(
                f"detector {spec.name!r} failed at {r.threshold_param}={threshold!r}: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        stat = np.asarray(res.statistic, dtype=float)
        alarm = np.asarray(res.alarm, dtype=bool)
        if stat.shape != x.shape or alarm.shape != x.shape:
            raise ValueError(
                f"detector {spec.name!r}: run() returned statistic/alarm of shapes "
                f"{stat.shape}/{alarm.shape} for an input of shape {x.shape}"
            )
        return stat, alarm

    def _run(self, spec: DetectorSpec, threshold: float) -> tuple[np.ndarray, np.ndarray]:
        r = self.resolved(spec)
        det = r.build(spec, threshold, self._mu, self._sigma)
        stat, alarm = self._feed(det, spec, threshold, self._input(spec, r.in_control))
        key = spec.identity()
        if spec.threshold_free:
            self._stat[key] = stat
        self._level[(key, threshold)] = alarm
        return stat, alarm

    def restarted(
        self, spec: DetectorSpec, threshold: float, start: int, onset: int, stop: int
    ) -> int:
        """First alarm at or after ``onset`` (counted from it; -1 if none before ``stop``) of
        a fresh detector at ``threshold`` fed the samples from ``start`` on.

        The samples after the onset are fed in growing chunks, so that the pass stops soon
        after the alarm (a restart is needed at low thresholds, where the alarm comes fast).
        """
        r = self.resolved(spec)
        det = r.build(spec, threshold, self._mu, self._sigma)
        x = self._input(spec, r.in_control)
        if onset > start:
            self._feed(det, spec, threshold, x[start:onset])
        lo, size = max(onset, start), 256
        while lo < stop:
            hi = min(stop, lo + size)
            hit = _first_true(self._feed(det, spec, threshold, x[lo:hi])[1])
            if hit >= 0:
                return lo + hit - onset
            lo, size = hi, 2 * size
        return -1

    def statistic(self, spec: DetectorSpec) -> np.ndarray:
        """The threshold-independent statistic (pass at ``inf``, or at nominal if free)."""
        key = spec.identity()
        if key not in self._stat:
            if spec.threshold_free:
                self._run(spec, spec.nominal)
            else:
                self._stat[key] = self._run(spec, math.inf)[0]
        return self._stat[key]

    def level(self, spec: DetectorSpec, threshold: float) -> np.ndarray:
        """The alarm after each sample at ``threshold``."""
        key = (spec.identity(), threshold)
        if key not in self._level:
            self._run(spec, threshold)
        return self._level[key]


def score(
    streams: RunStreams,
    spec: DetectorSpec,
    seg: Segments,
    dt: float,
    out: Mapping[str, np.ndarray],
    row: int,
) -> None:
    """Write run ``row``'s first alarms (``before``/``after``) and nominal figures.

    ``out["nominal"][row]`` is (detection delay s, reversion time s, false alarm 0/1).
    """
    if streams.resolved(spec).threshold_crossing:
        _first_alarms_crossing(streams, spec, seg, out, row)
    else:
        _first_alarms_per_threshold(streams, spec, seg, out, row)
    hit = out["after"][row, spec.nominal_index]
    if seg.faulty and hit >= 0:
        out["nominal"][row, 0] = hit * dt
        if streams.resolved(spec).reverts_of(spec):
            out["nominal"][row, 1] = _reversion(streams, spec, seg, dt)


def _reversion(streams: RunStreams, spec: DetectorSpec, seg: Segments, dt: float) -> float:
    level = streams.level(spec, spec.nominal)
    off = np.flatnonzero(~level[seg.k_end :])
    return float(off[0] * dt) if off.size else math.inf


def _first_alarms_crossing(
    streams: RunStreams, spec: DetectorSpec, seg: Segments, out: _Out, row: int
) -> None:
    """``score``'s first alarms and nominal false alarm of a threshold-crossing detector."""
    grid = spec.thresholds
    # GLRT warm-up samples carry a statistic of 0; every detector is scored from their end.
    stat = streams.statistic(spec).copy()
    stat[: seg.warm] = -np.inf
    out["before"][row] = first_crossings(stat[: seg.end_pre], grid, seg.warm)
    nom = spec.nominal
    pre = stat[seg.warm : seg.end_pre]
    out["nominal"][row, 2] = float(pre.size > 0 and pre.max() > nom)
    if not seg.faulty:
        return
    assert seg.k_on is not None and seg.k_end is not None
    after = first_crossings(stat[: seg.k_end], grid, seg.k_on)
    restarts = streams.resolved(spec).restarts and not spec.threshold_free
    # Thresholds that alarmed before the onset: their crossing after it is not a detection.
    for k in np.flatnonzero(out["before"][row] >= 0):
        if restarts:
            f = seg.warm + int(out["before"][row, k]) + 1
            after[k] = streams.restarted(spec, float(grid[k]), f, seg.k_on, seg.k_end)
        else:
            after[k] = first_rise(stat[: seg.k_end] > grid[k], seg.k_on, seg.k_end)
    out["after"][row] = after


def _first_alarms_per_threshold(
    streams: RunStreams, spec: DetectorSpec, seg: Segments, out: _Out, row: int
) -> None:
    """``score``'s first alarms and nominal false alarm of a detector run at each threshold."""
    restarts = streams.resolved(spec).restarts
    for k, thr in enumerate(spec.grid):
        alarm = streams.level(spec, thr)
        out["before"][row, k] = _first_true(alarm[seg.warm : seg.end_pre])
        if not seg.faulty:
            continue
        assert seg.k_on is not None and seg.k_end is not None
        if restarts:  # every alarm sample follows a restart: a new alarm
            out["after"][row, k] = _first_true(alarm[seg.k_on : seg.k_end])
        else:  # a level alarm still on from before the onset is not raised anew
            level = alarm.copy()
            level[: seg.warm] = False
            out["after"][row, k] = first_rise(level, seg.k_on, seg.k_end)
    out["nominal"][row, 2] = float(out["before"][row, spec.nominal_index] >= 0)
