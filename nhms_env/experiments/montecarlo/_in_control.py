"""The in-control mean and standard deviation the detectors are given.

``BenchmarkConfig.in_control_from``:

``"training"`` (default)
    each run's own training segment: the detectors are re-calibrated on every run, which
    absorbs any constant plant-model mismatch into the run's in-control mean;
``"model"``
    the nominal model's, estimated once from :data:`MODEL_RUNS` simulated fault-free runs of
    the nominal plant at the benchmark's operating point (their training segments pooled),
    and the same for every run: detectors configured from the model, as on a rig whose
    plant is not the model.

The model's runs have their own seeds (``SeedSequence(seed, spawn_key=(MODEL_KEY, i))``, apart
from every scenario's), so the estimate depends only on the configuration, not on chunking,
workers or back-end; each process computes it once.
"""

from __future__ import annotations

import functools

import numpy as np

from ..scenarios import PAPER, plant_parameters
from ._config import BenchmarkConfig

__all__ = ["MODEL_KEY", "MODEL_RUNS", "model_in_control", "run_in_control"]

#: Simulated nominal runs behind the model's in-control estimate.
MODEL_RUNS = 50
#: First spawn-key entry of their seeds (scenario numbers are small, so never this).
MODEL_KEY = 0x4D4F44454C


def run_in_control(train: np.ndarray) -> tuple[float, float]:
    """Mean and standard deviation (ddof 1) of one run's training segment, cm^3/s."""
    return float(train.mean()), float(train.std(ddof=1))


@functools.lru_cache(maxsize=8)
def _model(seed: int, valve: float, train: tuple[float, float]) -> tuple[float, float]:
    from ...residuals import leakage_residual
    from ...simulator import simulate_batch

    prm = plant_parameters()
    a, b = round(train[0] / PAPER.dt), round(train[1] / PAPER.dt)
    batch = simulate_batch(
        train[1] + PAPER.dt,
        dt=PAPER.dt,
        valve=valve,
        supply=PAPER.supply,
        params=prm,
        noise=PAPER.noise,
        seeds=[np.random.SeedSequence(seed, spawn_key=(MODEL_KEY, i)) for i in range(MODEL_RUNS)],
    )
    pooled = np.concatenate(
        [
            leakage_residual(
                batch.y2[r], batch.u1[r], batch.u2[r], prm, noise_std=PAPER.pressure_std
            ).values[a:b]
            for r in range(MODEL_RUNS)
        ]
    )
    return float(pooled.mean()), float(pooled.std(ddof=1))


def model_in_control(cfg: BenchmarkConfig) -> tuple[float, float]:
    """The nominal model's in-control mean and standard deviation at ``cfg``'s operating
    point, cm^3/s (pooled training segments of :data:`MODEL_RUNS` fault-free nominal runs)."""
    return _model(cfg.seed, float(cfg.valve), (float(cfg.train[0]), float(cfg.train[1])))
