"""Figures of simulated trajectories (matplotlib imported lazily, no pyplot state)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def _shade(ax: Axes, t: np.ndarray, active: np.ndarray) -> None:
    if active.any():
        ax.fill_between(
            t, 0, 1, where=active, color="red", alpha=0.1, transform=ax.get_xaxis_transform(), lw=0
        )


def _pressure(ax: Axes, t: np.ndarray, runs: Sequence[Any], legend: bool) -> None:
    for r in runs:
        ax.plot(t, r.y2, lw=0.5, label="y2 (measured)" if legend else None)
        ax.plot(t, r.pL, lw=1.0, label="pL" if legend else None)
    ax.set_ylabel("load pressure [bar]")


def plot_signals(
    t: np.ndarray, runs: Sequence[Any], active: np.ndarray, *, ax: Axes | None = None
) -> Figure:
    """Position, load pressure, valve and leakage of ``runs`` (Trajectory-like) against time.

    With ``ax``: the load pressure only, on that Axes; returns its Figure.
    """
    legend = len(runs) == 1
    if ax is not None:
        _pressure(ax, t, runs, legend)
        ax.set_xlabel("time [s]")
        if legend:
            ax.legend(loc="best", fontsize=8)
        _shade(ax, t, active)
        return ax.get_figure()  # type: ignore[return-value]
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 7), layout="constrained")
    axs = fig.subplots(4, 1, sharex=True)
    for r in runs:
        axs[0].plot(t, r.y1, lw=0.5, label="y1 (measured)" if legend else None)
        axs[0].plot(t, r.y, lw=1.0, label="y" if legend else None)
        axs[2].plot(t, r.u1 * 1e3, lw=0.8)
        axs[3].plot(t, r.cL, lw=1.0)
    axs[0].set_ylabel("position [m]")
    _pressure(axs[1], t, runs, legend)
    axs[2].set_ylabel("valve [mm]")
    axs[3].set_ylabel("c_L [cm³/s/bar]")
    axs[3].set_xlabel("time [s]")
    if legend:
        for a in axs[:2]:
            a.legend(loc="best", fontsize=8)
    for a in axs:
        _shade(a, t, active)
    return fig


def plot_runs(t: np.ndarray, runs: Sequence[Any], *, ax: Axes | None = None) -> Figure:
    """:func:`plot_signals` of several runs, shading where any of them has a fault."""
    active = np.zeros(t.size, dtype=bool)
    for r in runs:
        active |= r.fault_active
    return plot_signals(t, runs, active, ax=ax)
