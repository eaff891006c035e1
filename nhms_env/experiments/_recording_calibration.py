"""Thresholds of ``nhms detect`` calibrated on a fault-free stretch of the recording itself.

A recorded residual is rarely the model's white noise, so a threshold chosen on the model
(the paper's 100 for Eq. 40, h1 = 30) gives an unknown false-alarm rate on it. With
``--calibrate START:END --arl0 SECONDS`` the stretch ``START <= time < END`` (seconds of the
recording's time column) is taken as in control and each chosen detector's threshold is
calibrated on it with :func:`detectors.calibrate_threshold` (an AR model of the stretch,
streams simulated from it, bootstrap refits for the interval; docs/calibration.md), then the
detector runs on the whole recording at that threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import finite_positive, number

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "MAX_ARL0_SAMPLES",
    "MIN_CALIBRATION_SAMPLES",
    "RecordingCalibration",
    "calibrate_recording",
    "check_arl0",
]

#: Fewest samples :func:`detectors.calibrate_threshold` fits its AR model on.
MIN_CALIBRATION_SAMPLES = 200
#: Longest ARL0 [samples] the calibration is asked for: beyond it the tail fit extrapolates
#: over more orders of magnitude than its simulated runs support (3.6e6 is an hour at 1 kHz).
MAX_ARL0_SAMPLES = 1e10
#: The detectors' column names and their threshold options.
_OPTIONS = {"fixed_alarm": "--threshold", "adaptive_alarm": "--h1"}


def check_arl0(arl0: Any, dt: float) -> float:
    """``arl0`` [s] checked: finite, > 0 and at most :data:`MAX_ARL0_SAMPLES` samples."""
    a = number("--arl0", arl0, "a positive finite number of seconds", finite_positive)
    if a / dt > MAX_ARL0_SAMPLES:
        raise ValueError(
            f"--arl0 {a:g} s is {a / dt:.3g} samples at {1.0 / dt:g} Hz; at most "
            f"{MAX_ARL0_SAMPLES:.0e} samples ({MAX_ARL0_SAMPLES * dt:.3g} s) can be calibrated"
        )
    return a


def stretch_slice(
    t: np.ndarray, dt: float, start: float, end: float, fault_active: np.ndarray | None
) -> slice:
    """The samples with ``start <= t < end``, checked to lie in the recording, to be long
    enough and (when the file flags faults) fault-free."""
    t0, t1 = float(t[0]), float(t[-1])
    if start < t0 - 0.5 * dt or end > t1 + 1.5 * dt:
        raise ValueError(
            f"--calibrate {start:g}:{end:g} s lies outside the recording, whose time column "
            f"runs from {t0:g} s to {t1:g} s"
        )
    i0 = int(np.searchsorted(t, start, side="left"))
    i1 = int(np.searchsorted(t, end, side="left"))
    n = i1 - i0
    if n < MIN_CALIBRATION_SAMPLES:
        raise ValueError(
            f"--calibrate {start:g}:{end:g} s holds {n} samples; calibration needs at least "
            f"{MIN_CALIBRATION_SAMPLES} ({MIN_CALIBRATION_SAMPLES * dt:.4g} s at {1 / dt:g} Hz)"
            ", and more gives a narrower ARL0 interval"
        )
    if fault_active is not None and bool(np.any(fault_active[i0:i1])):
        k = i0 + int(np.argmax(fault_active[i0:i1]))
        raise ValueError(
            f"--calibrate {start:g}:{end:g} s is not fault-free: the file's fault_active is set "
            f"from {float(t[k]):g} s; choose a stretch before the fault"
        )
    return slice(i0, i1)


@dataclass(frozen=True)
class RecordingCalibration:
    """Thresholds of ``nhms detect`` calibrated on a fault-free stretch of the recording.

    Attributes
    ----------
    start, end : float
        The requested stretch ``start <= time < end``, s of the recording's time column.
    first_time, last_time : float
        Times of its first and last sample, s.
    samples : int
        Samples in the stretch.
    arl0 : float
        Requested in-control ARL0, s.
    fs : float
        Sampling frequency, Hz.
    results : dict
        ``{"fixed_alarm" | "adaptive_alarm": detectors.DataCalibration}``: the calibrated
        threshold, its ARL0 interval and the fitted AR model per calibrated detector.
    """

    start: float
    end: float
    first_time: float
    last_time: float
    samples: int
    arl0: float
    fs: float
    results: dict[str, Any]

    def threshold(self, detector: str, default: float) -> float:
        """The calibrated threshold of ``detector``, or ``default`` if it was not calibrated."""
        r = self.results.get(detector)
        return default if r is None else float(r.threshold)

    def _model(self) -> dict[str, Any]:
        noise = next(iter(self.results.values())).noise
        return {
            "kind": "AR",
            "order": int(noise.phi.size),
            "mean": float(noise.mean),
            "coefficients": [float(v) for v in noise.phi],
            "innovation_std": float(np.std(noise.innovations)),
        }

    def to_json(self) -> dict[str, Any]:
        """What ``summary.json`` holds under ``"calibration"`` (seconds, Hz)."""
        out: dict[str, Any] = {
            "stretch_s": [self.start, self.end],
            "stretch_first_time_s": self.first_time,
            "stretch_last_time_s": self.last_time,
            "samples": self.samples,
            "arl0_target_s": self.arl0,
            "model": self._model(),
        }
        for name, r in self.results.items():
            out[name] = {
                "parameter": r.threshold_param,
                "threshold": float(r.threshold),
                "arl0_low_s": float(r.arl0_low / self.fs),
                "arl0_high_s": float(r.arl0_high / self.fs),
                "confidence": float(r.confidence),
                "method": str(r.calibration.method),
                "bootstrap_refits": int(r.bootstrap_arl0.size),
                "simulation_arl0_low_s": float(r.calibration.arl0_low / self.fs),
                "simulation_arl0_high_s": float(r.calibration.arl0_high / self.fs),
            }
        return out

    def to_frame(self) -> pd.DataFrame:
        """One row per calibrated detector (thresholds and ARL0 intervals in seconds)."""
        import pandas as pd

        rows = []
        for name, r in self.results.items():
            row = r.to_frame().iloc[0].to_dict()
            rows.append(
                {"detector": name, "stretch_start_s": self.start, "stretch_end_s": self.end,
                 "samples": self.samples, **row, "method": r.calibration.method}
            )  # fmt: skip
        return pd.DataFrame(rows)

    def summary(self) -> str:
        """The stretch, the fitted model and each calibrated threshold with its interval."""
        m = self._model()
        coef = ", ".join(f"{v:.3g}" for v in m["coefficients"][:4])
        more = ", ..." if m["order"] > 4 else ""
        lines = [
            f"calibrated on {self.first_time:g}-{self.last_time:g} s ({self.samples} samples, "
            f"--calibrate {self.start:g}:{self.end:g}) to ARL0 = {self.arl0:g} s; in-control "
            f"model AR({m['order']})"
            + (f" [{coef}{more}]" if m["order"] else " (white)")
            + f", mean {m['mean']:.4g}, innovation sd {m['innovation_std']:.4g}"
        ]
        for name, r in self.results.items():
            lo, hi = r.arl0_low / self.fs, r.arl0_high / self.fs
            interval = (
                f"ARL0 in [{lo:.4g}, {hi:.4g}] s ({100 * r.confidence:g}%, "
                f"{r.bootstrap_arl0.size} bootstrap refits)"
                if math.isfinite(lo) and math.isfinite(hi)
                else "no model-uncertainty interval (no bootstrap refits); simulation interval "
                f"[{r.calibration.arl0_low / self.fs:.4g}, "
                f"{r.calibration.arl0_high / self.fs:.4g}] s"
            )
            lines.append(
                f"{name:15s} {r.threshold_param} = {r.threshold:.5g} (calibrated, "
                f"{r.calibration.method}); {interval}"
            )
        return "\n".join(lines)

    def plot(self, *, ax: Any = None) -> Figure:
        """The bootstrap ARL0s of the first calibrated detector (``DataCalibration.plot``)."""
        return next(iter(self.results.values())).plot(ax=ax)


def calibrate_recording(
    t: np.ndarray,
    dt: float,
    residual: np.ndarray,
    stretch: tuple[float, float],
    arl0: float,
    detectors: dict[str, Any],
    *,
    fault_active: np.ndarray | None = None,
    seed: Any = 0,
    max_samples: float,
    n_boot: int,
) -> RecordingCalibration:
    """Calibrate each of ``detectors`` (``{column: detector}``) on ``residual[stretch]``.

    ``arl0`` is in seconds (already checked with :func:`check_arl0`). A ValueError of the
    calibration (a stretch that drifts, an ARL0 the detector cannot reach) is re-raised
    naming the detector and its option.
    """
    from detectors import calibrate_threshold

    start, end = stretch
    sl = stretch_slice(t, dt, start, end, fault_active)
    x = residual[sl]
    if not np.all(np.isfinite(x)):
        raise ValueError(
            f"--calibrate {start:g}:{end:g} s: the residual has non-finite values there"
        )
    seq = np.random.SeedSequence(seed)
    results: dict[str, Any] = {}
    for (name, det), child in zip(detectors.items(), seq.spawn(len(detectors)), strict=True):
        try:
            results[name] = calibrate_threshold(
                det, x, arl0=arl0, fs=1.0 / dt, seed=child, max_samples=max_samples,
                n_boot=n_boot,
            )  # fmt: skip
        except ValueError as exc:
            raise ValueError(
                f"--calibrate ({name}, {_OPTIONS[name]}): {exc} (simulation budget: "
                "--calibration-samples; bootstrap refits: --calibration-refits)"
            ) from None
    return RecordingCalibration(
        start, end, float(t[sl][0]), float(t[sl][-1]), int(x.size), arl0, 1.0 / dt, results
    )
