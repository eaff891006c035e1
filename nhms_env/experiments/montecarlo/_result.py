"""The benchmark's result object: tables, a text summary, figures, and files."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from ._config import BenchmarkConfig
from ._plants import describe_in_control, describe_uncertainty, residual_statement

if TYPE_CHECKING:
    from ._equal_table import EqualARL

__all__ = ["TABLES", "BenchmarkResult"]

#: Tables of a result, by name (``to_frame(name)``, ``NAME.csv`` and ``NAME.parquet``).
TABLES = ("summary", "runs", "roc", "arl", "plants")
#: The table of a comparison at equal in-control ARL (only with ``config.arl0_s``).
EQUAL_ARL = "equal_arl"
_KINDS = ("roc", "delay", "arl", EQUAL_ARL)
_SUMMARY_COLUMNS = [
    "scenario",
    "detector",
    "threshold",
    "p_detect",
    "mean_delay_s",
    "mean_reversion_s",
    "p_false_alarm",
    "arl0_s",
]
_CURVES = {
    "roc": ("p_false_alarm", "p_detect", "P_FA (fault-free runs with an alarm)", "P_D"),
    "delay": (
        "false_alarms_per_hour",
        "mean_delay_s",
        "false alarms per hour",
        "mean detection delay [s]",
    ),
}


@dataclass(frozen=True)
class BenchmarkResult:
    """Tables of a benchmark.

    Attributes
    ----------
    runs : DataFrame
        Per (scenario, run, detector) at the nominal threshold: ``delay_s``, ``reversion_s``,
        ``false_alarm`` (an alarm before the onset / in the whole monitored fault-free time).
    roc : DataFrame
        Per (scenario, detector, threshold): ``p_detect`` (an alarm raised between the onset
        and the last fault end, not one still on from before the onset), ``p_false_alarm``
        (fault-free runs with an alarm), ``mean_delay_s``, ``false_alarms_per_hour`` and
        ``arl0_s`` (censored-exponential estimate from the fault-free runs' first alarms).
    summary_table : DataFrame
        Per (scenario, detector) at the nominal threshold.
    arl : DataFrame
        In-control ARL per detector at the nominal threshold with its 95 % interval.
    config : BenchmarkConfig
    elapsed : float
        Wall time of the runs, s.
    plants : DataFrame
        Per (scenario, run): the true plant's drawn values (``config.drawn_names``; none
        without ``plant_uncertainty``), its noise levels ``pressure_std`` (bar) and
        ``position_std`` (m), and the run's in-control residual on its training segment:
        ``train_mean`` and ``train_std`` (cm^3/s; the detectors' in-control estimates unless
        ``config.in_control_from == "model"``),
        ``valid_fraction`` (samples where Eq. (29)'s linearisation holds) and
        ``excess_kurtosis`` (0 for a Gaussian).
    equal_arl : EqualARL or None
        With ``config.arl0_s``: every detector calibrated to that in-control ARL, its
        measured ARL0, and detection probability and mean delay per scenario at the
        calibrated threshold (``to_frame("equal_arl")``, ``plot(kind="equal_arl")``). The
        calibrated thresholds are then also points of ``roc`` (``config``'s grids hold them).
    """

    runs: pd.DataFrame
    roc: pd.DataFrame
    summary_table: pd.DataFrame
    arl: pd.DataFrame
    config: BenchmarkConfig
    elapsed: float
    plants: pd.DataFrame = field(default_factory=pd.DataFrame)
    equal_arl: EqualARL | None = None

    @property
    def tables(self) -> tuple[str, ...]:
        """The names of this result's tables (``"equal_arl"`` too with ``config.arl0_s``)."""
        return TABLES if self.equal_arl is None else (*TABLES, EQUAL_ARL)

    def to_frame(self, table: str = "summary") -> pd.DataFrame:
        """A copy of one table: ``"summary"`` (default), ``"runs"``, ``"roc"``, ``"arl"``,
        ``"plants"``, or ``"equal_arl"`` (with ``config.arl0_s``)."""
        if table == EQUAL_ARL and self.equal_arl is not None:
            return self.equal_arl.to_frame()
        if table not in self.tables:
            raise ValueError(f"table must be one of {self.tables}, got {table!r}")
        frame = self.summary_table if table == "summary" else getattr(self, table)
        return frame.copy()

    def summary_text(self) -> str:
        """The summary table for the terminal."""
        with pd.option_context("display.width", 140, "display.max_rows", 500):
            return self.summary_table[_SUMMARY_COLUMNS].to_string(
                index=False, float_format=lambda v: f"{v:.3g}"
            )

    def setting_text(self) -> str:
        """Three lines: the plant the runs were simulated with, where the detectors'
        in-control estimates came from, and the residual they were compared on (valid
        fraction and kurtosis measured on the fault-free runs)."""
        c = self.config
        lines = [describe_uncertainty(c.uncertainty), describe_in_control(c)]
        if not self.plants.empty:
            lines.append(residual_statement(c, self.plants))
        return "\n".join(lines)

    def summary(self) -> str:
        """What was run (plant, residual), and the summary table at the nominal thresholds."""
        c = self.config
        head = (
            f"Monte Carlo benchmark: {c.runs} runs x {len(c.scenarios)} scenarios x "
            f"{len(c.specs)} detectors, seed {c.seed}, {self.elapsed:.1f} s"
        )
        text = f"{head}\n{self.setting_text()}\n{self.summary_text()}"
        if self.equal_arl is not None:
            text += "\n\n" + self.equal_arl.summary()
        return text

    def plot(self, *, kind: str = "roc", scenario: str | None = None, ax: Any = None) -> Any:
        """A figure of the results.

        Parameters
        ----------
        kind : {"roc", "delay", "arl", "equal_arl"}
            ROC curves (P_D against P_FA), mean delay against false alarms per hour, the
            in-control ARL at the nominal thresholds, or (with ``config.arl0_s``) mean delay
            per scenario at the common ARL0 beside the measured ARL0s (:meth:`EqualARL.plot`).
        scenario : str, optional
            For ``"roc"`` and ``"delay"``: one faulty scenario (default: one panel each).
        ax : matplotlib Axes, optional
            Draw into it (one scenario's curves, or the ARL bars).

        Returns
        -------
        matplotlib.figure.Figure
        """
        if kind not in _KINDS:
            raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
        if kind in ("arl", EQUAL_ARL) and scenario is not None:
            raise ValueError(f"scenario does not apply to kind={kind!r}")
        if kind == EQUAL_ARL:
            if self.equal_arl is None:
                raise ValueError("kind='equal_arl' needs a benchmark run with config.arl0_s")
            return self.equal_arl.plot(ax=ax)
        if kind == "arl":
            fig, ax = _axes(ax, (7, 3.5))
            _arl_bars(ax, self.arl)
            return fig
        faulty = [s.name for s in self.config.scenarios if not s.fault_free]
        if scenario is not None and scenario not in faulty:
            raise ValueError(f"scenario must be one of the faulty scenarios {faulty}")
        names = [scenario] if scenario is not None else faulty
        if ax is not None and len(names) != 1:
            raise ValueError("give scenario= to draw one scenario's curves into ax")
        if ax is None and len(names) != 1:
            return self._panels(kind, names)
        fig, ax = _axes(ax, (4.2, 3.4))
        if names:
            _curves(ax, self.roc, kind, names[0])
        return fig

    def _panels(self, kind: str, names: list[str]) -> Any:
        from matplotlib.figure import Figure

        ncol = min(3, max(1, len(names)))
        nrow = max(1, math.ceil(len(names) / ncol))
        fig = Figure(figsize=(4.2 * ncol, 3.4 * nrow), layout="constrained")
        axs = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
        for ax, name in zip(axs, names, strict=False):
            _curves(ax, self.roc, kind, name)
        for ax in axs[len(names) :]:
            ax.set_visible(False)
        return fig

    def write(self, directory: str | Path) -> None:
        """Write every table (CSV and Parquet), the figures, ``summary.txt`` (:meth:`summary`)
        and ``README.md`` (what was run and what each file holds)."""
        d = Path(directory)
        for name in self.tables:
            frame = self.to_frame(name)
            frame.to_csv(d / f"{name}.csv", index=False)
            frame.to_parquet(d / f"{name}.parquet", index=False)
        figures = [("roc", "roc.png"), ("delay", "delay_vs_far.png"), ("arl", "arl.png")]
        if self.equal_arl is not None:
            figures.append((EQUAL_ARL, f"{EQUAL_ARL}.png"))
        for kind, fname in figures:
            self.plot(kind=kind).savefig(d / fname, dpi=100)
        (d / "summary.txt").write_text(self.summary() + "\n")
        (d / "README.md").write_text(self.readme())

    def readme(self) -> str:
        """The output directory's ``README.md``."""
        from ._readme import readme

        equal = None if self.equal_arl is None else self.equal_arl.readme_lines()
        return readme(self.config, self.plants, self.elapsed, equal)


def _axes(ax: Any, size: tuple[float, float]) -> tuple[Any, Any]:
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots()


def _curves(ax: Any, roc: pd.DataFrame, kind: str, scenario: str) -> None:
    xk, yk, xlab, ylab = _CURVES[kind]
    sub = roc[roc["scenario"] == scenario]
    for det, g in sub.groupby("detector", sort=False):
        g = g.sort_values(xk)
        ax.plot(g[xk], g[yk], ".-", ms=3, lw=0.8, label=det)
    ax.set_title(f"{'ROC' if kind == 'roc' else 'delay'}: {scenario}", fontsize=9)
    ax.set_xlabel(xlab, fontsize=8)
    ax.set_ylabel(ylab, fontsize=8)
    if kind == "delay":
        ax.set_xscale("symlog", linthresh=1.0)
    ax.legend(fontsize=7)


def _arl_bars(ax: Any, a: pd.DataFrame) -> None:
    # With no alarm the ARL is censored (inf): draw the interval's lower end only.
    low = a["ci_low_s"].to_numpy(dtype=float)
    ax.bar(a["detector"], np.nan_to_num(low, nan=0.0), color="0.8", label="95 % lower bound")
    est = a["arl_s"].to_numpy(dtype=float)
    fin = np.isfinite(est)
    ax.plot(a["detector"][fin], est[fin], "o", color="tab:red", label="estimate")
    ax.set_ylabel("in-control ARL at nominal threshold [s]")
    ax.legend(fontsize=8)
    ax.tick_params(axis="x", labelsize=7, rotation=20)
