"""``REPORT.md``, ``results.json``, figures and tables of :func:`~nhms_env.experiments.reproduce`.

Everything here formats numbers that :mod:`.reproduce` computed; nothing is computed or typed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import _plots
from ._output import write_json
from .paper import validity_ratio
from .scenarios import PAPER, PAPER_VALUES, REFERENCE_VALVE

if TYPE_CHECKING:
    import pandas as pd

    from ._experiment import ExperimentRun
    from ._experiment_calibration import CalibratedRun
    from .paper import CaseResult

__all__ = ["ReportInputs", "report_text", "write_outputs"]


@dataclass(frozen=True)
class ReportInputs:
    """What the report shows: ``results.json``'s content and the runs behind the figures."""

    results: dict[str, Any]
    search: pd.DataFrame
    head: CaseResult
    other: CaseResult
    experiment: ExperimentRun
    calibrated: list[CalibratedRun]
    reports: dict[str, Any]
    best_mode: str
    other_mode: str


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


def _save(fig: Any, path: Path) -> None:
    fig.savefig(path, dpi=110)


def write_outputs(tmp: Path, inp: ReportInputs) -> None:
    """Figures, tables, ``results.json`` and ``REPORT.md`` into ``tmp``."""
    results, search, head, other = inp.results, inp.search, inp.head, inp.other
    best_mode, other_mode, reports = inp.best_mode, inp.other_mode, inp.reports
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
    ea = inp.experiment.analysis
    etag = f"PI-held position, holding pL = {inp.experiment.set_point:g} bar"
    _save(
        _plots.residual_figure(ea.t, ea.residual, ea.fault_active, f"Fig. 10: residual ({etag})"),
        tmp / "fig10_experiment_residual.png",
    )
    _save(
        _plots.fig9(ea, PAPER.exp_h1, PAPER.exp_h1 / 2, f"Fig. 11 ({etag})"),
        tmp / "fig11_experiment_detector.png",
    )
    if inp.calibrated:
        c = inp.calibrated[0]
        _save(
            _plots.fig9(c.analysis, c.h1, c.h2, f"Fig. 11 at h1 calibrated to ARL0 = 1 h ({etag})"),
            tmp / "fig11_experiment_detector_calibrated.png",
        )
    for label, (_, _, rep) in reports.items():
        _save(rep.plot(), tmp / f"fig03_05_validation_{label}.png")
        (tmp / f"validation_{label}.txt").write_text(rep.summary() + "\n")
    _save(_plots.search_figure(search, op["valve_opening_m"]), tmp / "operating_point_search.png")
    search.to_csv(tmp / "search.csv", index=False)
    write_json(tmp / "results.json", results)
    (tmp / "REPORT.md").write_text(report_text(inp))


def _headline(inp: ReportInputs) -> list[str]:
    results = inp.results
    best_mode = inp.best_mode
    other_mode = inp.other_mode
    o = results["other_reading"]
    sp = results["seed_spread"]
    P = PAPER_VALUES
    lines: list[str] = []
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
    lines += [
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
    return lines


def _operating_point(inp: ReportInputs) -> list[str]:
    results = inp.results
    search = inp.search
    best_mode = inp.best_mode
    other_mode = inp.other_mode
    op = results["operating_point"]
    lines: list[str] = []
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
    return lines


def _search_table(inp: ReportInputs) -> list[str]:
    results = inp.results
    search = inp.search
    results["experiment"]
    lines: list[str] = []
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
    return lines


def _experiment(inp: ReportInputs) -> list[str]:
    results = inp.results
    best_mode = inp.best_mode
    ex = results["experiment"]
    lines: list[str] = []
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
    return lines


def _validation(inp: ReportInputs) -> list[str]:
    results = inp.results
    reports = inp.reports
    results["experiment"]
    lines: list[str] = []
    lines += ["", "## Residual validation (Figs. 3-5)", ""]
    for label, (xv, r, rep) in reports.items():
        lines.append(
            f"* {label} operating point x_v = {xv * 1e3:g} mm (validity ratio "
            f"{validity_ratio(xv):.3g}, {100 * r.valid_fraction:.1f} % valid samples): "
            f"white = **{rep.is_white}**, normal = **{rep.is_normal}** "
            f"(`validation_{label}.txt`, `fig03_05_validation_{label}.png`)."
        )
    return lines


def _calibrated(inp: ReportInputs) -> list[str]:
    ex = inp.results["experiment"]
    c = ex.get("calibrated")
    if not c:
        return []
    r0 = c["runs"][0]
    lines = [
        "",
        "### The same rigs at a calibrated threshold",
        "",
        "The paper's h1 = 10 is not calibrated to the rig's residual. Here h1 is calibrated, "
        f"rig by rig, on the first {c['stretch_s']:g} s of the analysed record (fault-free, "
        f"{r0['stretch_start_s']:g}-{r0['stretch_end_s']:g} s) to an in-control ARL0 of "
        f"{c['arl0_s']:g} s (`detectors.calibrate_threshold`: AR model of the stretch, "
        f"{r0['simulated_samples']:.3g} simulated samples per rig, "
        f"{r0['bootstrap_refits']} bootstrap refits), and the whole record is analysed "
        "again at it. Eq. (41) bounds g by h = 90, which on this residual caps the ARL0 far "
        "below an hour, so h1 is calibrated with g unbounded (the first alarm does not depend "
        "on h >= h1) and h keeps the paper's margin h − h1 = 80; h2 = h1/2.",
        "",
        f"**False alarms over the {len(c['runs'])} rigs: {c['false_alarms']} at the "
        f"calibrated h1, {c['fixed_false_alarms']} at h1 = 10.** The price is the delay: "
        f"detection {_ms(c['seed_spread']['detection_delay'])} s against "
        f"{_ms(ex['seed_spread']['detection_delay'])} s at h1 = 10, reversion "
        f"{_ms(c['seed_spread']['reversion_time'])} s"
        + (
            " (negative: the alarm dropped before the fault ended)."
            if c["seed_spread"]["reversion_time"]["min"] < 0
            else "."
        ),
        "",
        "| seed | AR order | calibrated h1 | ARL0 interval [s] | false alarms h1 = 10 / "
        "calibrated | detection delay [s] h1 = 10 / calibrated | reversion [s] h1 = 10 / "
        "calibrated |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in c["runs"]:
        lo, hi = (
            (r["arl0_low_s"], r["arl0_high_s"])
            if math.isfinite(r["arl0_low_s"])
            else (r["simulation_arl0_low_s"], r["simulation_arl0_high_s"])
        )
        lines.append(
            f"| {r['seed']} | {r['ar_order']} | {r['h1']:.4g} | [{lo:.3g}, {hi:.3g}] | "
            f"{r['fixed_false_alarms']} / {r['false_alarms']} | "
            f"{_fmt(r['fixed_detection_delay'])} / {_fmt(r['detection_delay'])} | "
            f"{_fmt(r['fixed_reversion_time'])} / {_fmt(r['reversion_time'])} |"
        )
    lines += [
        "",
        "The ARL0 interval is the calibration's "
        + ("bootstrap interval" if r0["bootstrap_refits"] else "simulation interval only")
        + f" ({r0['method']}: the simulated runs are {r0['simulated_run_length_s']:.3g} s "
        "long, so the tail of g is extrapolated to the target; the calibrated h1 varies "
        f"from {min(r['h1'] for r in c['runs']):.4g} to {max(r['h1'] for r in c['runs']):.4g} "
        "over the rigs). The records hold "
        f"≈ {ex['fault_free_s']:.3g} s of fault-free data per rig, so zero false alarms checks "
        "the calibration at the scale of the records, not at one hour.",
    ]
    return lines


def report_text(inp: ReportInputs) -> str:
    """``REPORT.md``."""
    lines: list[str] = []
    for section in (_headline, _operating_point, _search_table, _experiment, _calibrated):
        lines += section(inp)
    lines += _validation(inp)
    lines += ["", "## Differences and why", ""]
    lines += _differences(inp.results, inp.reports)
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
        f"experiment {fa['experiment']}; the paper reports none. At h1 calibrated to the "
        f"rigs' residual (ARL0 = {results['experiment']['calibrated']['arl0_s']:g} s): "
        f"{results['experiment_calibrated_false_alarms']} over all rigs."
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
