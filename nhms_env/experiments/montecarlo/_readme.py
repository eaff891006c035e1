"""The ``README.md`` of a benchmark's output directory: what was run, on which plant and which
residual, and what each file holds."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..scenarios import PAPER, plant_parameters
from ._plants import describe_in_control, describe_uncertainty, residual_statement

if TYPE_CHECKING:
    import pandas as pd

    from ._config import BenchmarkConfig

__all__ = ["readme"]

_FILES = (
    ("summary", "per (scenario, detector) at the nominal threshold: P_D, delays, reversion, P_FA"),
    ("runs", "per (scenario, run, detector) at the nominal threshold: delay, reversion, alarm"),
    ("roc", "per (scenario, detector, threshold): P_D, P_FA, mean delay, false alarms/h, ARL0"),
    ("arl", "in-control ARL per detector at the nominal threshold, with its 95 % interval"),
    (
        "plants",
        "per (scenario, run): the true plant's drawn values and noise levels, and the run's "
        "in-control residual (mean, sd, valid fraction, excess kurtosis)",
    ),
)


_EQUAL_FILES = (
    "- `equal_arl.csv`, `equal_arl.parquet`: per (scenario, detector) at the threshold "
    "calibrated to the common in-control ARL: the measured ARL0 with its 95 % interval and how "
    "it was measured, detection probability, mean delay; `equal_arl.png`: its figure"
)


def _nominal(name: str) -> float:
    prm = plant_parameters()
    if name == "flow_gain":
        return float(prm.Cd * prm.w)
    return float(getattr(prm, name))


def _plant_section(cfg: BenchmarkConfig, plants: pd.DataFrame) -> list[str]:
    lines = ["## Plant", "", describe_uncertainty(cfg.uncertainty) + "."]
    names = [*cfg.drawn_names]
    unc = cfg.uncertainty
    if unc is not None:
        names += [
            n for n in ("pressure_std", "position_std") if unc.std.get(n) or unc.offset.get(n)
        ]
    if names and not plants.empty:
        lines += [
            "",
            "| quantity | nominal | drawn mean | drawn sd | min | max |",
            "|---|---|---|---|---|---|",
        ]
        nominal_noise = {
            "pressure_std": PAPER.pressure_std,
            "position_std": PAPER.noise.position_std,
        }
        for n in names:
            v = plants[n].to_numpy(dtype=float)
            nom = nominal_noise[n] if n in nominal_noise else _nominal(n)
            sd = float(v.std(ddof=1)) if v.size > 1 else np.nan
            lines.append(
                f"| {n} | {nom:.6g} | {v.mean():.6g} | {sd:.3g} | {v.min():.6g} | {v.max():.6g} |"
            )
    lines += [
        "",
        "Run i of scenario j is seeded by `SeedSequence(seed, spawn_key=(j, i))`; its plant is "
        "drawn from `plant_seed` of that seed, so its noise is the same with and without plant "
        "uncertainty. The residual and the detectors use the nominal model.",
    ]
    return lines


def _residual_section(cfg: BenchmarkConfig, plants: pd.DataFrame) -> list[str]:
    lines = ["## What the detectors are compared on", ""]
    if not plants.empty:
        lines.append(residual_statement(cfg, plants) + ".")
    lines += [
        "",
        describe_in_control(cfg) + ".",
        "",
        f"Training segment {cfg.train[0]:g}-{cfg.train[1]:g} s; monitoring "
        f"starts at {cfg.monitor_start:g} s and every detector is scored from the end of the "
        f"windowed GLRT's warm-up ({cfg.window} samples). The valid fraction is the share of "
        "samples where Eq. (29)'s linearisation holds (noise sd small against p - y2, y2 < p); "
        "the excess kurtosis is 0 for a Gaussian residual.",
    ]
    return lines


def readme(
    cfg: BenchmarkConfig,
    plants: pd.DataFrame,
    elapsed: float,
    equal_arl_lines: Sequence[str] | None = None,
) -> str:
    """Markdown text for ``README.md`` in a benchmark's output directory.

    Parameters
    ----------
    cfg : BenchmarkConfig
        The benchmark's configuration.
    plants : pandas.DataFrame
        Its ``plants`` table.
    elapsed : float
        Wall time of the run [s].
    equal_arl_lines : sequence of str, optional
        The equal-ARL section (``EqualARL.readme_lines()``), when ``--arl0`` was given.
    """
    dets = ", ".join(f"{s.name} (nominal {s.nominal:g})" for s in cfg.specs)
    lines = [
        "# nhms benchmark",
        "",
        f"{cfg.runs} runs per scenario, seed {cfg.seed}, valve opening {cfg.valve:g} m, supply "
        f"{PAPER.supply:g} bar, {cfg.duration:g} s at {1 / PAPER.dt:g} Hz, pressure noise sd "
        f"{PAPER.pressure_std:g} bar; {elapsed:.1f} s of wall time.",
        "",
        f"Scenarios: {', '.join(s.name for s in cfg.scenarios)}.",
        "",
        f"Detectors: {dets}.",
        "",
        *_plant_section(cfg, plants),
        "",
        *_residual_section(cfg, plants),
        "",
        *([] if equal_arl_lines is None else [*equal_arl_lines, ""]),
        "## Files",
        "",
        *(f"- `{name}.csv`, `{name}.parquet`: {what}" for name, what in _FILES),
        *([] if equal_arl_lines is None else [_EQUAL_FILES]),
        "- `roc.png`, `delay_vs_far.png`, `arl.png`: the figures; `summary.txt`: the summary.",
        "",
    ]
    return "\n".join(lines)
