"""The plant each run was simulated with, and the in-control residual it gave.

With ``plant_uncertainty`` every run's true plant is drawn around the nominal model while the
residual and the detectors keep the nominal model; the plants table reports, per (scenario,
run), the drawn values (true parameter values, not factors), the true noise levels and four
statistics of the run's in-control residual on its training segment: the mean and standard
deviation the detectors were given, the fraction of samples the residual marks valid
(:attr:`~nhms_env.Residual.valid`: Eq. (29)'s linearisation holds there) and the excess
kurtosis (0 for a Gaussian). The last two say what the detectors are compared on: at the
benchmark's default opening (1.6e-3 m, chosen by the reproduction to match the paper's SNR)
the residual is valid on a fraction of a percent of the samples and far from Gaussian.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ...uncertainty import PlantDraw, PlantUncertainty
from ._config import BenchmarkConfig

__all__ = [
    "describe_in_control",
    "describe_uncertainty",
    "plant_rows",
    "plants_frame",
    "residual_statement",
]

#: Below this median valid fraction the summary says the linearisation does not hold.
_VALID_ENOUGH = 0.95


def plant_rows(
    cfg: BenchmarkConfig,
    plants: Sequence[PlantDraw],
    residual: np.ndarray,
    valid: np.ndarray,
    train: slice,
) -> np.ndarray:
    """One row per run in the order of :attr:`BenchmarkConfig.plant_columns`.

    Parameters
    ----------
    plants : sequence of PlantDraw
        The runs' true plants.
    residual, valid : numpy.ndarray
        The runs' leakage residuals (cm^3/s) and validity masks, shape (runs, samples).
    train : slice
        The training segment's samples.
    """
    from scipy.stats import kurtosis

    names = cfg.drawn_names
    out = np.empty((len(plants), len(cfg.plant_columns)))
    for r, draw in enumerate(plants):
        drawn = draw.as_dict()
        x = residual[r, train]
        out[r] = [
            *(drawn[n] for n in names),
            draw.pressure_std,
            draw.position_std,
            float(x.mean()),
            float(x.std(ddof=1)),
            float(valid[r, train].mean()),
            float(kurtosis(x)),  # Fisher's: m4 / m2^2 - 3
        ]
    return out


def plants_frame(cfg: BenchmarkConfig, chunks: Iterable[dict[str, Any]]) -> pd.DataFrame:
    """The plants table: ``scenario``, ``run`` and :attr:`BenchmarkConfig.plant_columns`."""
    frames = []
    for c in sorted(chunks, key=lambda c: (c["scenario"], c["lo"])):
        rows = np.asarray(c["plants"], dtype=float)
        f = pd.DataFrame(rows, columns=list(cfg.plant_columns))
        f.insert(0, "run", np.arange(c["lo"], c["hi"]))
        f.insert(0, "scenario", cfg.scenarios[c["scenario"]].name)
        frames.append(f)
    if not frames:
        return pd.DataFrame(columns=["scenario", "run", *cfg.plant_columns])
    return pd.concat(frames, ignore_index=True)


def _pairs(values: Any, signed: bool) -> str:
    return ", ".join(f"{k}={v:+g}" if signed else f"{k}={v:g}" for k, v in values.items() if v)


def describe_uncertainty(unc: PlantUncertainty | None) -> str:
    """One line: which plant the runs were simulated with."""
    if unc is None:
        return "plant: the nominal model (the residual's and the detectors' own)"
    parts = []
    if any(unc.std.values()):
        parts.append(f"relative sd {_pairs(unc.std, signed=False)}")
    if any(unc.offset.values()):
        parts.append(f"relative offset {_pairs(unc.offset, signed=True)}")
    return (
        f"plant: drawn per run around the nominal model (log-normal, {'; '.join(parts)}); "
        "the residual and the detectors keep the nominal model"
    )


def describe_in_control(cfg: BenchmarkConfig) -> str:
    """One line: where the detectors' in-control mean and standard deviation came from."""
    if cfg.in_control_from == "training":
        return (
            f"in control: each run's own training segment ({cfg.train[0]:g}-{cfg.train[1]:g} s) "
            "gives the detectors its mean and sd (a constant mismatch is absorbed)"
        )
    from ._in_control import MODEL_RUNS, model_in_control

    mu, sigma = model_in_control(cfg)
    return (
        f"in control: the nominal model's mean {mu:.4g} and sd {sigma:.4g} cm^3/s (pooled "
        f"training segments of {MODEL_RUNS} simulated nominal runs), the same for every run: "
        "detectors configured from the model"
    )


def residual_statement(cfg: BenchmarkConfig, plants: pd.DataFrame) -> str:
    """What the detectors are compared on, measured on the fault-free runs' training segments."""
    ff = [s.name for s in cfg.scenarios if s.fault_free]
    sub = plants[plants["scenario"].isin(ff)]
    head = (
        f"residual: Eq. (28) leakage residual at valve {cfg.valve:g} m, "
        f"{sub.shape[0]} fault-free runs, training segment {cfg.train[0]:g}-{cfg.train[1]:g} s"
    )
    if sub.empty:
        return head
    valid = float(np.median(sub["valid_fraction"]))
    kurt = float(np.median(sub["excess_kurtosis"]))
    text = (
        f"{head}: valid on {100 * valid:.3g} % of the samples (median), excess kurtosis "
        f"{kurt:.2f} (Gaussian: 0)"
    )
    if valid < _VALID_ENOUGH:
        text += (
            "; Eq. (29)'s linearisation does not hold here, so the detectors are compared on "
            "a nonlinear, non-Gaussian residual (a valid operating point: e.g. --valve 2e-4)"
        )
    return text
