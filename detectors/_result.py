"""Result objects shared by the detectors (private; re-exported by the package)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray


def rising_edges(alarm: NDArray, initial: bool = False) -> NDArray:
    """Indices where a 1-D boolean alarm sequence switches from False to True."""
    a = np.asarray(alarm, dtype=bool)
    prev = np.empty_like(a)
    if a.size:
        prev[0] = initial
        prev[1:] = a[:-1]
    return np.flatnonzero(a & ~prev)


def alarm_events(alarm: NDArray, initial: bool = False, restarts: bool = False) -> NDArray:
    """Indices of alarm events: every alarm sample if ``restarts``, else the rising edges."""
    if restarts:
        return np.flatnonzero(np.asarray(alarm, dtype=bool))
    return rising_edges(alarm, initial)


@dataclass(frozen=True)
class DetectionResult:
    """Output of ``Detector.run``.

    Alarm events (``alarms``) follow the detector's ``restarts`` flag: a restarting
    detector (the CUSUM family, EWMA) starts afresh after every alarm, so each alarm
    sample is an event of its own, also when alarms are consecutive; a level alarm (the
    GLRT family, the hysteresis alarm) stays on while its statistic is high, and its
    events are the rising edges. For a restarting detector the run lengths (samples from
    a fresh start to an alarm, that sample included) are therefore ``alarms[0] + 1``
    followed by the differences of consecutive events, also across consecutive alarm
    samples; for a level alarm only ``alarms[0] + 1`` is a run length from a fresh start.

    Attributes
    ----------
    statistic : ndarray of float
        The decision statistic after each sample, shaped like the input.
    alarm : ndarray of bool
        The alarm state after each sample, shaped like the input.
    initial_alarm : bool or ndarray of bool
        The alarm state before the first sample (per run for 2-D input), so that
        ``alarms`` of a chunk of a longer stream is correct.
    restarts : bool
        The detector restarts its statistic after every alarm (the CUSUM family, EWMA):
        every alarm sample is then an alarm event, even when alarms are consecutive.
    """

    statistic: NDArray
    alarm: NDArray
    initial_alarm: Any = field(default=False)
    restarts: bool = False

    @property
    def alarms(self) -> NDArray | list[NDArray]:
        """Sample indices of the alarm events (see the class docstring).

        For a restarting detector every alarm sample (each one follows a restart); for a
        level alarm the rising edges (False -> True). An int array for a 1-D run; a list
        with one int array per run for 2-D.
        """
        if self.alarm.ndim == 1:
            return alarm_events(self.alarm, bool(self.initial_alarm), self.restarts)
        init = np.broadcast_to(np.asarray(self.initial_alarm, dtype=bool), self.alarm.shape[:1])
        return [
            alarm_events(row, bool(i), self.restarts)
            for row, i in zip(self.alarm, init, strict=True)
        ]

    def to_frame(self) -> Any:
        """Per-sample table: columns ``statistic`` and ``alarm`` indexed by ``sample``.

        For a 2-D (runs, samples) result the index is (``run``, ``sample``).
        """
        import pandas as pd

        if self.alarm.ndim == 1:
            by_sample = pd.RangeIndex(self.alarm.shape[0], name="sample")
            return pd.DataFrame({"statistic": self.statistic, "alarm": self.alarm}, index=by_sample)
        runs, samples = self.alarm.shape
        by_run = pd.MultiIndex.from_product([range(runs), range(samples)], names=["run", "sample"])
        return pd.DataFrame(
            {"statistic": self.statistic.ravel(), "alarm": self.alarm.ravel()}, index=by_run
        )

    def summary(self) -> str:
        """Samples, alarm events and the statistic's range, in a few lines."""
        kind = "restarting (every alarm sample is an event)" if self.restarts else "level alarm"
        stat = np.asarray(self.statistic, dtype=float)
        rng = f"statistic {np.min(stat):.6g} .. {np.max(stat):.6g}"
        if self.alarm.ndim == 1:
            ev = np.asarray(self.alarms)
            shown = ", ".join(str(int(i)) for i in ev[:10]) + (", ..." if ev.size > 10 else "")
            events = f"{ev.size} alarm event(s)" + (f" at sample(s) {shown}" if ev.size else "")
            return (
                f"DetectionResult: {self.alarm.size} samples, {events}; {rng}; {kind}; "
                f"alarm at the end: {bool(self.alarm[-1]) if self.alarm.size else False}"
            )
        counts = np.array([len(e) for e in self.alarms])
        firsts = np.array([e[0] for e in self.alarms if len(e)])
        first = f", median first alarm at sample {np.median(firsts):.6g}" if firsts.size else ""
        return (
            f"DetectionResult: {self.alarm.shape[0]} runs x {self.alarm.shape[1]} samples; "
            f"{int(np.count_nonzero(counts))} run(s) with an alarm, {int(counts.sum())} alarm "
            f"event(s) in all{first}; {rng}; {kind}"
        )

    def plot(self, *, dt: float = 1.0, threshold: float | None = None, ax: Any = None) -> Any:
        """Plot the statistic with alarm samples shaded.

        Parameters
        ----------
        dt : float
            Sampling interval [s] for the time axis (1.0 plots sample indices).
        threshold : float, optional
            Draw a horizontal threshold line.
        ax : matplotlib Axes, optional
            Draw into this axes instead of a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (8, 3.5))
        stat = np.atleast_2d(self.statistic)
        alarm = np.atleast_2d(self.alarm)
        t = np.arange(stat.shape[1]) * dt
        for row, arow in zip(stat, alarm, strict=True):
            ax.plot(t, row, lw=0.8)
            if arow.any():
                ax.fill_between(
                    t,
                    0,
                    1,
                    where=arow,
                    color="tab:red",
                    alpha=0.15,
                    transform=ax.get_xaxis_transform(),
                    step="mid",
                )
        if threshold is not None:
            ax.axhline(threshold, color="k", ls="--", lw=0.8)
        ax.set_xlabel("time [s]" if dt != 1.0 else "sample")
        ax.set_ylabel("statistic")
        return fig
