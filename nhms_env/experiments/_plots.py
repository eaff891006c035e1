"""Figures of the reproduction (matplotlib.figure.Figure, no pyplot, headless)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ._analysis import CaseResult


def _shade(ax: Any, t: np.ndarray, mask: np.ndarray, color: str, label: str | None) -> None:
    if mask.any():
        ax.fill_between(
            t,
            0,
            1,
            where=mask,
            color=color,
            alpha=0.15,
            lw=0,
            transform=ax.get_xaxis_transform(),
            label=label,
        )


def _figure(width: float, height: float, *, wspace: float = 0.0, hspace: float = 0.0) -> Figure:
    """A figure with fixed margins in inches (room for the tick labels, the axis labels and
    a one-line title): a layout engine would draw each figure twice when it is saved."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(
        left=0.8 / width, right=1 - 0.15 / width, bottom=0.5 / height, top=1 - 0.3 / height,
        wspace=wspace, hspace=hspace,
    )  # fmt: skip
    return fig


def residual_figure(t: np.ndarray, r: np.ndarray, fault: np.ndarray, title: str) -> Figure:
    """Residual against time with the fault interval shaded (Figs. 6, 10)."""
    fig = _figure(8, 3.2)
    ax = fig.subplots()
    ax.plot(t, r, lw=0.4)
    _shade(ax, t, fault, "red", "fault active")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("leakage residual [cm³/s]")
    ax.set_title(title, fontsize=9)
    if fault.any():  # the shading is the only labelled artist
        ax.legend(loc="upper left", fontsize=8)
    return fig


def fig7(res: CaseResult, title: str) -> Figure:
    """Eq. (36) against the assumed jump time (Fig. 7)."""
    fig = _figure(7, 3.2)
    ax = fig.subplots()
    ax.plot(res.fig7_times, res.fig7_stat, lw=0.8)
    i = int(np.argmax(res.fig7_stat))
    ax.plot(
        res.fig7_times[i],
        res.fig7_stat[i],
        "o",
        color="red",
        label=f"max {res.fig7_stat[i]:.2f} at {res.fig7_times[i]:.3f} s",
    )
    ax.set_xlabel("assumed jump time [s]")
    ax.set_ylabel("2 ln L_G (Eq. 36)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    return fig


def fig8(res: CaseResult, threshold: float, fig7_end: float, title: str) -> Figure:
    """Eq. (40) against the end time, with the fixed threshold (Fig. 8)."""
    fig = _figure(8, 3.2)
    ax = fig.subplots()
    ax.plot(res.t, res.glrt, lw=0.6)
    ax.axhline(threshold, color="k", ls="--", lw=0.8, label=f"threshold {threshold:g}")
    k = int(np.argmin(np.abs(res.t - fig7_end)))
    ax.plot(res.t[k], res.glrt[k], "o", color="red", label=f"Fig. 7 maximum ({res.glrt[k]:.2f})")
    _shade(ax, res.t, res.fault_active, "red", "fault active")
    ax.set_xlabel("end time [s]")
    ax.set_ylabel("max over n0 of 2 ln L_G (Eq. 40)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    return fig


def fig9(res: CaseResult, h1: float, h2: float, title: str) -> Figure:
    """Eq. (41) with the hysteresis alarm (Figs. 9, 11)."""
    fig = _figure(8, 4.5, hspace=0.08)
    ax, bx = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    ax.plot(res.t, res.g, lw=0.7, label="g_k (Eq. 41)")
    ax.axhline(h1, color="r", ls="--", lw=0.8, label=f"h1 = {h1:g}")
    ax.axhline(h2, color="b", ls="--", lw=0.8, label=f"h2 = {h2:g}")
    _shade(ax, res.t, res.fault_active, "red", "fault active")
    ax.set_ylabel("g_k")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    bx.step(res.t, res.alarm.astype(float), where="post", lw=0.8, label="alarm")
    bx.step(res.t, res.fault_active.astype(float) * 0.9, where="post", lw=0.8, label="fault")
    bx.set_ylabel("state")
    bx.set_xlabel("time [s]")
    bx.legend(fontsize=8, loc="upper left")
    return fig


def search_figure(frame: Any, chosen: float) -> Figure:
    """Operating-point search: Fig. 7 maximum and score against the valve opening."""
    fig = _figure(8, 3.5, wspace=0.3)
    ax, bx = fig.subplots(1, 2)
    for mode, grp in frame.groupby("mode"):
        g = grp.groupby("x_v").mean(numeric_only=True)
        ax.plot(g.index * 1e3, g["glrt_max"], "o-", label=mode)
        bx.plot(g.index * 1e3, g["score"], "o-", label=mode)
    ax.axhline(71.53, color="k", ls="--", lw=0.8, label="paper 71.53")
    ax.set_yscale("log")
    ax.set_xlabel("valve opening x_v [mm]")
    ax.set_ylabel("Fig. 7 maximum")
    bx.axvline(chosen * 1e3, color="r", lw=0.8, label="chosen")
    bx.set_xlabel("valve opening x_v [mm]")
    bx.set_ylabel("distance to the paper (score)")
    ax.legend(fontsize=8)
    bx.legend(fontsize=8)
    return fig
