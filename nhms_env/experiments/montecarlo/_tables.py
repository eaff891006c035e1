"""From the chunks' first alarms to the benchmark's tables (runs, ROC, summary, ARL)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from ..scenarios import PAPER
from ._config import BenchmarkConfig
from ._specs import DetectorSpec

__all__ = ["ARL_COLUMNS", "build_tables"]

ARL_COLUMNS = ["detector", "threshold", "arl_s", "ci_low_s", "ci_high_s", "n_runs", "n_alarms"]
ARL_COLUMNS += ["method"]


def _concat(cfg: BenchmarkConfig, chunks: Iterable[dict[str, Any]]) -> dict[str, Any]:
    by_scen: dict[int, list[dict[str, Any]]] = {}
    for c in sorted(chunks, key=lambda c: (c["scenario"], c["lo"])):
        by_scen.setdefault(c["scenario"], []).append(c)
    cat = {
        (j, spec.name): {
            k: np.concatenate([c["det"][spec.name][k] for c in cs])
            for k in ("before", "after", "nominal")
        }
        for j, cs in by_scen.items()
        for spec in cfg.specs
    }
    pre = {j: cs[0]["monitored_samples_pre"] for j, cs in by_scen.items()}
    return {"cat": cat, "pre": pre}


def _false_alarm_rates(f0: np.ndarray, n0: int) -> dict[str, np.ndarray]:
    """P_FA, censored-exponential ARL0 and false alarms per hour per threshold."""
    dt = PAPER.dt
    alarmed = f0 >= 0
    # Censored exponential ARL: total monitored time until the first alarm / alarms.
    lengths = np.where(alarmed, f0 + 1, n0)
    total_s = lengths.sum(axis=0) * dt
    n_alarm = alarmed.sum(axis=0)
    with np.errstate(divide="ignore"):
        arl0 = np.where(n_alarm > 0, total_s / np.maximum(n_alarm, 1), np.inf)
        far = n_alarm / (total_s / 3600.0)
    return {"p_fa": alarmed.mean(axis=0), "arl0": arl0, "far": far}


def _arl_row(spec: DetectorSpec, f0: np.ndarray, nominal: np.ndarray, n0: int) -> dict[str, Any]:
    from detectors.metrics import arl_estimate

    dt = PAPER.dt
    k = spec.nominal_index
    alarmed = f0[:, k] >= 0
    lengths = np.where(alarmed, f0[:, k] + 1, n0)
    row: dict[str, Any] = dict.fromkeys(ARL_COLUMNS, np.nan)
    row.update(detector=spec.name, threshold=spec.nominal, n_runs=lengths.size)
    row.update(n_alarms=int(alarmed.sum()), method="fewer than 2 fault-free runs")
    if lengths.size >= 2:
        est = arl_estimate(lengths, 0.95, censored=~nominal[:, 2].astype(bool)).iloc[0]
        row.update(
            arl_s=est["arl"] * dt,
            ci_low_s=est["ci_low"] * dt,
            ci_high_s=est["ci_high"] * dt,
            n_runs=est["n_runs"],
            n_alarms=est["n_alarms"],
            method=est["method"],
        )
    return row


def _detection(aft: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P_D and mean delay (s) per threshold from the first alarms after the onset."""
    p_d = (aft >= 0).mean(axis=0)
    with np.errstate(invalid="ignore"):
        delay = np.where(aft >= 0, aft * PAPER.dt, np.nan)
        delay = np.array([np.nanmean(col) if np.isfinite(col).any() else np.nan for col in delay.T])
    return p_d, delay


def _nan_stat(v: np.ndarray, how: Any) -> float:
    """``how`` (np.nanmean, np.nanmedian) of the delays, NaN when no run detected."""
    return float(how(v)) if np.isfinite(v).any() else np.nan


def _mean_finite(v: np.ndarray) -> float:
    fin = v[np.isfinite(v)]
    return float(np.mean(fin)) if fin.size else np.nan


def build_tables(
    cfg: BenchmarkConfig, chunks: Iterable[dict[str, Any]]
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """``(runs, roc, summary, arl)`` from every chunk of ``cfg`` (see BenchmarkResult)."""
    data = _concat(cfg, chunks)
    cat, pre = data["cat"], data["pre"]
    ff = next(j for j, s in enumerate(cfg.scenarios) if s.fault_free)
    runs, roc, summary, arl = [], [], [], []
    for spec in cfg.specs:
        grid = spec.thresholds
        f0 = cat[(ff, spec.name)]["before"]
        rates = _false_alarm_rates(f0, pre[ff])
        k_nom = spec.nominal_index
        arl.append(_arl_row(spec, f0, cat[(ff, spec.name)]["nominal"], pre[ff]))
        for j, sc in enumerate(cfg.scenarios):
            c = cat[(j, spec.name)]
            nom = c["nominal"]
            n = nom.shape[0]
            runs.append(
                pd.DataFrame(
                    {
                        "scenario": [sc.name] * n,
                        "run": np.arange(n),
                        "detector": [spec.name] * n,
                        "threshold": np.full(n, spec.nominal),
                        "delay_s": nom[:, 0],
                        "reversion_s": nom[:, 1],
                        "false_alarm": nom[:, 2].astype(bool),
                    }
                )
            )
            if sc.fault_free:
                p_d = delay = np.full(grid.size, np.nan)
            else:
                p_d, delay = _detection(c["after"])
            roc.append(
                pd.DataFrame(
                    {
                        "scenario": [sc.name] * grid.size,
                        "detector": [spec.name] * grid.size,
                        "threshold": grid,
                        "p_detect": p_d,
                        "p_false_alarm": rates["p_fa"],
                        "mean_delay_s": delay,
                        "false_alarms_per_hour": rates["far"],
                        "arl0_s": rates["arl0"],
                    }
                )
            )
            det, rev = nom[:, 0], nom[:, 1]
            summary.append(
                {
                    "scenario": sc.name,
                    "kind": sc.kind,
                    "detector": spec.name,
                    "threshold": spec.nominal,
                    "runs": n,
                    "p_detect": np.nan if sc.fault_free else float(np.isfinite(det).mean()),
                    "mean_delay_s": _nan_stat(det, np.nanmean),
                    "median_delay_s": _nan_stat(det, np.nanmedian),
                    "mean_reversion_s": _mean_finite(rev),
                    "p_false_alarm": float(nom[:, 2].mean()),
                    "arl0_s": rates["arl0"][k_nom],
                }
            )
    return (
        pd.concat(runs, ignore_index=True),
        pd.concat(roc, ignore_index=True),
        pd.DataFrame(summary),
        pd.DataFrame(arl, columns=ARL_COLUMNS),
    )
