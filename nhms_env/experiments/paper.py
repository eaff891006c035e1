"""The paper's simulated and experiment-like cases as functions of an operating point.

Everything here returns numbers computed from runs; :mod:`.reproduce` assembles them into the
figures, ``REPORT.md`` and ``results.json``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..model import steady_state
from ..params import NHMSParameters
from ..residuals import leakage_residual
from ..simulator import simulate_batch
from ._analysis import MODES, CaseResult, analyse_residual, analyse_residuals

# The experiment-like case lives in its own module; its names stay importable from here.
from ._experiment import (
    MODEL_EXACT_RIG,
    ExperimentRig,
    ExperimentRun,
    PIDHold,
    experiment_case,
    holding_pressure,
)
from .scenarios import PAPER, PAPER_VALUES, PaperCase, plant_parameters

__all__ = [
    "MODEL_EXACT_RIG",
    "MODES",
    "CaseResult",
    "ExperimentRig",
    "ExperimentRun",
    "PIDHold",
    "analyse_residual",
    "experiment_case",
    "holding_pressure",
    "score",
    "simulated_case",
    "validity_ratio",
]

#: Keys of the simulated case that the operating-point search compares with the paper.
SEARCH_KEYS = (
    "glrt_max",
    "fixed_threshold_delay",
    "adaptive_detection_delay",
    "adaptive_reversion_time",
)


def validity_ratio(
    x_v: float, params: NHMSParameters | None = None, case: PaperCase = PAPER
) -> float:
    """The validity ratio ``sigma / (p - pL)`` at the fault-free equilibrium (dimensionless).

    See docs/MODEL.md#validity-ratio.
    """
    prm = plant_parameters() if params is None else params
    _, _, pL, _ = steady_state(x_v, case.supply, prm)
    dp = case.supply - pL
    return math.inf if dp <= 0 else case.pressure_std / dp


def simulated_case(
    x_v: float,
    seeds: Sequence[int],
    modes: Sequence[str] = MODES,
    *,
    case: PaperCase = PAPER,
    params: NHMSParameters | None = None,
) -> dict[tuple[str, int], CaseResult]:
    """The Sec. VI simulation at constant valve opening ``x_v`` [m], one result per (mode, seed)."""
    prm = plant_parameters() if params is None else params
    batch = simulate_batch(
        case.duration,
        dt=case.dt,
        valve=x_v,
        supply=case.supply,
        faults=[case.fault],
        params=prm,
        noise=case.noise,
        seeds=list(seeds),
    )
    keys: list[tuple[str, int]] = []
    jobs: list[dict[str, Any]] = []
    for i, s in enumerate(seeds):
        r = leakage_residual(
            batch.y2[i], batch.u1[i], batch.u2[i], prm, noise_std=case.pressure_std
        )
        for m in modes:
            keys.append((m, int(s)))
            jobs.append(
                {"x": r.values, "fault_active": batch.fault_active[i], "mode": m, "case": case,
                 "valid": r.valid, "validity": r.validity_ratio}
            )  # fmt: skip
    return dict(zip(keys, analyse_residuals(jobs), strict=True))


def score(numbers: dict[str, float], dt: float = PAPER.dt) -> float:
    """Distance to the paper: sum over :data:`SEARCH_KEYS` of ``|ln(ours / paper)|``.

    Values are floored at one sample (``dt``) so a zero delay stays finite; a missed detection
    (NaN) costs ``ln 10``. False alarms add 0.1 each (the paper reports none).
    """
    total = 0.0
    for k in SEARCH_KEYS:
        v = numbers[k]
        if not math.isfinite(v):
            total += math.log(10.0)
        else:
            total += abs(math.log(max(v, dt) / PAPER_VALUES[k]))
    return total + 0.1 * (numbers["fixed_false_alarms"] + numbers["adaptive_false_alarms"])
