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
        """Sample indices at which an alarm is raised.

        For a restarting detector every alarm sample (each one follows a restart); for a
        level alarm the rising edges (False -> True). Run lengths can be read from it in
        both cases. An int array for a 1-D run; a list with one int array per run for 2-D.
        """
        if self.alarm.ndim == 1:
            return alarm_events(self.alarm, bool(self.initial_alarm), self.restarts)
        init = np.broadcast_to(np.asarray(self.initial_alarm, dtype=bool), self.alarm.shape[:1])
        return [
            alarm_events(row, bool(i), self.restarts)
            for row, i in zip(self.alarm, init, strict=True)
        ]

    def to_frame(self) -> Any:
        """Per-sample table (1-D runs only): columns ``statistic`` and ``alarm``."""
        import pandas as pd

        if self.alarm.ndim != 1:
            raise ValueError("to_frame needs a 1-D run; index a 2-D result's rows first")
        return pd.DataFrame({"statistic": self.statistic, "alarm": self.alarm})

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
        from matplotlib.figure import Figure

        if ax is None:
            fig = Figure(figsize=(8, 3.5))
            ax = fig.add_subplot()
        else:
            fig = ax.figure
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
