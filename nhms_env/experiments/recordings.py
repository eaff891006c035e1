"""Users' own test-rig recordings (CSV or Parquet): the ``validate`` and ``detect`` commands.

Reading a recording and computing its residual live in :mod:`._recording_io` (its names are
re-exported here).

Documented column names (SI-like hydraulic units as in the rest of nhms):

======== ============================== ======
column   meaning                        unit
======== ============================== ======
time     sample time                    s
position measured position y1           m
pressure measured load pressure y2      bar
valve    valve opening command u1       m
supply   supply pressure u2             bar
======== ============================== ======

Other names are mapped with ``columns={"old": "new"}`` (CLI: ``--columns old=new``). A
``fault_active`` column (0/1 or booleans), when present, is used as ground truth for the
detection metrics.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._validate import finite_positive, number
from ..params import NHMSParameters
from ._output import output_dir, write_json
from ._recording_args import check_calibration_request
from ._recording_calibration import RecordingCalibration, calibrate_recording, check_arl0
from ._recording_io import (
    COLUMNS,
    LowValidityWarning,
    Recording,
    parse_column_map,
    read_for_residual,
    read_recording,
    residual_of,
    write_recording,
)
from ._recording_results import RecordingDetection, RecordingValidation

__all__ = [
    "COLUMNS",
    "LowValidityWarning",
    "Recording",
    "RecordingDetection",
    "RecordingValidation",
    "detect_recording",
    "parse_column_map",
    "read_recording",
    "validate_recording",
    "write_recording",
]


def validate_recording(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    column: str = "residual",
    fs: float | None = None,
    columns: Mapping[str, str] | None = None,
    force: bool = False,
    alpha: float = 0.05,
    params: NHMSParameters | None = None,
    noise_std: float = 0.0963,
) -> Any:
    """Validate one column (or the leakage residual computed from the recording) as WGN.

    ``column`` is a column of the file, or ``"residual"``: then the file's ``residual`` column
    if it has one, else the leakage residual (Eq. 28) from ``pressure``, ``valve``, ``supply``.
    Writes ``validation.txt``, ``validation.csv``, ``validation.parquet``, ``validation.png``
    and ``summary.json`` to ``out``. When the leakage residual is computed here, its valid
    fraction and median validity ratio ``sigma / (p - y2)`` (docs/MODEL.md#validity-ratio) go to
    ``validation.txt`` and ``summary.json`` (``null`` for a residual read from the file), and a
    :class:`LowValidityWarning` is issued when fewer than half of the samples are valid.
    Non-finite numbers in ``summary.json`` are written as ``write_json`` documents (NaN as
    ``null``, infinities as ``"inf"``/``"-inf"``); the CSV tables write them as pandas does
    (NaN as an empty field, ``inf``/``-inf``). Returns a :class:`RecordingValidation`.
    """
    import validation

    from ._output import check_output_dir

    # the one reader (validation) refuses directories, FIFOs and unreadable files itself
    p = Path(path)
    check_output_dir(out, force, inputs=[path])
    mapping = dict(columns or {})
    rec = read_for_residual(p, mapping, fs, None if column == "residual" else column)
    comp = residual_of(rec, params or NHMSParameters.with_base_leakage(), noise_std)
    comp.warn_if_low()
    x = comp.values
    report = validation.validate_residual(x, 1.0 / rec.dt, alpha=alpha, name=column)
    with output_dir(out, force, inputs=[path]) as tmp:
        (tmp / "validation.txt").write_text(report.summary() + "\n" + comp.text() + "\n")
        table = report.to_frame()
        table.to_csv(tmp / "validation.csv")
        table.to_parquet(tmp / "validation.parquet")
        report.plot().savefig(tmp / "validation.png", dpi=110)
        write_json(
            tmp / "summary.json",
            {
                "file": str(p),
                "column": column,
                "fs": 1.0 / rec.dt,
                "n": int(x.size),
                "white": report.is_white,
                "normal": report.is_normal,
                **comp.summary(),
            },
        )
    v = comp.summary()
    return RecordingValidation(
        report,
        column,
        1.0 / rec.dt,
        v["valid_fraction"],
        v["median_validity_ratio"],
        Path(out),
    )


#: Thresholds used when neither given nor calibrated (the paper's Fig. 8 and Fig. 9 values).
DEFAULT_THRESHOLD = 100.0
DEFAULT_H1 = 30.0
#: Simulated samples per calibrated detector, and bootstrap refits (calibrate_threshold's).
DEFAULT_CALIBRATION_SAMPLES = 15_000_000
DEFAULT_CALIBRATION_REFITS = 40


def _window_samples(window: Any, dt: float, n: int) -> int:
    window = number("--window", window, "a positive finite number of seconds", finite_positive)
    samples = float(window) / dt  # may overflow to inf: compared, never rounded, first
    if not 3.0 <= samples <= n:
        raise ValueError(
            f"--window {window:g} s is {samples + 1:.4g} samples; it must be at least 4 samples "
            f"and at most the recording's {n} samples"
        )
    return min(round(samples) + 1, n)


def _alarm_events(table: pd.DataFrame, t: np.ndarray) -> list[dict[str, Any]]:
    events = []
    for name in ("fixed_alarm", "adaptive_alarm"):
        a = table[name].to_numpy()
        d = np.diff(np.concatenate(([False], a)).astype(np.int8))
        for k in np.flatnonzero(d != 0):
            events.append({"detector": name, "event": "on" if d[k] > 0 else "off", "time": t[k]})
    return events


def _metrics(table: pd.DataFrame, fault_active: np.ndarray | None, dt: float) -> Any:
    from detectors import detection_metrics

    if fault_active is None:
        return None
    rows = []
    for name in ("fixed_alarm", "adaptive_alarm"):
        m = detection_metrics(table[name].to_numpy(), fault_active, dt=dt)
        f = m.faults.copy()
        f.insert(0, "detector", name)
        f["false_alarms"] = m.false_alarms
        rows.append(f)
    return pd.concat(rows, ignore_index=True)


def detect_recording(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    columns: Mapping[str, str] | None = None,
    fs: float | None = None,
    force: bool = False,
    window: float = 1.2,
    mode: str = "sliding",
    threshold: float | None = None,
    delta: float = 50.0,
    h: float = 90.0,
    gamma0: float = 30.0,
    h1: float | None = None,
    h2: float | None = None,
    params: NHMSParameters | None = None,
    noise_std: float = 0.0963,
    calibrate: str | tuple[float, float] | None = None,
    arl0: float | None = None,
    calibrate_for: str = "both",
    seed: Any = 0,
    calibration_samples: float = DEFAULT_CALIBRATION_SAMPLES,
    calibration_refits: int = DEFAULT_CALIBRATION_REFITS,
) -> RecordingDetection:
    """Leakage residual of a recording through the fixed-threshold and adaptive GLRTs.

    Writes ``detection.csv`` / ``detection.parquet`` (per sample: time, residual, Eq. 40
    statistic, fixed-threshold alarm, Eq. 41 g, adaptive alarm), ``alarms.csv`` (alarm on/off
    times), ``metrics.csv`` (when the file has ``fault_active``), ``detection.png`` and
    ``summary.json``. A computed residual adds per-sample ``valid`` and ``validity_ratio``
    columns, its valid fraction and median validity ratio to ``summary.json``, and a
    :class:`LowValidityWarning` when fewer than half of the samples are valid. ``threshold``
    and ``h1`` may be ``inf`` (never alarm); in ``summary.json`` it is written ``"inf"`` (see
    :func:`validate_recording` for non-finite numbers in the outputs).

    Parameters
    ----------
    threshold, h1 : float, optional
        Fixed threshold of Eq. (40) (default 100) and rising threshold of Eq. (41) g
        (default 30); refused together with a calibration that sets them.
    calibrate : "START:END" or (start, end), optional
        Fault-free stretch ``start <= time < end`` (s of the recording's time column, at
        least 200 samples) on which the thresholds chosen by ``calibrate_for`` are calibrated
        (:func:`detectors.calibrate_threshold`) to in-control ARL0 ``arl0``; the detectors
        then run on the whole recording at those thresholds. ``h2`` defaults to half the
        calibrated ``h1``; ``h`` is kept, so an ARL0 that needs ``h1 > h`` is refused (raise
        ``h``). Adds ``calibration.csv``, ``calibration.txt`` and ``summary.json["calibration"]``
        (stretch, fitted AR model, each threshold with its ARL0 interval).
    arl0 : float, optional
        In-control average run length to calibrate to, s (with ``calibrate`` only).
    calibrate_for : {"both", "adaptive", "fixed"}
        Which thresholds are calibrated: h1 of the adaptive GLRT, the fixed threshold, or both.
    seed : int or SeedSequence
        Seed of the calibration's simulations (same seed, same thresholds).
    calibration_samples : float
        Simulated samples of each detector's calibration (``max_samples``); the bootstrap
        refits take a twentieth each.
    calibration_refits : int
        Bootstrap refits of the AR model for the ARL0 interval (0: simulation interval only).

    Returns
    -------
    RecordingDetection
        Its ``to_frame()`` is the per-sample table, ``calibration`` the calibration (or None).
    """
    from ._output import check_output_dir

    check_output_dir(out, force, inputs=[path])
    stretch = check_calibration_request(calibrate, arl0, calibrate_for, threshold, h1)
    rec = read_for_residual(Path(path), dict(columns or {}), fs)
    w = _window_samples(window, rec.dt, rec.t.size)
    arl0_s = None if stretch is None else check_arl0(arl0, rec.dt)
    # after the checks of the file and the options: the detectors load numba (~0.4 s)
    from detectors import AdaptiveGLRT, WindowedGLRT

    comp = residual_of(rec, params or NHMSParameters.with_base_leakage(), noise_std)
    comp.warn_if_low()
    x = comp.values
    cal: RecordingCalibration | None = None
    if stretch is not None and arl0_s is not None:
        chosen: dict[str, Any] = {}
        if calibrate_for in ("both", "fixed"):
            chosen["fixed_alarm"] = WindowedGLRT(w, mode=mode, threshold=DEFAULT_THRESHOLD)
        if calibrate_for in ("both", "adaptive"):
            chosen["adaptive_alarm"] = AdaptiveGLRT(delta, h, gamma0, DEFAULT_H1, h2, w, mode=mode)
        cal = calibrate_recording(
            rec.t, rec.dt, x, stretch, arl0_s, chosen, fault_active=rec.fault_active, seed=seed,
            max_samples=calibration_samples, n_boot=calibration_refits,
        )  # fmt: skip
    thr = DEFAULT_THRESHOLD if threshold is None else threshold
    hh1 = DEFAULT_H1 if h1 is None else h1
    if cal is not None:
        thr, hh1 = cal.threshold("fixed_alarm", thr), cal.threshold("adaptive_alarm", hh1)
    det = AdaptiveGLRT(delta, h, gamma0, hh1, h2, window=w, mode=mode)
    hh2 = hh1 / 2.0 if h2 is None else h2
    res, glrt = det.run_with_glrt(x)
    t = rec.t
    table = pd.DataFrame(
        {
            "time": t,
            "residual": x,
            "glrt": glrt,
            "fixed_alarm": glrt > thr,
            "g": res.statistic,
            "adaptive_alarm": res.alarm,
        }
    )
    if comp.valid is not None:
        table["valid"] = comp.valid
        table["validity_ratio"] = comp.validity_ratio
    summary: dict[str, Any] = {
        "file": str(rec.path),
        "samples": int(x.size),
        "dt": rec.dt,
        "window_samples": w,
        "mode": mode,
        "threshold": thr,
        "h1": hh1,
        "h2": hh2,
        **comp.summary(),
    }
    v = comp.summary()
    result = RecordingDetection(
        table,
        thr,
        hh1,
        hh2,
        v["valid_fraction"],
        v["median_validity_ratio"],
        Path(out),
        _metrics(table, rec.fault_active, rec.dt),
        cal,
    )
    _write(out, force, path, rec, result, summary)
    return result


def _write(
    out: Any, force: bool, path: Any, rec: Any, res: RecordingDetection, summary: dict[str, Any]
) -> None:
    from . import _plots
    from ._analysis import CaseResult

    table, t = res.table, rec.t
    x = table["residual"].to_numpy()
    fa = rec.fault_active if rec.fault_active is not None else np.zeros(x.size, bool)
    cr = CaseResult(
        {}, t - t[0], x, np.array([]), np.array([]), table["glrt"].to_numpy(),
        table["g"].to_numpy(), table["adaptive_alarm"].to_numpy(), fa,
    )  # fmt: skip
    events = _alarm_events(table, t)
    with output_dir(out, force, inputs=[path]) as tmp:
        table.to_csv(tmp / "detection.csv", index=False)
        table.to_parquet(tmp / "detection.parquet", index=False)
        pd.DataFrame(events, columns=["detector", "event", "time"]).to_csv(
            tmp / "alarms.csv", index=False
        )
        if res.metrics is not None:
            res.metrics.to_csv(tmp / "metrics.csv", index=False)
            res.metrics.to_parquet(tmp / "metrics.parquet", index=False)
            summary["metrics"] = res.metrics.to_dict(orient="records")
        summary["alarms"] = events
        if res.calibration is not None:
            summary["calibration"] = res.calibration.to_json()
            res.calibration.to_frame().to_csv(tmp / "calibration.csv", index=False)
            (tmp / "calibration.txt").write_text(res.calibration.summary() + "\n")
        name = rec.path.name
        _plots.fig9(cr, res.h1, res.h2, f"adaptive GLRT on {name}").savefig(
            tmp / "detection.png", dpi=110
        )
        _plots.fig8(cr, res.threshold, float(cr.t[-1]), f"Eq. (40) on {name}").savefig(
            tmp / "glrt.png", dpi=110
        )
        _plots.residual_figure(cr.t, x, fa, f"residual of {name}").savefig(
            tmp / "residual.png", dpi=110
        )
        write_json(tmp / "summary.json", summary)
