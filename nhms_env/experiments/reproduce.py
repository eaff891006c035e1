"""``nhms reproduce``: the paper's Sec. V-VI end to end, with an operating-point search.

The paper does not give the valve opening of its simulation (docs/MODEL.md#validity-ratio,
#eq40-windowing, #settling), and the
numbers depend on it strongly (the residual noise grows like ``Kq x_v / (2 sqrt(p - pL))``,
the leak-induced shift like ``Delta cL pL`` with a settling time set by the mechanical
compliance). :func:`reproduce` therefore runs a small grid of valve openings and both
windowing readings of Eq. (40), picks the pair closest to the paper (:func:`paper.score`),
and reports its numbers beside the paper's, the validity ratio there and the other reading.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._validate import integer
from ..residuals import leakage_residual
from ..simulator import simulate
from . import _shipped_calibrations
from ._experiment_calibration import CALIBRATION_SAMPLES, calibrated_experiment
from ._output import check_output_dir, output_dir
from ._report import ReportInputs
from ._report_files import write_outputs
from ._results import calibrated_results, experiment_row, results_json
from ._search import search_operating_point
from .paper import (
    ExperimentRig,
    experiment_case,
    holding_pressure,
)
from .scenarios import PAPER, REFERENCE_VALVE, plant_parameters

__all__ = [
    "DEFAULT_SET_POINTS",
    "DEFAULT_VALVES",
    "Reproduction",
    "reproduce",
]

#: Valve openings of the operating-point search, m.
DEFAULT_VALVES: tuple[float, ...] = (2e-4, 1e-3, 1.4e-3, 1.5e-3, 1.6e-3, 1.8e-3)
#: Set points of the experiment-like case, expressed as the holding load pressure, bar.
DEFAULT_SET_POINTS: tuple[float, ...] = (60.0,)
#: In-control ARL0 [s] the experiment-like case's calibrated threshold is calibrated to.
CALIBRATION_ARL0 = 3600.0

RESULT_KEYS = (
    "glrt_max",
    "glrt_argmax_time",
    "fixed_threshold_delay",
    "adaptive_detection_delay",
    "adaptive_reversion_time",
    "experiment_detection_delay",
    "experiment_reversion_time",
    "false_alarms",
)
#: The experiment-like case at the calibrated threshold, beside the paper's counterpart.
CALIBRATED_KEYS = {
    "experiment_calibrated_false_alarms": "false_alarms",
    "experiment_calibrated_detection_delay": "experiment_detection_delay",
    "experiment_calibrated_reversion_time": "experiment_reversion_time",
}


@dataclass(frozen=True)
class Reproduction:
    """What :func:`reproduce` computed.

    Attributes
    ----------
    results : dict
        The content of ``results.json``.
    search : pandas.DataFrame
        One row per (valve opening, reading, seed) of the operating-point search.
    out : pathlib.Path or None
        Where the files were written.
    elapsed : float
        Wall time, s.
    """

    results: dict[str, Any]
    search: pd.DataFrame
    out: Path | None
    elapsed: float

    def summary(self) -> str:
        """The operating point and each of :data:`RESULT_KEYS` beside the paper's value."""
        res = self.results
        op = res["operating_point"]
        lines = [
            f"operating point x_v = {op['valve_opening_m'] * 1e3:g} mm ({op['eq40_reading']} "
            f"window), validity ratio {op['validity_ratio']:.3g}"
        ]
        for k in RESULT_KEYS:
            v = res[k]
            shown = f"{v:.4g}" if isinstance(v, float) else str(v)
            lines.append(f"  {k:28s} {shown:>10}   (paper {res['paper'][k]})")
        for k, paper_key in CALIBRATED_KEYS.items():
            if k in res:
                v = res[k]
                shown = f"{v:.4g}" if isinstance(v, float) else str(v)
                lines.append(f"  {k:37s} {shown:>10}   (paper {res['paper'][paper_key]})")
        return "\n".join(lines)


def _cache_dir(cache: Any) -> Path | None:
    from ._experiment_cache import default_cache_dir

    if cache is True:
        return default_cache_dir()
    if cache is False or cache is None:
        return None
    if isinstance(cache, str | os.PathLike):
        return Path(cache)
    raise ValueError(f"calibration_cache must be True, False or a directory, got {cache!r}")


def _check_grid(valves: Sequence[float], set_points: Sequence[float]) -> tuple[list, list]:
    vals = [float(v) for v in valves]
    if not vals or any(not (0.0 < v <= 1e-2) for v in vals):
        raise ValueError(f"valves must be valve openings in (0, 1e-2] m, got {list(valves)}")
    sps = [float(p) for p in set_points]
    if any(not (0.0 < p < PAPER.supply) for p in sps):
        raise ValueError(f"set_points must be load pressures in (0, {PAPER.supply}) bar, got {sps}")
    return vals, sps


def _validation_reports(best_xv: float, seed: int, duration: float) -> dict[str, Any]:
    import validation

    prm = plant_parameters()
    reports: dict[str, Any] = {}
    for label, xv in (("chosen", best_xv), ("reference", REFERENCE_VALVE)):
        tr = simulate(
            duration, dt=PAPER.dt, valve=xv, supply=PAPER.supply, params=prm, noise=PAPER.noise,
            seed=seed + 1000,
        )  # fmt: skip
        vr = leakage_residual(tr.y2, tr.u1, tr.u2, prm, noise_std=PAPER.pressure_std)
        reports[label] = (
            xv,
            vr,
            validation.validate_residual(
                vr.values, 1.0 / PAPER.dt, name=f"leakage residual, x_v = {xv * 1e3:g} mm"
            ),
        )
    return reports


def reproduce(
    out: str | os.PathLike[str] | None,
    *,
    force: bool = False,
    seed: int = 0,
    search_seeds: int = 3,
    valves: Sequence[float] = DEFAULT_VALVES,
    set_points: Sequence[float] = DEFAULT_SET_POINTS,
    validation_duration: float = 100.0,
    experiment_seeds: int = 6,
    rig: ExperimentRig | None = None,
    progress: bool = True,
    calibration_arl0: float = CALIBRATION_ARL0,
    calibration_stretch: float = 10.0,
    calibration_samples: float = CALIBRATION_SAMPLES,
    calibration_refits: int = 0,
    calibration_cache: bool | str | os.PathLike[str] = True,
) -> Reproduction:
    """Reproduce the paper's simulated and experiment-like cases and write the report.

    Parameters
    ----------
    out : path or None
        Output directory (figures, ``REPORT.md``, ``results.json``, ``search.csv``); None
        computes without writing.
    force : bool
        Replace an existing non-empty ``out``.
    seed : int
        Master seed; the search uses seeds ``seed .. seed + search_seeds - 1`` and the headline
        numbers are those of ``seed``.
    search_seeds : int
        Runs per grid point (>= 2, so that a seed-to-seed spread can be reported).
    valves : sequence of float
        Valve openings of the search, m.
    set_points : sequence of float
        Extra holding load pressures of the experiment-like case, bar (a sensitivity check;
        the headline set point is the one the chosen valve opening holds).
    validation_duration : float
        Length of the fault-free record validated for Figs. 3-5, s (the paper: 100 s).
    experiment_seeds : int
        Rigs (seeds ``seed ..``) of the experiment-like case; its spread is reported.
    rig : ExperimentRig, optional
        Plant/model mismatch, noise and settling of the experiment-like case.
    progress : bool
        Show a tqdm progress bar on stderr.
    calibration_arl0 : float
        In-control ARL0 [s] of the experiment-like case's calibrated threshold.
    calibration_stretch : float
        Its calibration stretch, the first seconds of each rig's analysed record, s.
    calibration_samples, calibration_refits : float, int
        Simulated samples per rig (default 1.3e6, in runs of 54 016 samples; at least 20
        runs) and bootstrap refits of :func:`detectors.calibrate_threshold` (each refit
        simulates at least about 1.3e6 samples at this window; 0 reports the simulation
        interval only).
    calibration_cache : bool or path
        Directory of the calibration cache, or True for the default
        (:func:`~nhms_env.experiments._experiment_cache.default_cache_dir`: ``$NHMS_CACHE_DIR``,
        else the user's cache directory; the default run's calibrations shipped with the
        package are read too, :mod:`._shipped_calibrations`), or False to simulate every
        calibration. ``results.json["calibration_cache_hits"]`` says how many were read.
    """
    from . import _reproduce_warmup

    start = time.perf_counter()
    if out is not None:
        check_output_dir(out, force)
    seed = integer("seed", seed, 0)
    search_seeds = integer("search_seeds", search_seeds, 2)
    experiment_seeds = integer("experiment_seeds", experiment_seeds, 2)
    vals, sps = _check_grid(valves, set_points)
    cache_dir = _cache_dir(calibration_cache)
    # the analysis' kernels compile (or load) in a second process while this one simulates
    warmup = _reproduce_warmup.start()
    try:
        return _run(
            out, force, seed, search_seeds, vals, sps, validation_duration, experiment_seeds,
            rig, progress, calibration_arl0, calibration_stretch, calibration_samples,
            calibration_refits, calibration_cache, cache_dir, start,
        )  # fmt: skip
    finally:
        _reproduce_warmup.stop(warmup)


def _run(
    out: str | os.PathLike[str] | None, force: bool, seed: int, search_seeds: int,
    vals: list[float], sps: list[float], validation_duration: float, experiment_seeds: int,
    rig: ExperimentRig | None, progress: bool, calibration_arl0: float,
    calibration_stretch: float, calibration_samples: float, calibration_refits: int,
    calibration_cache: Any, cache_dir: Path | None, start: float,
) -> Reproduction:  # fmt: skip
    """:func:`reproduce` once its arguments are checked."""
    from tqdm.auto import tqdm

    seeds = list(range(seed, seed + search_seeds))
    bar = tqdm(total=len(vals) + 4, desc="reproduce", unit="step", disable=not progress)
    sr = search_operating_point(vals, seeds, bar)

    bar.set_postfix_str("experiment-like case (PI position hold)")
    # The experiment shares the simulated case's operating point (docs/MODEL.md#base-leakage:
    # 0.9 L/min of base leakage at about 80 bar) and its Eq. (40) reading; the other set points
    # are a sensitivity check, never chosen by closeness to the paper.
    exp_sp = [holding_pressure(sr.best_xv), *sps]
    exp = experiment_case(
        exp_sp, list(range(seed, seed + experiment_seeds)), rig=rig, mode=sr.best_mode
    )
    exp_rows = [experiment_row(e) for e in exp]
    ebest = exp[0]
    bar.update(1)

    bar.set_postfix_str(f"calibrated threshold (ARL0 = {calibration_arl0:g} s)")
    headline = [e for e in exp if e.set_point == ebest.set_point]
    cal = calibrated_experiment(
        headline, mode=sr.best_mode, arl0=calibration_arl0, stretch=calibration_stretch,
        seed=seed, max_samples=calibration_samples, n_boot=calibration_refits,
        cache=cache_dir, shipped=_shipped_calibrations.load if calibration_cache is True else None,
    )  # fmt: skip
    calibrated = calibrated_results(cal, calibration_stretch, calibration_arl0)
    bar.update(1)

    bar.set_postfix_str("residual validation (Figs. 3-5)")
    reports = _validation_reports(sr.best_xv, seeds[0], validation_duration)
    bar.update(1)

    results = results_json(sr, ebest, exp_rows, reports, seeds, rig)
    results.update(calibrated["keys"])
    results["experiment"]["calibrated"] = calibrated["detail"]
    results["experiment"]["fault_free_s"] = float(
        np.count_nonzero(ebest.t < PAPER.exp_fault_start) * PAPER.dt
    )

    bar.set_postfix_str("figures and report")
    results["calibration_cache_hits"] = int(sum(c.cached for c in cal))
    results["elapsed_s_before_writing"] = time.perf_counter() - start
    if out is not None:
        inputs = ReportInputs(
            results, sr.table, sr.head, sr.other, ebest, cal, reports, sr.best_mode,
            sr.other_mode,
        )  # fmt: skip
        with output_dir(out, force) as tmp:
            write_outputs(tmp, inputs)
    bar.update(1)
    bar.close()
    elapsed = time.perf_counter() - start
    return Reproduction(results, sr.table, None if out is None else Path(out), elapsed)
