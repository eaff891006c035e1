"""The figure of a result's ``plot(*, ax=None)`` (private; matplotlib imported on call)."""

from __future__ import annotations

from typing import Any


def figure_and_axes(ax: Any, figsize: tuple[float, float]) -> tuple[Any, Any]:
    """``(figure, axes)``: ``ax`` and its figure, or a new ``Figure(figsize)`` (inches) with
    one axes when ``ax`` is None; no pyplot state either way."""
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.add_subplot()
