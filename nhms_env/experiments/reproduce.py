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

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..residuals import leakage_residual
from ..simulator import simulate
from ._experiment_calibration import CalibratedRun, calibrated_experiment
from ._output import check_output_dir, output_dir
from ._report import ReportInputs, write_outputs
from .paper import (
    MODES,
    CaseResult,
    ExperimentRig,
    ExperimentRun,
    experiment_case,
    holding_pressure,
    score,
    simulated_case,
    validity_ratio,
)
from .scenarios import PAPER, PAPER_VALUES, REFERENCE_VALVE, plant_parameters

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


def _experiment_row(e: ExperimentRun) -> dict[str, Any]:
    """Numbers of one experiment-like run, false alarms split by where they start."""
    a: CaseResult = e.analysis
    rises = np.flatnonzero(np.diff(a.alarm.astype(np.int8), prepend=np.int8(0)) == 1)
    t_on = a.t[rises]
    n = a.numbers
    nom = plant_parameters()
    return {
        "seed": e.seed,
        "set_point": e.set_point,
        "detection_delay": n["adaptive_detection_delay"],
        "reversion_time": n["adaptive_reversion_time"],
        "false_alarms": n["adaptive_false_alarms"],
        "false_alarms_pre_fault": int(np.sum(t_on < PAPER.exp_fault_start)),
        "false_alarms_post_fault": int(np.sum(t_on >= PAPER.exp_fault_end)),
        "glrt_max_pre_fault": float(a.glrt[a.t < PAPER.exp_fault_start].max()),
        "flow_gain_ratio": e.params.flow_gain / nom.flow_gain,
        "leakage_ratio": e.params.cL / nom.cL,
        "residual_std_pre_fault": float(np.std(a.residual[a.t < PAPER.exp_fault_start])),
    }


def _spread(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, sd, range and missed count of delays, reversions and false alarms over runs."""
    out: dict[str, Any] = {}
    for k in ("detection_delay", "reversion_time", "false_alarms"):
        v = np.array([r[k] for r in rows], dtype=float)
        ok = v[np.isfinite(v)]
        out[k] = {
            "mean": float(ok.mean()) if ok.size else math.nan,
            "std": float(ok.std(ddof=1)) if ok.size > 1 else math.nan,
            "min": float(ok.min()) if ok.size else math.nan,
            "max": float(ok.max()) if ok.size else math.nan,
            "missed": int(v.size - ok.size),
        }
    out["runs_without_false_alarm"] = int(sum(r["false_alarms"] == 0 for r in rows))
    out["runs"] = len(rows)
    return out


def _experiment_spread(rows: list[dict[str, Any]], set_point: float) -> dict[str, Any]:
    return _spread([r for r in rows if r["set_point"] == set_point])


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_grid(valves: Sequence[float], set_points: Sequence[float]) -> tuple[list, list]:
    vals = [float(v) for v in valves]
    if not vals or any(not (0.0 < v <= 1e-2) for v in vals):
        raise ValueError(f"valves must be valve openings in (0, 1e-2] m, got {list(valves)}")
    sps = [float(p) for p in set_points]
    if any(not (0.0 < p < PAPER.supply) for p in sps):
        raise ValueError(f"set_points must be load pressures in (0, {PAPER.supply}) bar, got {sps}")
    return vals, sps


@dataclass(frozen=True)
class _Search:
    """The operating-point search: its table, the chosen pair and the headline runs."""

    table: pd.DataFrame
    best_xv: float
    best_mode: str
    other_mode: str
    best_other_xv: float
    head: CaseResult
    other: CaseResult
    spread: pd.DataFrame


def _search(vals: list[float], seeds: list[int], bar: Any) -> _Search:
    rows = []
    cases: dict[tuple[float, str, int], CaseResult] = {}
    for xv in vals:
        bar.set_postfix_str(f"x_v = {xv * 1e3:g} mm")
        for (mode, s), r in simulated_case(xv, seeds, MODES).items():
            cases[(xv, mode, s)] = r
            rows.append(
                {"x_v": xv, "mode": mode, "seed": s, **r.numbers, "score": score(r.numbers)}
            )
        bar.update(1)
    search = pd.DataFrame(rows)
    search["validity_ratio"] = search["x_v"].map(lambda v: validity_ratio(v))
    agg = search.groupby(["x_v", "mode"])["score"].mean()
    best_key: Any = agg.idxmin()
    best_xv, best_mode = float(best_key[0]), str(best_key[1])
    other_mode = next(m for m in MODES if m != best_mode)
    best_other_xv: Any = agg.xs(other_mode, level="mode").idxmin()
    sel = search[(search["x_v"] == best_xv) & (search["mode"] == best_mode)]
    return _Search(
        search, best_xv, best_mode, other_mode, float(best_other_xv),
        cases[(best_xv, best_mode, seeds[0])], cases[(best_xv, other_mode, seeds[0])],
        sel.drop(columns=["x_v", "mode", "seed"]).agg(["mean", "std"]),
    )  # fmt: skip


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


def _calibrated_results(cal: list[CalibratedRun], stretch: float, arl0: float) -> dict[str, Any]:
    """``results.json``'s calibrated keys and the ``experiment["calibrated"]`` detail."""
    rows = [c.row() for c in cal]
    detail = {
        "arl0_s": arl0,
        "stretch_s": stretch,
        "false_alarms": int(sum(r["false_alarms"] for r in rows)),
        "fixed_false_alarms": int(sum(r["fixed_false_alarms"] for r in rows)),
        "seed_spread": _spread(rows),
        "runs": rows,
    }
    keys = {
        "experiment_calibrated_false_alarms": detail["false_alarms"],
        "experiment_calibrated_detection_delay": rows[0]["detection_delay"],
        "experiment_calibrated_reversion_time": rows[0]["reversion_time"],
    }
    return {"keys": keys, "detail": detail}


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
    calibration_samples: float = 3e6,
    calibration_refits: int = 0,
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
        Simulation budget per rig and bootstrap refits of :func:`detectors.calibrate_threshold`
        (refits need a budget of about 2e7 samples per rig at this window; 0 reports the
        simulation interval only).
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    if out is not None:
        check_output_dir(out, force)
    seed = _check_int(seed, "seed", 0)
    search_seeds = _check_int(search_seeds, "search_seeds", 2)
    experiment_seeds = _check_int(experiment_seeds, "experiment_seeds", 2)
    vals, sps = _check_grid(valves, set_points)
    seeds = list(range(seed, seed + search_seeds))
    bar = tqdm(total=len(vals) + 4, desc="reproduce", unit="step", disable=not progress)
    sr = _search(vals, seeds, bar)

    bar.set_postfix_str("experiment-like case (PI position hold)")
    # The experiment shares the simulated case's operating point (docs/MODEL.md#base-leakage:
    # 0.9 L/min of base leakage at about 80 bar) and its Eq. (40) reading; the other set points
    # are a sensitivity check, never chosen by closeness to the paper.
    exp_sp = [holding_pressure(sr.best_xv), *sps]
    exp = experiment_case(
        exp_sp, list(range(seed, seed + experiment_seeds)), rig=rig, mode=sr.best_mode
    )
    exp_rows = [_experiment_row(e) for e in exp]
    ebest = exp[0]
    bar.update(1)

    bar.set_postfix_str(f"calibrated threshold (ARL0 = {calibration_arl0:g} s)")
    headline = [e for e in exp if e.set_point == ebest.set_point]
    cal = calibrated_experiment(
        headline, mode=sr.best_mode, arl0=calibration_arl0, stretch=calibration_stretch,
        seed=seed, max_samples=calibration_samples, n_boot=calibration_refits,
    )  # fmt: skip
    calibrated = _calibrated_results(cal, calibration_stretch, calibration_arl0)
    bar.update(1)

    bar.set_postfix_str("residual validation (Figs. 3-5)")
    reports = _validation_reports(sr.best_xv, seeds[0], validation_duration)
    bar.update(1)

    results = _results(sr, ebest, exp_rows, reports, seeds, rig)
    results.update(calibrated["keys"])
    results["experiment"]["calibrated"] = calibrated["detail"]
    results["experiment"]["fault_free_s"] = float(
        np.count_nonzero(ebest.t < PAPER.exp_fault_start) * PAPER.dt
    )

    bar.set_postfix_str("figures and report")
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


def _results(
    sr: _Search,
    ebest: ExperimentRun,
    exp_rows: list[dict[str, Any]],
    reports: dict[str, Any],
    seeds: list[int],
    rig: ExperimentRig | None,
) -> dict[str, Any]:
    """``results.json`` apart from the calibrated case."""
    n = sr.head.numbers
    ea = ebest.analysis
    prm = plant_parameters()
    return {
        "glrt_max": n["glrt_max"],
        "glrt_argmax_time": n["glrt_argmax_time"],
        "fixed_threshold_delay": n["fixed_threshold_delay"],
        "adaptive_detection_delay": n["adaptive_detection_delay"],
        "adaptive_reversion_time": n["adaptive_reversion_time"],
        "experiment_detection_delay": ea.numbers["adaptive_detection_delay"],
        "experiment_reversion_time": ea.numbers["adaptive_reversion_time"],
        "false_alarms": int(
            n["fixed_false_alarms"]
            + n["adaptive_false_alarms"]
            + ea.numbers["adaptive_false_alarms"]
        ),
        "false_alarms_detail": {
            "fixed_threshold": n["fixed_false_alarms"],
            "adaptive": n["adaptive_false_alarms"],
            "experiment": ea.numbers["adaptive_false_alarms"],
        },
        "fixed_threshold_reversion": n["fixed_threshold_reversion"],
        "operating_point": {
            "valve_opening_m": sr.best_xv,
            "supply_bar": PAPER.supply,
            "base_leakage_cm3_s_bar": prm.cL,
            "validity_ratio": validity_ratio(sr.best_xv),
            "median_measured_validity_ratio": n["median_validity_ratio"],
            "valid_fraction": n["valid_fraction"],
            "eq40_reading": sr.best_mode,
            "best_valve_other_reading_m": sr.best_other_xv,
        },
        "other_reading": {"mode": sr.other_mode, **sr.other.numbers},
        "seed_spread": {
            k: {"mean": float(sr.spread.at["mean", k]), "std": float(sr.spread.at["std", k])}  # type: ignore[arg-type]
            for k in (
                "glrt_max",
                "fixed_threshold_delay",
                "adaptive_detection_delay",
                "adaptive_reversion_time",
            )
        },
        "experiment": {
            "set_point_load_pressure_bar": ebest.set_point,
            "seed": ebest.seed,
            "valid_fraction": ea.numbers["valid_fraction"],
            "median_validity_ratio": ea.numbers["median_validity_ratio"],
            "false_alarms_pre_fault": exp_rows[0]["false_alarms_pre_fault"],
            "false_alarms_post_fault": exp_rows[0]["false_alarms_post_fault"],
            "rig": dataclasses.asdict(ExperimentRig() if rig is None else rig),
            "seed_spread": _experiment_spread(exp_rows, ebest.set_point),
            "runs": exp_rows,
        },
        "validation": {
            label: {
                "x_v": xv,
                "white": rep.is_white,
                "normal": rep.is_normal,
                "valid_fraction": r.valid_fraction,
            }
            for label, (xv, r, rep) in reports.items()
        },
        "seeds": seeds,
        "paper": dict(PAPER_VALUES),
    }
