"""The chunk runner: simulate runs ``[lo, hi)`` of one scenario and score every detector.

Every run: simulate (one ``simulate_batch`` call per chunk; with ``plant_uncertainty`` each
run's true plant drawn from its own seed), compute the leakage residual with the nominal
model, estimate the in-control mean and standard deviation on the run's training segment, and
run every detector on the monitoring segment (:mod:`._passes`); with
``in_control_from="model"`` the detectors get the nominal model's in-control estimates instead
(:mod:`._in_control`). The result is plain arrays, so it pickles cheaply to worker processes
and Dask, and saves to a checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._threads import NumbaThreads
from ...uncertainty import PlantDraw
from ..scenarios import PAPER, plant_parameters
from ._config import BenchmarkConfig, Task, run_seed
from ._in_control import model_in_control, run_in_control
from ._passes import RunStreams, Segments, score
from ._plants import plant_rows
from ._resolve import resolve_all

__all__ = ["SimulatedRuns", "run_chunk", "segments", "simulate_residuals", "simulate_runs"]


@dataclass(frozen=True)
class SimulatedRuns:
    """Runs ``[lo, hi)`` of one scenario: residuals (cm^3/s) and validity masks, shape (runs,
    samples), and each run's true plant."""

    residual: np.ndarray
    valid: np.ndarray
    plants: tuple[PlantDraw, ...]


def simulate_runs(cfg: BenchmarkConfig, j: int, lo: int, hi: int) -> SimulatedRuns:
    """Simulate runs ``[lo, hi)`` of scenario ``j`` and compute their leakage residuals.

    The one place that builds the plants: the simulator draws run ``i``'s true plant from
    ``plant_seed(run_seed(seed, j, i))`` (nominal without ``plant_uncertainty``), while the
    residual uses the nominal parameters and noise level.
    """
    from ...residuals import leakage_residual
    from ...simulator import simulate_batch

    sc = cfg.scenarios[j]
    prm = plant_parameters()
    batch = simulate_batch(
        cfg.duration,
        dt=PAPER.dt,
        valve=cfg.valve,
        supply=PAPER.supply,
        faults=list(sc.faults),
        params=prm,
        noise=PAPER.noise,
        seeds=[run_seed(cfg.seed, j, i) for i in range(lo, hi)],
        plant_uncertainty=cfg.uncertainty,
    )
    res = [
        leakage_residual(batch.y2[r], batch.u1[r], batch.u2[r], prm, noise_std=PAPER.pressure_std)
        for r in range(hi - lo)
    ]
    return SimulatedRuns(
        np.stack([r.values for r in res]), np.stack([r.valid for r in res]), batch.plants
    )


def simulate_residuals(cfg: BenchmarkConfig, j: int, lo: int, hi: int) -> np.ndarray:
    """Leakage residual of runs ``[lo, hi)`` of scenario ``j``, shape (runs, samples), cm^3/s."""
    return simulate_runs(cfg, j, lo, hi).residual


def segments(cfg: BenchmarkConfig, j: int, n_samples: int) -> Segments:
    """The monitoring segment's landmarks for scenario ``j`` (samples from monitoring start)."""
    sc = cfg.scenarios[j]
    dt = PAPER.dt
    m0 = round(cfg.monitor_start / dt)
    onset = min((f.start for f in sc.faults), default=None)
    last_end = max((f.end if f.end is not None else cfg.duration for f in sc.faults), default=None)
    k_on = None if onset is None else round(onset / dt) - m0
    k_end = None if last_end is None else round(last_end / dt) - m0
    n_mon = n_samples - m0
    return Segments(cfg.window - 1, n_mon if k_on is None else k_on, k_on, k_end)


def run_chunk(task: Task) -> dict[str, Any]:
    """Simulate and analyse runs ``[lo, hi)`` of scenario number ``j``: ``(config, j, lo, hi)``.

    Returns plain arrays (picklable for processes and Dask): per detector the first-alarm
    indices over its grid before (``before``) and after (``after``) the fault onset, -1 for
    none, and the nominal figures (``nominal``: delay s, reversion s, false alarm 0/1); per
    run the drawn plant and its in-control residual statistics (``plants``, columns
    :attr:`BenchmarkConfig.plant_columns`).
    """
    cfg, j, lo, hi = task
    # One core per task: parallelism comes from the pool. NumbaThreads(1) selects the serial
    # kernels without starting numba's threading layer or changing its thread count.
    with NumbaThreads(1):
        sim = simulate_runs(cfg, j, lo, hi)
        res = sim.residual
        resolved = resolve_all(cfg.specs)
        dt = PAPER.dt
        m0 = round(cfg.monitor_start / dt)
        a, b = round(cfg.train[0] / dt), round(cfg.train[1] / dt)
        seg = segments(cfg, j, res.shape[1])
        n = hi - lo
        det: dict[str, dict[str, np.ndarray]] = {}
        for spec in cfg.specs:
            g = len(spec.grid)
            det[spec.name] = {
                "before": np.full((n, g), -1, dtype=np.int64),
                "after": np.full((n, g), -1, dtype=np.int64),
                "nominal": np.full((n, 3), np.nan),
            }
        model = model_in_control(cfg) if cfg.in_control_from == "model" else None
        for r in range(n):
            mu, sigma = model or run_in_control(res[r, a:b])
            streams = RunStreams(res[r, m0:], mu, sigma, resolved)
            for spec in cfg.specs:
                score(streams, spec, seg, dt, det[spec.name], r)
        return {
            "scenario": j,
            "lo": lo,
            "hi": hi,
            "det": det,
            "plants": plant_rows(cfg, sim.plants, res, sim.valid, slice(a, b)),
            "monitored_samples_pre": seg.end_pre - seg.warm,
            "fault_samples": 0 if not seg.faulty else seg.k_end - seg.k_on,  # type: ignore[operator]
        }
