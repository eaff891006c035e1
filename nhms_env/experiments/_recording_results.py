"""What :func:`~nhms_env.experiments.validate_recording` and
:func:`~nhms_env.experiments.detect_recording` return: the numbers the command line prints."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["RecordingDetection", "RecordingValidation", "validity_text"]


def validity_text(valid_fraction: float | None, median_validity_ratio: float | None) -> str:
    """One line on the leakage residual's validity (``None``: read from the file, not computed)."""
    if valid_fraction is None or median_validity_ratio is None:
        return "residual validity: not checked (values read from the file, not computed)"
    return (
        f"residual validity: {valid_fraction:.1%} of samples valid, median validity ratio "
        f"sigma/(p - y2) = {median_validity_ratio:.3g}"
    )


@dataclass(frozen=True)
class RecordingValidation:
    """Whiteness and normality of a recording's residual.

    Attributes
    ----------
    report : validation.ResidualReport
        The tests' results.
    column : str
        The validated column (``"residual"``: the file's residual column or the computed one).
    fs : float
        Sampling frequency, Hz.
    valid_fraction, median_validity_ratio : float or None
        Validity of a computed leakage residual (fraction of valid samples; median of
        sigma / (p - y2), dimensionless, ``inf`` where p <= y2); None for values read from the
        file.
    out : pathlib.Path
        Where the files were written.
    """

    report: Any
    column: str
    fs: float
    valid_fraction: float | None
    median_validity_ratio: float | None
    out: Path

    @property
    def is_white(self) -> bool:
        """The report's whiteness verdict."""
        return bool(self.report.is_white)

    @property
    def is_normal(self) -> bool:
        """The report's normality verdict."""
        return bool(self.report.is_normal)

    def to_frame(self) -> pd.DataFrame:
        """One row per test (the report's table)."""
        return self.report.to_frame()

    def summary(self) -> str:
        """The report and the residual's validity, as ``nhms validate`` prints them."""
        return (
            self.report.summary()
            + "\n"
            + validity_text(self.valid_fraction, self.median_validity_ratio)
        )

    def plot(self, *, ax: Any = None) -> Figure:
        """The report's figure (``ax`` is accepted for the common signature and ignored: the
        report draws several panels)."""
        return self.report.plot()


@dataclass(frozen=True)
class RecordingDetection:
    """The fixed-threshold and adaptive GLRTs on a recording.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per sample: time (s), residual (cm^3/s), glrt (Eq. 40), fixed_alarm, g
        (Eq. 41), adaptive_alarm; valid and validity_ratio for a computed residual.
    threshold, h1, h2 : float
        The fixed threshold and the adaptive detector's rising and falling thresholds
        (``inf``: never alarm).
    valid_fraction, median_validity_ratio : float or None
        As in :class:`RecordingValidation`.
    out : pathlib.Path
        Where the files were written.
    metrics : pandas.DataFrame or None
        Detection metrics per detector and fault, when the file has ``fault_active``.
    calibration : RecordingCalibration or None
        The thresholds calibrated on a fault-free stretch (``nhms detect --calibrate``):
        stretch, fitted model, each threshold with its ARL0 interval; None when the
        thresholds were given.
    """

    table: pd.DataFrame
    threshold: float
    h1: float
    h2: float
    valid_fraction: float | None
    median_validity_ratio: float | None
    out: Path
    metrics: pd.DataFrame | None = field(default=None)
    calibration: Any = field(default=None)

    def to_frame(self) -> pd.DataFrame:
        """The per-sample table."""
        return self.table

    def first_alarm(self, detector: str) -> float:
        """Time of the first alarm of ``"fixed_alarm"`` or ``"adaptive_alarm"``, s (NaN: never)."""
        on = self.table["time"][self.table[detector].to_numpy()]
        return float(on.iloc[0]) if len(on) else math.nan

    def summary(self) -> str:
        """First alarms, the residual's validity and any calibration, as ``nhms detect``
        prints them."""
        lines = []
        n = len(self.table)
        for name in ("fixed_alarm", "adaptive_alarm"):
            t = self.first_alarm(name)
            first = "never" if math.isnan(t) else f"{t:.3f} s"
            k = int(self.table[name].sum())
            lines.append(f"{name:15s} first alarm: {first}; alarm on {k} of {n} samples")
        lines.append(validity_text(self.valid_fraction, self.median_validity_ratio))
        if self.calibration is not None:
            lines.append(self.calibration.summary())
        return "\n".join(lines)

    def plot(self, *, ax: Any = None) -> Figure:
        """Eq. (41) g against time with the rising threshold h1 and the adaptive alarm shaded."""
        from matplotlib.figure import Figure

        if ax is None:
            ax = Figure(figsize=(8, 3.2), layout="constrained").subplots()
        t = self.table["time"].to_numpy()
        ax.plot(t, self.table["g"].to_numpy(), lw=0.6, label="g (Eq. 41)")
        if math.isfinite(self.h1):
            ax.axhline(self.h1, color="red", lw=0.6, ls="--", label=f"h1 = {self.h1:g}")
        on = self.table["adaptive_alarm"].to_numpy()
        if on.any():
            ax.fill_between(
                t,
                0,
                1,
                where=on,
                color="red",
                alpha=0.15,
                lw=0,
                transform=ax.get_xaxis_transform(),
                label="alarm",
            )
        ax.set_xlabel("time [s]")
        ax.set_ylabel("g")
        ax.legend(loc="upper left", fontsize=8)
        return ax.figure
