"""Headless rgb_array frames of the recent measurements and the leakage residual."""

from __future__ import annotations

import numpy as np

from ..params import NHMSParameters
from ..residuals import leakage_residual

__all__ = ["History", "render_frame"]


class History:
    """Ring buffer of the last ``size`` samples of t, y1, y2, u1, u2 (only kept when rendering)."""

    def __init__(self, size: int = 1000) -> None:
        self.buf = np.zeros((size, 5))
        self.n = 0
        self.size = size

    def restart(self, obs: np.ndarray) -> None:
        """Forget every sample and start again with the reset observation ``obs`` at t = 0."""
        self.n = 0
        self.push(0.0, obs)

    def push(self, t: float, obs: np.ndarray) -> None:
        self.buf[self.n % self.size, 0] = t
        self.buf[self.n % self.size, 1:] = obs[:4]
        self.n += 1

    def data(self) -> np.ndarray:
        if self.n <= self.size:
            return self.buf[: self.n]
        j = self.n % self.size
        return np.concatenate([self.buf[j:], self.buf[:j]])


def render_frame(
    hist: History,
    params: NHMSParameters,
    title: str,
    belief: tuple[tuple[str, ...], np.ndarray] | None = None,
) -> np.ndarray:
    """An (H, W, 3) uint8 frame: position, load pressure, leakage residual (and belief)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    d = hist.data()
    rows = 4 if belief is not None else 3
    fig = Figure(figsize=(6.4, 1.6 * rows), dpi=80, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1)
    t = d[:, 0]
    axes[0].plot(t, d[:, 1] * 1e3, lw=0.6)
    axes[0].set_ylabel("y1 [mm]")
    axes[0].set_title(title, fontsize=9)
    axes[1].plot(t, d[:, 2], lw=0.6)
    axes[1].set_ylabel("y2 [bar]")
    if d.shape[0] > 0:
        r = leakage_residual(d[:, 2], d[:, 3], d[:, 4], params)
        axes[2].plot(t, r.values, lw=0.6)
    axes[2].set_ylabel("r [cm^3/s]")
    axes[2].set_xlabel("time [s]")
    if belief is not None:
        names, b = belief
        axes[3].bar(range(len(names)), b)
        axes[3].set_xticks(range(len(names)), [n.replace("_", "\n") for n in names], fontsize=6)
        axes[3].set_ylim(0, 1)
        axes[3].set_ylabel("belief")
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
    return img
