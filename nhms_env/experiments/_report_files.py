"""The files of ``nhms reproduce``: figures, ``search.csv``, ``results.json``, ``REPORT.md``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from . import _plots
from ._output import write_json
from ._report import ReportInputs, report_text
from .scenarios import PAPER

__all__ = ["write_outputs"]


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
