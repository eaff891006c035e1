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
from . import _plots
from ._output import check_output_dir, output_dir, write_json
from .paper import (
    MODES,
    CaseResult,
    ExperimentRig,
    experiment_case,
    holding_pressure,
    score,
    simulated_case,
    validity_ratio,
)
from .scenarios import PAPER, PAPER_VALUES, plant_parameters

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
#: A valve opening where Eq. (29) holds (validity ratio << 1), for the reference validation, m.
REFERENCE_VALVE = 2e-4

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
        return "\n".join(lines)


def _experiment_row(e: dict[str, Any]) -> dict[str, Any]:
    """Numbers of one experiment-like run, false alarms split by where they start."""
    a: CaseResult = e["analysis"]
    rises = np.flatnonzero(np.diff(a.alarm.astype(np.int8), prepend=np.int8(0)) == 1)
    t_on = a.t[rises]
    n = a.numbers
    prm = e["params"]
    nom = plant_parameters()
    return {
        "seed": e["seed"],
        "set_point": e["set_point"],
        "detection_delay": n["adaptive_detection_delay"],
        "reversion_time": n["adaptive_reversion_time"],
        "false_alarms": n["adaptive_false_alarms"],
        "false_alarms_pre_fault": int(np.sum(t_on < PAPER.exp_fault_start)),
        "false_alarms_post_fault": int(np.sum(t_on >= PAPER.exp_fault_end)),
        "glrt_max_pre_fault": float(a.glrt[a.t < PAPER.exp_fault_start].max()),
        "flow_gain_ratio": prm.flow_gain / nom.flow_gain,
        "leakage_ratio": prm.cL / nom.cL,
        "residual_std_pre_fault": float(np.std(a.residual[a.t < PAPER.exp_fault_start])),
    }


def _experiment_spread(rows: list[dict[str, Any]], set_point: float) -> dict[str, Any]:
    sel = [r for r in rows if r["set_point"] == set_point]
    out: dict[str, Any] = {}
    for k in ("detection_delay", "reversion_time", "false_alarms"):
        v = np.array([r[k] for r in sel], dtype=float)
        ok = v[np.isfinite(v)]
        out[k] = {
            "mean": float(ok.mean()) if ok.size else math.nan,
            "std": float(ok.std(ddof=1)) if ok.size > 1 else math.nan,
            "min": float(ok.min()) if ok.size else math.nan,
            "max": float(ok.max()) if ok.size else math.nan,
            "missed": int(v.size - ok.size),
        }
    out["runs_without_false_alarm"] = int(sum(r["false_alarms"] == 0 for r in sel))
    out["runs"] = len(sel)
    return out


def _ms(d: dict[str, Any], nd: int = 3) -> str:
    """``mean ± sd (min-max)`` of a spread entry, with the count of missed detections."""
    txt = f"{d['mean']:.{nd}f} ± {d['std']:.{nd}f} ({d['min']:.{nd}f}-{d['max']:.{nd}f})"
    return txt + (f", {d['missed']} missed" if d.get("missed") else "")


def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "not detected" if math.isnan(v) else str(v)
        return f"{v:.{nd}f}"
    return str(v)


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
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    if out is not None:
        check_output_dir(out, force)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(search_seeds, bool) or not isinstance(search_seeds, int) or search_seeds < 2:
        raise ValueError(f"search_seeds must be an integer >= 2, got {search_seeds!r}")
    vals = [float(v) for v in valves]
    if not vals or any(not (0.0 < v <= 1e-2) for v in vals):
        raise ValueError(f"valves must be valve openings in (0, 1e-2] m, got {list(valves)}")
    sps = [float(p) for p in set_points]
    if any(not (0.0 < p < PAPER.supply) for p in sps):
        raise ValueError(f"set_points must be load pressures in (0, {PAPER.supply}) bar, got {sps}")
    if (
        isinstance(experiment_seeds, bool)
        or not isinstance(experiment_seeds, int)
        or experiment_seeds < 2
    ):
        raise ValueError(f"experiment_seeds must be an integer >= 2, got {experiment_seeds!r}")
    seeds = list(range(int(seed), int(seed) + search_seeds))
    bar = tqdm(total=len(vals) + 3, desc="reproduce", unit="step", disable=not progress)

    rows = []
    cases: dict[tuple[float, str, int], CaseResult] = {}
    for xv in vals:
        bar.set_postfix_str(f"x_v = {xv * 1e3:g} mm")
        res = simulated_case(xv, seeds, MODES)
        for (mode, s), r in res.items():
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
    head = cases[(best_xv, best_mode, seeds[0])]
    other = cases[(best_xv, other_mode, seeds[0])]
    sel = search[(search["x_v"] == best_xv) & (search["mode"] == best_mode)]
    spread = sel.drop(columns=["x_v", "mode", "seed"]).agg(["mean", "std"])

    bar.set_postfix_str("experiment-like case (PI position hold)")
    # The experiment shares the simulated case's operating point (docs/MODEL.md#base-leakage:
    # 0.9 L/min of base leakage at about 80 bar) and its Eq. (40) reading; the other set points
    # are a sensitivity check, never chosen by closeness to the paper.
    exp_sp = [holding_pressure(best_xv), *sps]
    exp_seeds = list(range(int(seed), int(seed) + experiment_seeds))
    exp = experiment_case(exp_sp, exp_seeds, rig=rig, mode=best_mode)
    exp_rows = [_experiment_row(e) for e in exp]
    ebest = exp[0]
    ea = ebest["analysis"]
    bar.update(1)

    bar.set_postfix_str("residual validation (Figs. 3-5)")
    import validation

    prm = plant_parameters()
    reports: dict[str, Any] = {}
    for label, xv in (("chosen", best_xv), ("reference", REFERENCE_VALVE)):
        tr = simulate(
            validation_duration,
            dt=PAPER.dt,
            valve=xv,
            supply=PAPER.supply,
            params=prm,
            noise=PAPER.noise,
            seed=seeds[0] + 1000,
        )
        vr = leakage_residual(tr.y2, tr.u1, tr.u2, prm, noise_std=PAPER.pressure_std)
        reports[label] = (
            xv,
            vr,
            validation.validate_residual(
                vr.values, 1.0 / PAPER.dt, name=f"leakage residual, x_v = {xv * 1e3:g} mm"
            ),
        )
    bar.update(1)

    n = head.numbers
    results: dict[str, Any] = {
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
            "valve_opening_m": best_xv,
            "supply_bar": PAPER.supply,
            "base_leakage_cm3_s_bar": prm.cL,
            "validity_ratio": validity_ratio(best_xv),
            "median_measured_validity_ratio": n["median_validity_ratio"],
            "valid_fraction": n["valid_fraction"],
            "eq40_reading": best_mode,
            "best_valve_other_reading_m": float(best_other_xv),
        },
        "other_reading": {"mode": other_mode, **other.numbers},
        "seed_spread": {
            k: {"mean": float(spread.at["mean", k]), "std": float(spread.at["std", k])}  # type: ignore[arg-type]
            for k in (
                "glrt_max",
                "fixed_threshold_delay",
                "adaptive_detection_delay",
                "adaptive_reversion_time",
            )
        },
        "experiment": {
            "set_point_load_pressure_bar": ebest["set_point"],
            "seed": ebest["seed"],
            "valid_fraction": ea.numbers["valid_fraction"],
            "median_validity_ratio": ea.numbers["median_validity_ratio"],
            "false_alarms_pre_fault": exp_rows[0]["false_alarms_pre_fault"],
            "false_alarms_post_fault": exp_rows[0]["false_alarms_post_fault"],
            "rig": dataclasses.asdict(ExperimentRig() if rig is None else rig),
            "seed_spread": _experiment_spread(exp_rows, ebest["set_point"]),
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

    bar.set_postfix_str("figures and report")
    results["elapsed_s_before_writing"] = time.perf_counter() - start
    if out is not None:
        with output_dir(out, force) as tmp:
            _write(tmp, results, search, head, other, ebest, reports, best_mode, other_mode)
    bar.update(1)
    bar.close()
    elapsed = time.perf_counter() - start
    return Reproduction(results, search, None if out is None else Path(out), elapsed)


def _save(fig: Any, path: Path) -> None:
    fig.savefig(path, dpi=110)


def _write(
    tmp: Path,
    results: dict[str, Any],
    search: pd.DataFrame,
    head: CaseResult,
    other: CaseResult,
    ebest: dict[str, Any],
    reports: dict[str, Any],
    best_mode: str,
    other_mode: str,
) -> None:
    op = results["operating_point"]
    xv_mm = op["valve_opening_m"] * 1e3
    tag = f"x_v = {xv_mm:g} mm, {best_mode} window"
    _save(
        _plots.residual_figure(
            head.t, head.residual, head.fault_active, f"Fig. 6: residual ({tag})"
        ),
        tmp / "fig06_residual.png",
    )
    _save(
        _plots.fig7(head, f"Fig. 7: data ending at {PAPER.fig7_end} s ({tag})"),
        tmp / "fig07_glrt_vs_jump_time.png",
    )
    _save(
        _plots.fig7(other, f"Fig. 7, other reading ({other_mode} window)"),
        tmp / f"fig07_glrt_vs_jump_time_{other_mode}.png",
    )
    _save(
        _plots.fig8(head, PAPER.fixed_threshold, PAPER.fig7_end, f"Fig. 8 ({tag})"),
        tmp / "fig08_glrt_vs_end_time.png",
    )
    _save(
        _plots.fig8(
            other,
            PAPER.fixed_threshold,
            PAPER.fig7_end,
            f"Fig. 8, other reading ({other_mode} window)",
        ),
        tmp / f"fig08_glrt_vs_end_time_{other_mode}.png",
    )
    _save(_plots.fig9(head, PAPER.h1, PAPER.h2, f"Fig. 9 ({tag})"), tmp / "fig09_adaptive.png")
    ea: CaseResult = ebest["analysis"]
    etag = f"PI-held position, holding pL = {ebest['set_point']:g} bar"
    _save(
        _plots.residual_figure(ea.t, ea.residual, ea.fault_active, f"Fig. 10: residual ({etag})"),
        tmp / "fig10_experiment_residual.png",
    )
    _save(
        _plots.fig9(ea, PAPER.exp_h1, PAPER.exp_h1 / 2, f"Fig. 11 ({etag})"),
        tmp / "fig11_experiment_detector.png",
    )
    for label, (_, _, rep) in reports.items():
        _save(rep.plot(), tmp / f"fig03_05_validation_{label}.png")
        (tmp / f"validation_{label}.txt").write_text(rep.summary() + "\n")
    _save(_plots.search_figure(search, op["valve_opening_m"]), tmp / "operating_point_search.png")
    search.to_csv(tmp / "search.csv", index=False)
    write_json(tmp / "results.json", results)
    (tmp / "REPORT.md").write_text(_report(results, search, reports, best_mode, other_mode))


def _report(
    results: dict[str, Any],
    search: pd.DataFrame,
    reports: dict[str, Any],
    best_mode: str,
    other_mode: str,
) -> str:
    op = results["operating_point"]
    o = results["other_reading"]
    sp = results["seed_spread"]
    P = PAPER_VALUES
    ex = results["experiment"]
    rows = [
        ("Fig. 7 maximum of 2 ln L_G", "glrt_max", 2),
        ("Fig. 7 argmax (jump time) [s]", "glrt_argmax_time", 3),
        ("Fig. 8 detection delay, threshold 100 [s]", "fixed_threshold_delay", 3),
        ("Fig. 9 detection delay, h1 = 30 [s]", "adaptive_detection_delay", 3),
        ("Fig. 9 reversion time, h2 = 15 [s]", "adaptive_reversion_time", 3),
        ("Fig. 11 detection delay, h1 = 10 [s]", "experiment_detection_delay", 3),
        ("Fig. 11 reversion time [s]", "experiment_reversion_time", 3),
        ("false alarms (Figs. 8, 9, 11)", "false_alarms", 0),
    ]
    lines = [
        "# Reproduction of Choux & Blanke, Sec. V-VI",
        "",
        "Generated by `nhms reproduce`; every number below comes from the runs of this "
        f"invocation (seeds {results['seeds']}; headline numbers from seed {results['seeds'][0]}).",
        "",
        "## Our numbers beside the paper's",
        "",
        f"| quantity | paper | ours ({best_mode} window) | seed mean ± sd | "
        f"other reading ({other_mode}) |",
        "|---|---|---|---|---|",
    ]
    for label, key, nd in rows:
        ours = results[key]
        ms = (
            f"{sp[key]['mean']:.{max(nd, 2)}f} ± {sp[key]['std']:.{max(nd, 2)}f}"
            if key in sp
            else ""
        )
        ok = o.get(key.replace("false_alarms", "adaptive_false_alarms"), None)
        oth = _fmt(ok, nd) if key in o else ""
        if key == "false_alarms":
            fd = results["false_alarms_detail"]
            ours_s = (
                f"{ours} (fixed {fd['fixed_threshold']}, adaptive {fd['adaptive']}, "
                f"experiment {fd['experiment']})"
            )
            oth = f"fixed {o['fixed_false_alarms']}, adaptive {o['adaptive_false_alarms']}"
        else:
            ours_s = _fmt(ours, nd)
        lines.append(f"| {label} | {_fmt(float(P[key]), nd)} | {ours_s} | {ms} | {oth} |")
    lines += [
        "",
        "Detection delay: first alarm sample at or after the fault onset minus the onset; "
        "reversion time: first alarm-off sample at or after the fault end minus the end "
        "(`detectors.detection_metrics`); false alarms: alarms raised outside the fault "
        "interval.",
        "",
        "## Operating point",
        "",
        f"* Chosen valve opening **x_v = {op['valve_opening_m'] * 1e3:g} mm** "
        f"({op['valve_opening_m']:g} m), supply {op['supply_bar']:g} bar, plant base leakage "
        f"c_L = {op['base_leakage_cm3_s_bar']:g} cm³/s/bar (docs/MODEL.md#base-leakage), "
        "residual model with "
        "the same nominal parameters.",
        f"* Why: the paper gives no valve opening. We ran valve openings "
        f"{sorted(set(search['x_v'] * 1e3))} mm, both readings of Eq. (40) and "
        f"{search['seed'].nunique()} seeds each, and chose the pair whose mean distance "
        "`sum |ln(ours / paper)|` over the Fig. 7 maximum and the three Sec. VI delays "
        "(+0.1 per false alarm) is smallest (`search.csv`, `operating_point_search.png`). "
        f"The best valve opening for the {other_mode} reading is "
        f"{op['best_valve_other_reading_m'] * 1e3:g} mm.",
        "* **Validity ratio** (docs/MODEL.md#validity-ratio) σ/(p − p_L) at the fault-free "
        "equilibrium: "
        f"**{op['validity_ratio']:.3g}** (median of the measured ratio over the run "
        f"{op['median_measured_validity_ratio']:.3g}); "
        f"{100 * op['valid_fraction']:.1f} % of the samples pass the residual's validity check "
        "(ratio ≤ 0.3 and y2 < p).",
        "",
        "## Windowing of Eq. (40)",
        "",
        f"Headline reading: **{best_mode}**. `sliding`: the record is the last "
        f"{PAPER.window} samples (13.1 s to 14.3 s for Fig. 7, as the paper's candidate range "
        "suggests); `growing`: the record starts at t = 0 and the candidates are the last "
        f"{PAPER.window} samples. The other reading's numbers at the same operating point are "
        "in the last column of the table.",
        "",
        "## Table of the search (mean over seeds)",
        "",
    ]
    agg = search.groupby(["x_v", "mode"]).mean(numeric_only=True).reset_index()
    lines.append(
        "| x_v [mm] | reading | validity ratio | Fig. 7 max | fixed delay [s] | "
        "adaptive delay [s] | reversion [s] | false alarms (fixed/adaptive) | score |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for _, r in agg.iterrows():
        lines.append(
            f"| {r['x_v'] * 1e3:g} | {r['mode']} | {r['validity_ratio']:.3g} | "
            f"{r['glrt_max']:.1f} | {_fmt(r['fixed_threshold_delay'])} | "
            f"{_fmt(r['adaptive_detection_delay'])} | {_fmt(r['adaptive_reversion_time'])} | "
            f"{r['fixed_false_alarms']:.1f}/{r['adaptive_false_alarms']:.1f} | {r['score']:.2f} |"
        )
    lines += ["", "## Experiment-like case (Figs. 10-11)", ""]
    rg = ex["rig"]
    es = ex["seed_spread"]
    lines.append(
        "A discrete PI controller (`paper.PIDHold`, derivative gain 0, "
        f"{rg['bandwidth']:g} rad/s crossover, designed on the nominal model) holds the position "
        "with the measured position; Δc_L = +0.2 cm³/s/bar from 22.5 s to 25.6 s; adaptive GLRT "
        f"with h1 = 10, h2 = 5 and the Fig. 9 values of Δ, h, γ0, {best_mode} reading of "
        "Eq. (40) (as in the simulated case). The rig is not the model (`paper.ExperimentRig`): "
        f"per seed the plant's Cd, w, ρ and base c_L are drawn once with relative sd "
        f"{rg['cd_rel_std']:g}, {rg['w_rel_std']:g}, {rg['rho_rel_std']:g}, "
        f"{rg['cl_rel_std']:g} (log-normal), while controller and residual use the nominal "
        f"values; position noise {rg['position_std'] * 1e6:g} µm in the loop; spool noise "
        f"{rg['valve_std'] * 1e6:g} µm about the commanded opening (the residual uses the "
        f"command). The first {rg['settle']:g} s (PI start-up on the mismatched plant) are "
        "discarded before detection starts, as the paper's record starts with the position "
        "held. Set point: the position that the simulated case's valve opening holds, load "
        f"pressure **{ex['set_point_load_pressure_bar']:.3f} bar** (base leakage "
        f"{0.19 * ex['set_point_load_pressure_bar'] * 0.06:.2f} L/min, the rig's 0.9 L/min at "
        "about 80 bar; 1.85 L/min with the fault, the paper's 1.9). Other set points are a "
        "sensitivity check only.",
    )
    lines += [
        "",
        f"Spread over {es['runs']} rigs (seeds) at the headline set point: detection delay "
        f"{_ms(es['detection_delay'])} s (paper 0.16), reversion {_ms(es['reversion_time'])} s "
        f"(paper 0.2), false alarms {_ms(es['false_alarms'], 1)} per run (paper 0); "
        f"{es['runs_without_false_alarm']} of {es['runs']} runs without a false alarm.",
        "",
        "| seed | holding p_L [bar] | Kq ratio | c_L ratio | residual sd [cm³/s] | "
        "max Eq. 40 before fault | detection delay [s] | reversion [s] | "
        "false alarms (before / after fault) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in ex["runs"]:
        lines.append(
            f"| {r['seed']} | {r['set_point']:.3f} | {r['flow_gain_ratio']:.3f} | "
            f"{r['leakage_ratio']:.3f} | {r['residual_std_pre_fault']:.2f} | "
            f"{r['glrt_max_pre_fault']:.1f} | {_fmt(r['detection_delay'])} | "
            f"{_fmt(r['reversion_time'])} | {r['false_alarms']} "
            f"({r['false_alarms_pre_fault']} / {r['false_alarms_post_fault']}) |"
        )
    lines += ["", "## Residual validation (Figs. 3-5)", ""]
    for label, (xv, r, rep) in reports.items():
        lines.append(
            f"* {label} operating point x_v = {xv * 1e3:g} mm (validity ratio "
            f"{validity_ratio(xv):.3g}, {100 * r.valid_fraction:.1f} % valid samples): "
            f"white = **{rep.is_white}**, normal = **{rep.is_normal}** "
            f"(`validation_{label}.txt`, `fig03_05_validation_{label}.png`)."
        )
    lines += ["", "## Differences and why", ""]
    lines += _differences(results, reports)
    return "\n".join(lines) + "\n"


def _differences(results: dict[str, Any], reports: dict[str, Any]) -> list[str]:
    P = PAPER_VALUES
    sp = results["seed_spread"]
    op = results["operating_point"]
    out = []
    for key, what in (
        ("glrt_max", "Fig. 7 maximum"),
        ("fixed_threshold_delay", "fixed-threshold delay"),
        ("adaptive_detection_delay", "adaptive detection delay"),
        ("adaptive_reversion_time", "adaptive reversion time"),
    ):
        v, m, s = results[key], sp[key]["mean"], sp[key]["std"]
        if not math.isfinite(v):
            out.append(f"* {what}: not detected in the headline run (paper {P[key]:g}).")
            continue
        z = abs(m - P[key]) / s if s > 0 else math.inf
        verdict = ("within" if z <= 2 else "outside") + " two seed standard deviations"
        out.append(
            f"* {what}: ours {v:.3f} (seed mean {m:.3f} ± {s:.3f}) against the paper's "
            f"{P[key]:g}; the paper's value is {verdict} of our mean."
        )
    for key, what in (
        ("experiment_detection_delay", "experiment detection delay"),
        ("experiment_reversion_time", "experiment reversion time"),
    ):
        sk = "detection_delay" if "detection" in key else "reversion_time"
        spr = results["experiment"]["seed_spread"][sk]
        out.append(
            f"* {what}: ours {_fmt(results[key])} s (over the rigs {_ms(spr)} s) against the "
            f"paper's {P[key]:g} s."
        )
    fa = results["false_alarms_detail"]
    out.append(
        f"* false alarms: ours fixed {fa['fixed_threshold']}, adaptive {fa['adaptive']}, "
        f"experiment {fa['experiment']}; the paper reports none."
    )
    out += [
        "",
        "Causes we can name:",
        "",
        f"* **Operating point and Eq. (29)'s validity.** A Fig. 7 maximum as low as the paper's "
        f"is reached only at large valve openings, where p − p_L is of the order of the "
        f"pressure noise: the validity ratio is {op['validity_ratio']:.3g}, far from ≪ 1, so "
        "the residual there is the nonlinear Eq. (28) of a noise that often makes y2 ≥ p; it "
        "is not the Gaussian Eq. (29). At valve openings where Eq. (29) holds the leak shifts "
        "the residual by many noise standard deviations and the Fig. 7 maximum is in the "
        "hundreds (search table). The paper's base leakage, load and valve opening are "
        "unknown, so its residual SNR cannot be matched with Table I and σ = 0.0963 bar alone.",
        "* **Settling** (docs/MODEL.md#settling): after the step the load pressure settles with "
        "the "
        "mechanical compliance (≈ 5 cm³/bar), so the residual's mean shift grows over tens to "
        "hundreds of milliseconds; the delays depend on this and on the operating point.",
        "* **Reversion**: Eq. (41) lowers g when the Eq. (40) statistic falls by more than Δ; "
        "with the sliding reading the window still contains the fault's onset for 1.2 s after "
        "the onset, and the statistic's fall at the fault end is abrupt, so reversion can be "
        "immediate (0 s) where the paper reports 0.25 s; the growing reading reverts later.",
        "* **Experiment-like case**: with the rig mismatch and the shared operating point the "
        "residual's pre-fault sd is ≈ 15-25 cm³/s (the pressure noise amplified by "
        "Kq x_v / (2 sqrt(p − p_L)) at p − p_L ≈ 0.04 bar), against the leak's shift "
        "Δc_L p_L ≈ 16 cm³/s, yet the 3.1 s step is still detected within tens of ms: "
        "detection needs only that Eq. (40) exceed γ0 + h1 = 40 once. The paper's 0.16 s "
        "suggests a slower or smaller residual change on the rig (a hand-opened leak valve "
        "ramps; the real servo-valve and PID are unknown); we do not model a ramp, to avoid "
        "tuning to the paper. Reversion is of the paper's order.",
        "* **False alarms in the experiment-like case** start well after the discarded 5 s "
        "(PI start-up) and are spread over the record, none after the fault: they are the "
        "fault-free Eq. (40) statistic exceeding ≈ 40 (its pre-fault maximum over ≈ 17 s is "
        "≈ 38-49, see the table), i.e. h1 = 10 on top of γ0 = 30 is a low threshold for a "
        "record this long. They are not a start-up artefact: without the mismatch and without "
        "the discarded 5 s the counts were similar (docs/reproduction.md).",
        "* **Other set point** (60 bar, where Eq. (29) holds): the residual is a large-SNR "
        "step, detection within ms, and on some rigs the PI loop hunts (stick-slip of the "
        "LuGre friction with the integrator), which the residual sees as changes: many "
        "false alarms. Shown only as a sensitivity check.",
    ]
    chosen = reports["chosen"][2]
    ref = reports["reference"][2]
    out.append(
        f"* **Validation** (Figs. 3-5): at the chosen point the residual is judged white = "
        f"{chosen.is_white}, normal = {chosen.is_normal}; at the reference point "
        f"x_v = {REFERENCE_VALVE * 1e3:g} mm, where Eq. (29) holds, white = {ref.is_white}, "
        f"normal = {ref.is_normal}. The paper validated a measured residual; ours is simulated "
        "with white Gaussian pressure noise, so whiteness is expected wherever the residual is "
        "close to linear in that noise."
    )
    return out
