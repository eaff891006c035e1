"""Figures of the validation results (matplotlib.figure.Figure only, no pyplot)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.stats
from numpy.typing import NDArray

if TYPE_CHECKING:
    from collections.abc import Callable

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

    from ._views import CumulativeView, NormalityView, PSDView, ReportView, WhitenessView

#: Above this many samples the time record is drawn as a min/max envelope per pixel-sized
#: block: a million-point line is slow to render and shows nothing more.
_ENVELOPE_ABOVE = 20_000
_ENVELOPE_BLOCKS = 2_000
#: Points drawn for the Q-Q plot and the cumulative periodogram of long records.
_MAX_CURVE_POINTS = 2_000
#: PSD levels closer than this to the ends of the float64 range are drawn relative to white.
_TINY = 1e-290


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _root(fig: Figure | SubFigure) -> Figure:
    from matplotlib.figure import Figure

    root = fig.figure  # a SubFigure's root Figure; a Figure's own
    assert isinstance(root, Figure)
    return root


def single_axes(ax: Axes | None, width: float, height: float) -> tuple[Figure, Axes]:
    """The figure and axes of a one-panel plot: ``ax``, or a new figure's only axes."""
    from matplotlib.axes import Axes

    if ax is None:
        fig = _new_figure(width, height)
        return fig, fig.subplots()
    if not isinstance(ax, Axes):
        raise ValueError(f"ax must be a matplotlib Axes or None, got {type(ax).__name__}")
    return _root(ax.figure), ax


def panel_axes(
    ax: object, rows: int, cols: int, width: float, height: float
) -> tuple[Figure, list[Axes], Figure | SubFigure | None]:
    """The figure, the ``rows * cols`` axes of a multi-panel plot, and where to title it.

    ``ax`` is None (a new figure), a Figure or SubFigure (new axes in it), or exactly
    ``rows * cols`` existing Axes in any sequence or array shape. The third item is the
    (sub)figure the panels fill, which gets the title; None for the caller's own Axes,
    whose figure may hold other things.
    """
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

    count = rows * cols
    if ax is None or isinstance(ax, (Figure, SubFigure)):
        fig = _new_figure(width, height) if ax is None else ax
        grid = np.asarray(fig.subplots(rows, cols), dtype=object)
        return _root(fig), list(grid.ravel()), fig
    if isinstance(ax, Axes):
        raise ValueError(
            f"this figure has {count} panels, which one Axes cannot hold: pass ax=None, a "
            f"Figure or SubFigure to draw into, or {count} Axes (e.g. fig.subplots({rows}, "
            f"{cols}))"
        )
    axes = list(np.asarray(ax, dtype=object).ravel())
    if len(axes) != count or not all(isinstance(a, Axes) for a in axes):
        raise ValueError(
            f"ax must be None, a Figure, or {count} matplotlib Axes for the {count} panels, "
            f"got {len(axes)} object(s)"
        )
    return _root(axes[0].figure), axes, None


def _title(container: Figure | SubFigure | None, text: str) -> None:
    if container is not None:
        container.suptitle(text)


def _draw_time(ax: Axes, samples: NDArray[np.float64], fs: float, mean: float) -> None:
    n = samples.size
    if n > _ENVELOPE_ABOVE:
        blocks = np.array_split(samples, _ENVELOPE_BLOCKS)
        sizes = np.array([b.size for b in blocks])
        starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
        t = (starts + sizes / 2.0) / fs
        lo = np.array([b.min() for b in blocks])
        hi = np.array([b.max() for b in blocks])
        ax.fill_between(t, lo, hi, color="C0", linewidth=0.0, label="min/max envelope")
    else:
        ax.plot(np.arange(n) / fs, samples, color="C0", linewidth=0.5)
    ax.axhline(mean, color="k", linewidth=0.8, linestyle="--", label=f"mean {mean:.3g}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("residual")
    ax.set_title("Time record")
    ax.legend(loc="upper right", fontsize="small")


def _draw_histogram(ax: Axes, samples: NDArray[np.float64], mean: float, sigma: float) -> None:
    bins = int(np.clip(np.sqrt(samples.size), 10, 100))
    ax.hist(samples, bins=bins, density=True, color="C0", alpha=0.6, label="data")
    grid = np.linspace(samples.min(), samples.max(), 400)
    pdf = scipy.stats.norm.pdf(grid, loc=mean, scale=sigma)
    ax.plot(grid, pdf, color="C3", label=f"N({mean:.3g}, {sigma:.3g}²)")
    ax.set_xlabel("residual")
    ax.set_ylabel("probability density")
    ax.set_title("Histogram and fitted Gaussian PDF")
    ax.legend(loc="upper right", fontsize="small")


def _draw_qq(ax: Axes, samples: NDArray[np.float64], mean: float, sigma: float) -> None:
    n = samples.size
    ranks = np.unique(np.linspace(0, n - 1, min(n, _MAX_CURVE_POINTS)).round().astype(np.int64))
    ordered = np.partition(samples, ranks)[ranks] if n > _MAX_CURVE_POINTS else np.sort(samples)
    # Blom plotting positions.
    theoretical = scipy.stats.norm.ppf((ranks + 1 - 0.375) / (n + 0.25))
    ax.plot(theoretical, (ordered - mean) / sigma, ".", markersize=2, color="C0")
    lim = float(np.max(np.abs(theoretical)))
    ax.plot([-lim, lim], [-lim, lim], color="C3", linewidth=0.8)
    ax.set_xlabel("standard normal quantile")
    ax.set_ylabel("standardised sample quantile")
    ax.set_title("Normal Q-Q plot")


def draw_psd(ax: Axes, psd: PSDView) -> None:
    """The Welch PSD with the white-noise level (relative to it if units² overflow)."""
    if np.all(np.isfinite(psd.power)) and _TINY < psd.white_level < 1.0 / _TINY:
        power, level, unit = psd.power, psd.white_level, "PSD [units²/Hz]"
    else:
        # Samples beyond ~1e145 or below ~1e-145: units² leave the float64 range, or come
        # so close to its ends that the bins underflow; the shape relative to white does not.
        power, level, unit = psd.relative_power, 1.0, "PSD / white level"
    ax.semilogy(psd.frequencies, power, color="C0", linewidth=0.8, label="Welch PSD")
    ax.axhline(level, color="C3", linestyle="--", linewidth=0.8, label="white level")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(unit)
    ax.set_title(f"Power spectral density (flatness {psd.flatness:.3f})")
    ax.legend(loc="upper right", fontsize="small")


def _draw_acf(ax: Axes, w: WhitenessView) -> None:
    lags = w.acf_lags
    ax.vlines(lags, 0.0, w.acf, color="C0", linewidth=1.0)
    ax.plot(lags, w.acf, "o", color="C0", markersize=2)
    ax.fill_between(lags, w.confint[:, 0], w.confint[:, 1], color="C3", alpha=0.2, linewidth=0.0)
    ax.axhline(0.0, color="k", linewidth=0.5)
    ax.set_xlabel("lag [samples]")
    ax.set_ylabel("normalised autocorrelation")
    ax.set_title(
        f"ACF, {100 * w.acf_fraction_outside:.1f} % outside ±{w.band:.2g}; "
        f"Ljung-Box p = {w.ljung_box_pvalue:.3g}"
    )


def draw_cumulative(ax: Axes, cp: CumulativeView) -> None:
    """The cumulative periodogram with the white-noise line and its KS band."""
    m = cp.n_frequencies
    step = max(1, m // _MAX_CURVE_POINTS)
    f = cp.frequencies[::step]
    c = cp.cumulative[::step]
    line = np.arange(1, m + 1)[::step] / m
    ax.plot(f, c, color="C0", linewidth=0.8, label="cumulative periodogram")
    ax.plot(f, line, color="k", linewidth=0.8, label="white noise")
    ax.fill_between(
        f,
        line - cp.critical_value,
        line + cp.critical_value,
        color="C3",
        alpha=0.2,
        linewidth=0.0,
        label=f"KS band, alpha = {cp.alpha:g}",
    )
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("normalised cumulative periodogram")
    ax.set_title(f"Cumulative periodogram, KS p = {cp.pvalue:.3g}")
    ax.legend(loc="lower right", fontsize="small")


def _draw_normality(axes: list[Axes], z: NormalityView) -> None:
    _draw_histogram(axes[0], z.samples, z.mean.value, z.sigma.value)
    _draw_qq(axes[1], z.samples, z.mean.value, z.sigma.value)


def _draw_whiteness(axes: list[Axes], w: WhitenessView) -> None:
    draw_psd(axes[0], w.psd)
    _draw_acf(axes[1], w)
    draw_cumulative(axes[2], w.cumulative_periodogram)


def report_figure(report: ReportView, ax: object = None) -> Figure:
    """Build the six-panel figure of a :class:`ResidualReport`."""
    fig, axes, container = panel_axes(ax, 2, 3, 15.0, 8.5)
    _draw_time(axes[0], report.samples, report.fs, report.mean.value)
    _draw_normality(axes[1:3], report.normality)
    _draw_whiteness(axes[3:], report.whiteness)
    white = "white" if report.is_white else "NOT white"
    normal = "Gaussian" if report.is_normal else "NOT Gaussian"
    _title(
        container,
        f"Residual {report.name!r}: {white} (p = {report.whiteness.pvalue:.3g}), "
        f"{normal} (p = {report.normality.pvalue:.3g}), N = {report.n}, fs = {report.fs:g} Hz",
    )
    return fig


def _one_test_figure(
    ax: object,
    cols: int,
    width: float,
    draw: Callable[[list[Axes], Any], None],
    view: WhitenessView | NormalityView,
    test: str,
    verdict: str,
) -> Figure:
    # one family's panels in a row, titled with its verdict and Simes p-value
    fig, axes, container = panel_axes(ax, 1, cols, width, 4.5)
    draw(axes, view)
    _title(
        container,
        f"{test} of {view.name!r}: {verdict} (Simes p = {view.pvalue:.3g}), N = {view.n}",
    )
    return fig


def whiteness_figure(w: WhitenessView, ax: object = None) -> Figure:
    """Build the three-panel figure of a :class:`WhitenessResult`."""
    verdict = "white" if w.is_white else "NOT white"
    return _one_test_figure(ax, 3, 15.0, _draw_whiteness, w, "Whiteness", verdict)


def normality_figure(z: NormalityView, ax: object = None) -> Figure:
    """Build the two-panel figure of a :class:`NormalityResult`."""
    verdict = "Gaussian" if z.is_normal else "NOT Gaussian"
    return _one_test_figure(ax, 2, 10.0, _draw_normality, z, "Normality", verdict)
