"""The numbers of ``results.json`` (:func:`~nhms_env.experiments.reproduce`), assembled from
the runs; nothing here is typed in."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .paper import ExperimentRig, validity_ratio
from .scenarios import PAPER, PAPER_VALUES, plant_parameters

if TYPE_CHECKING:
    from ._analysis import CaseResult
    from ._experiment import ExperimentRun
    from ._experiment_calibration import CalibratedRun
    from ._search import OperatingPointSearch

__all__ = ["calibrated_results", "experiment_row", "results_json"]


def experiment_row(e: ExperimentRun) -> dict[str, Any]:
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


def calibrated_results(cal: list[CalibratedRun], stretch: float, arl0: float) -> dict[str, Any]:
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


def results_json(
    sr: OperatingPointSearch,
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
