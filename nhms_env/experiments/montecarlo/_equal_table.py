"""The comparison at equal in-control ARL: its table, text, figure and README section.

The table has one row per (scenario, detector): the calibrated threshold, the target ARL0, the
measured ARL0 with its 95 % interval and how it was measured (``arl0_method``), and detection
probability and mean delay at the calibrated threshold, read from the runs exactly as the
``roc`` table reads every grid threshold (the calibrated thresholds are added to the grids).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..scenarios import PAPER
from ._config import BenchmarkConfig
from ._equal_arl import DetectorCalibration

__all__ = ["EQUAL_ARL_COLUMNS", "EqualARL", "equal_arl_result"]

#: The table's leading columns, in this order (issue 11); more follow them.
EQUAL_ARL_COLUMNS = [
    "scenario",
    "detector",
    "threshold",
    "arl0_target_s",
    "arl0_measured_s",
    "arl0_low_s",
    "arl0_high_s",
    "detection_probability",
    "mean_delay_s",
]
_EXTRA_COLUMNS = [
    "arl0_method",
    "threshold_param",
    "calibration_method",
    "calibration_arl0_low_s",
    "calibration_arl0_high_s",
    "threshold_low",
    "threshold_high",
    "false_alarm_probability",
    "runs",
    "calibration_samples",
    "measurement_n",
    "measurement_events",
    "simulation_budget",
]
#: How the measured ARL0 was obtained, by ``arl0_method`` (for the text and the README).
MEASURE_METHODS = {
    "markov-chain": "exact (Brook-Evans Markov chain; no sampling error)",
    "geometric": "direct simulation (exact geometric interval)",
    "exponential-censored": "direct simulation (censored-exponential interval)",
    "tail-fit": "generalised Pareto tail fit to threshold-free block maxima, extrapolated "
    "(delta-method interval)",
}


@dataclass(frozen=True)
class EqualARL:
    """Detectors compared at a common in-control ARL.

    Attributes
    ----------
    arl0_s : float
        The target in-control ARL, s.
    fs : float
        Sampling rate, Hz.
    calibrations : tuple of DetectorCalibration
        Per detector: the calibration (threshold, method, accuracy) and the measured ARL0.
    table : DataFrame
        :data:`EQUAL_ARL_COLUMNS` and then ``arl0_method`` (``"markov-chain"``,
        ``"geometric"``/``"exponential-censored"`` for direct simulation, ``"tail-fit"``),
        ``threshold_param``, ``calibration_method``, the calibration's own ARL0 interval
        (``calibration_arl0_low_s``/``_high_s``), ``threshold_low``/``threshold_high``
        (thresholds whose ARL0 could be the target), ``false_alarm_probability`` (fault-free
        runs that alarm in their monitored time), ``runs`` (per scenario),
        ``calibration_samples`` (simulated for the calibration; 0 for the chain),
        ``measurement_n`` and ``measurement_events`` (runs and alarms of a direct
        measurement, block maxima and fitted exceedances of a tail fit, 0 for the chain) and
        ``simulation_budget`` (``BenchmarkConfig.arl0_max_samples``).
    elapsed : float
        Wall time of the calibrations and measurements, s.
    """

    arl0_s: float
    fs: float
    calibrations: tuple[DetectorCalibration, ...]
    table: pd.DataFrame
    elapsed: float = math.nan

    def to_frame(self) -> pd.DataFrame:
        """A copy of the table."""
        return self.table.copy()

    def summary(self) -> str:
        """The calibrated thresholds, the measured ARL0s and delay / P_D per scenario."""
        lines = [
            f"Equal in-control ARL: every detector calibrated to ARL0 = {self.arl0_s:g} s "
            f"({self.arl0_s * self.fs:.6g} samples at {self.fs:g} Hz, "
            f"{3600.0 / self.arl0_s:.3g} false alarms per hour); calibration and "
            f"measurement {self.elapsed:.1f} s"
        ]
        for c in self.calibrations:
            cal, est = c.calibration, c.measured
            lo, hi = est.ci_low / self.fs, est.ci_high / self.fs
            lines.append(
                f"  {c.name}: {cal.threshold_param} = {cal.threshold:.6g} ({cal.method}); "
                f"measured ARL0 {est.arl / self.fs:.4g} s, 95 % [{lo:.4g}, {hi:.4g}] "
                f"({est.method})"
            )
        t = self.table[np.isfinite(self.table["detection_probability"].to_numpy(float))]
        if not t.empty:
            wide = t.pivot(index="scenario", columns="detector", values="mean_delay_s")
            pd_wide = t.pivot(index="scenario", columns="detector", values="detection_probability")
            order = list(dict.fromkeys(t["detector"]))
            sc = list(dict.fromkeys(t["scenario"]))
            with pd.option_context("display.width", 160):
                lines.append("mean delay [s] at the common ARL0:")
                lines.append(wide.loc[sc, order].to_string(float_format=lambda v: f"{v:.3g}"))
                lines.append("detection probability at the common ARL0:")
                lines.append(pd_wide.loc[sc, order].to_string(float_format=lambda v: f"{v:.3g}"))
        return "\n".join(lines)

    def plot(self, *, ax: Any = None) -> Any:
        """Mean delay per scenario and detector at the common ARL0, beside the measured ARL0
        of each detector with its interval (into ``ax``: the delay panel only).

        Returns
        -------
        matplotlib.figure.Figure
        """
        if ax is not None:
            _delay_panel(ax, self.table)
            return ax.figure
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 4), layout="constrained")
        left, right = fig.subplots(1, 2, width_ratios=[2.2, 1])
        _delay_panel(left, self.table)
        _arl0_panel(right, self.calibrations, self.arl0_s, self.fs)
        return fig

    def readme_lines(self) -> list[str]:
        """The README section: how the thresholds and the ARL0s were obtained, the table."""
        lines = [
            "## Detectors at equal in-control ARL",
            "",
            f"Every detector's threshold was calibrated to an in-control ARL of {self.arl0_s:g} s "
            f"({self.arl0_s * self.fs:.6g} samples; {3600.0 / self.arl0_s:.3g} false alarms "
            "per hour) under the calibration's in-control model: the detector as the benchmark "
            "configures it, fed white Gaussian noise with the run's in-control mean and sd "
            "(`detectors.calibrate_arl`). The ARL0 each calibrated detector actually has was "
            "then measured on independent seeds (`detectors.measure_arl0`):",
            "",
        ]
        for c in self.calibrations:
            lines.append(
                f"- {c.name}: {c.calibration.threshold_param} = {c.calibration.threshold:.6g} "
                f"(calibration: {c.calibration.method}); ARL0 measured by "
                f"{MEASURE_METHODS.get(c.measured.method, c.measured.method)}"
            )
        lines += [
            "",
            "Detection probability and mean delay are read from the runs at the calibrated "
            "thresholds (first alarm between the onset and the end of the fault), as `roc` "
            "reads its grid. The benchmark's residual is not the calibration's white Gaussian "
            "noise (see above), so `false_alarm_probability` (fault-free runs that alarm in "
            "their monitored time) is the check on the real residual.",
            "",
            "| scenario | detector | threshold | ARL0 measured [s] (95 %) | P_D | mean delay [s] |",
            "|---|---|---|---|---|---|",
        ]
        for _, r in self.table.iterrows():
            lines.append(
                f"| {r['scenario']} | {r['detector']} | {r['threshold']:.5g} | "
                f"{r['arl0_measured_s']:.4g} [{r['arl0_low_s']:.4g}, {r['arl0_high_s']:.4g}] | "
                f"{_fmt(r['detection_probability'])} | {_fmt(r['mean_delay_s'])} |"
            )
        return lines


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3g}"


def _delay_panel(ax: Any, table: pd.DataFrame) -> None:
    t = table[np.isfinite(table["detection_probability"].to_numpy(float))]
    scen = list(dict.fromkeys(t["scenario"]))
    dets = list(dict.fromkeys(t["detector"]))
    width = 0.8 / max(1, len(dets))
    for k, det in enumerate(dets):
        g = t[t["detector"] == det].set_index("scenario").reindex(scen)
        x = np.arange(len(scen)) - 0.4 + (k + 0.5) * width
        ax.plot(x, g["mean_delay_s"].to_numpy(float), "o", ms=4, label=det)
    ax.set_xticks(np.arange(len(scen)), scen, rotation=25, ha="right", fontsize=7)
    ax.set_ylabel("mean detection delay [s]")
    ax.set_yscale("log")
    ax.set_title("at the common ARL0 (missing: never detected)", fontsize=9)
    if dets:
        ax.legend(fontsize=7)


def _arl0_panel(ax: Any, cals: tuple[DetectorCalibration, ...], target_s: float, fs: float) -> None:
    x = np.arange(len(cals))
    est = np.array([c.measured.arl for c in cals]) / fs
    lo = np.array([c.measured.ci_low for c in cals]) / fs
    hi = np.array([c.measured.ci_high for c in cals]) / fs
    # no alarm in the measurement: the estimate (and the upper end) is inf; draw the lower
    # end alone, as a bound
    fin = np.isfinite(est) & np.isfinite(hi)
    ax.errorbar(
        x[fin],
        est[fin],
        yerr=[est[fin] - lo[fin], hi[fin] - est[fin]],
        fmt="o",
        capsize=4,
        color="tab:blue",
        label="measured, 95 %",
    )
    if (~fin).any():
        ax.plot(x[~fin], lo[~fin], "^", color="tab:blue", label="lower 95 % bound (no alarm)")
    ax.axhline(target_s, color="k", ls=":", lw=0.8, label="target")
    ax.set_xticks(x, [c.name for c in cals], rotation=25, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("measured in-control ARL [s], 95 %")
    ax.legend(fontsize=7)


def equal_arl_result(
    cfg: BenchmarkConfig,
    roc: pd.DataFrame,
    calibrations: tuple[DetectorCalibration, ...],
    elapsed: float = math.nan,
) -> EqualARL:
    """The comparison from the runs' ``roc`` table (whose grids hold the calibrated
    thresholds) and the calibrations."""
    assert cfg.arl0_s is not None
    fs = 1.0 / PAPER.dt
    rows = []
    for c in calibrations:
        cal, est = c.calibration, c.measured
        sub = roc[(roc["detector"] == c.name) & (roc["threshold"] == cal.threshold)]
        for sc in cfg.scenarios:
            r = sub[sub["scenario"] == sc.name].iloc[0]
            rows.append(
                {
                    "scenario": sc.name,
                    "detector": c.name,
                    "threshold": cal.threshold,
                    "arl0_target_s": cfg.arl0_s,
                    "arl0_measured_s": est.arl / fs,
                    "arl0_low_s": est.ci_low / fs,
                    "arl0_high_s": est.ci_high / fs,
                    "detection_probability": r["p_detect"],
                    "mean_delay_s": r["mean_delay_s"],
                    "arl0_method": est.method,
                    "threshold_param": cal.threshold_param,
                    "calibration_method": cal.method,
                    "calibration_arl0_low_s": cal.arl0_low / fs,
                    "calibration_arl0_high_s": cal.arl0_high / fs,
                    "threshold_low": cal.threshold_low,
                    "threshold_high": cal.threshold_high,
                    "false_alarm_probability": r["p_false_alarm"],
                    "runs": cfg.runs,
                    "calibration_samples": cal.samples,
                    "measurement_n": est.n_runs,
                    "measurement_events": est.n_alarms,
                    "simulation_budget": cfg.arl0_max_samples,
                }
            )
    table = pd.DataFrame(rows, columns=EQUAL_ARL_COLUMNS + _EXTRA_COLUMNS)
    return EqualARL(cfg.arl0_s, fs, calibrations, table, elapsed)
