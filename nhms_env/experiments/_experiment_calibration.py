"""The experiment-like case at a threshold calibrated on each rig's own fault-free seconds.

The paper's h1 = 10 is not calibrated to the rig's residual, and on ours it raises false
alarms on every rig (docs/reproduction.md). Here h1 is calibrated, rig by rig, with
:func:`detectors.calibrate_threshold` on the first ``stretch`` seconds of the analysed record
(fault-free, after the settling period) to an in-control ARL0 (default one hour), and the
whole record is analysed again at that h1.

Eq. (41)'s g is clipped at h, and the paper's h = 90 bounds the reachable ARL0 far below an
hour on this residual. Until its first crossing of h1 the statistic does not depend on h as
long as h >= h1, so h1 is calibrated with g unbounded and then h is set to keep the paper's
margin ``h - h1 = 80`` above the calibrated h1; h2 = h1 / 2 as in the paper.

The simulation is 24 runs of 54 016 samples per rig (1.3e6): the detector cannot move for
its first 1201 samples, and the tail fit's blocks are four such warm-ups long, so long runs
spend the budget on blocks rather than on warm-ups (200 runs of 15 000 samples, the former
3e6-sample design, gave 400 blocks at 2.3 times the cost; the stated interval is wider in
proportion, docs/reproduction.md). Calibrations are cached on disk by everything they
depend on (:mod:`._experiment_cache`), so a second run of the same seed reads them.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import number, positive_integer
from .scenarios import PAPER, PaperCase

if TYPE_CHECKING:
    import pandas as pd

    from ._analysis import CaseResult
    from ._experiment import ExperimentRun

__all__ = ["CalibratedRun", "calibrated_experiment", "calibration_keys"]

#: The calibration's own bound on g: large enough never to be reached, finite as h must be.
_UNBOUNDED = 1e12
#: Samples per simulated run: 844 base blocks of 64, i.e. the 1.2-1.3 s warm-up (window
#: fill) and memory, then ten tail-fit blocks of four warm-ups (4864-5248 samples) each.
#: (50 048 samples gave nine blocks per run when the warm-up passed 1247 samples.)
CALIBRATION_RUN_LENGTH = 54_016
#: Runs per rig: 24 give 240 block maxima, 20 % above the tail fit's minimum of 200.
CALIBRATION_RUNS = 24
#: Simulated samples per rig (1.3e6).
CALIBRATION_SAMPLES = float(CALIBRATION_RUNS * CALIBRATION_RUN_LENGTH)
MIN_CALIBRATION_RUNS, MAX_CALIBRATION_RUNS = 20, 2000


@dataclass(frozen=True)
class CalibratedRun:
    """One rig of the experiment-like case at its calibrated h1.

    Attributes
    ----------
    seed : int
        The rig's seed.
    set_point : float
        Holding load pressure, bar.
    stretch : tuple of float
        Calibration stretch ``[start, end)``, s of the simulation clock.
    calibration : detectors.DataCalibration
        Threshold, fitted AR model and ARL0 interval (samples; ``fs`` set).
    h1, h, h2 : float
        The calibrated rising threshold, the bound and the falling threshold used.
    fixed : CaseResult
        The analysis at the paper's h1 = 10 (the experiment run's own).
    analysis : CaseResult
        The analysis at the calibrated h1.
    cached : bool
        The calibration was read from the cache (:mod:`._experiment_cache`), not simulated
        by this call.
    """

    seed: int
    set_point: float
    stretch: tuple[float, float]
    calibration: Any
    h1: float
    h: float
    h2: float
    fixed: CaseResult
    analysis: CaseResult
    cached: bool = False

    def row(self) -> dict[str, Any]:
        """Fixed and calibrated numbers side by side (seconds)."""
        c, f, n = self.calibration, self.fixed.numbers, self.analysis.numbers
        fs = c.fs
        return {
            "seed": self.seed,
            "set_point": self.set_point,
            "stretch_start_s": self.stretch[0],
            "stretch_end_s": self.stretch[1],
            "ar_order": int(c.ar_order),
            "h1": self.h1,
            "h": self.h,
            "h2": self.h2,
            "method": str(c.calibration.method),
            "arl0_target_s": c.arl0_target / fs,
            "arl0_low_s": c.arl0_low / fs,
            "arl0_high_s": c.arl0_high / fs,
            "simulation_arl0_low_s": c.calibration.arl0_low / fs,
            "simulation_arl0_high_s": c.calibration.arl0_high / fs,
            "bootstrap_refits": int(c.bootstrap_arl0.size),
            "simulated_samples": int(c.calibration.samples),
            "simulated_run_length_s": c.calibration.run_length / fs,
            "fixed_false_alarms": int(f["adaptive_false_alarms"]),
            "fixed_detection_delay": f["adaptive_detection_delay"],
            "fixed_reversion_time": f["adaptive_reversion_time"],
            "false_alarms": int(n["adaptive_false_alarms"]),
            "detection_delay": n["adaptive_detection_delay"],
            "reversion_time": n["adaptive_reversion_time"],
        }

    def to_frame(self) -> pd.DataFrame:
        """:meth:`row` as a one-row table."""
        import pandas as pd

        return pd.DataFrame([self.row()])

    def summary(self) -> str:
        """Fixed against calibrated h1 for this rig, as one line."""
        r = self.row()
        return (
            f"rig seed {self.seed}: h1 = 10 -> {r['fixed_false_alarms']} false alarm(s), delay "
            f"{r['fixed_detection_delay']:.3f} s; calibrated h1 = {self.h1:.4g} -> "
            f"{r['false_alarms']} false alarm(s), delay {r['detection_delay']:.3f} s, "
            f"reversion {r['reversion_time']:.3f} s"
        )


def calibrated_experiment(
    runs: Sequence[ExperimentRun],
    *,
    mode: str,
    arl0: float = 3600.0,
    stretch: float = 10.0,
    seed: int = 0,
    max_samples: float = CALIBRATION_SAMPLES,
    n_boot: int = 0,
    case: PaperCase = PAPER,
    workers: int | None = None,
    cache: str | os.PathLike[str] | None = None,
    shipped: Callable[[str], Any] | None = None,
) -> list[CalibratedRun]:
    """Each run re-analysed at h1 calibrated on its first ``stretch`` seconds to ``arl0``.

    Parameters
    ----------
    runs : sequence of ExperimentRun
        From :func:`~nhms_env.experiments.paper.experiment_case`.
    mode : {"sliding", "growing"}
        The Eq. (40) reading the runs were analysed with.
    arl0 : float
        In-control ARL0 to calibrate to, s.
    stretch : float
        Length of the calibration stretch from the start of the analysed record, s; it must
        end before the fault.
    seed : int
        Seed of the calibration; run ``i`` uses the ``i``-th child of ``SeedSequence(seed)``.
    max_samples : float
        Simulated samples per rig, in runs of :data:`CALIBRATION_RUN_LENGTH` samples (at
        least :data:`MIN_CALIBRATION_RUNS` of them: the tail fit needs 200 blocks).
    n_boot : int
        Bootstrap refits of :func:`detectors.calibrate_threshold` (0: the simulation
        interval only).
    workers : int, optional
        Processes the rigs are calibrated in (default: the machine's cores, at most one per
        rig). The calibrations are independent and seeded per rig, so the result does not
        depend on it; the compiled calibration holds the GIL, hence processes, not threads.
    cache : path, optional
        Directory of the calibration cache (:mod:`._experiment_cache`); None computes
        every calibration.
    shipped : callable, optional
        With a ``cache``, the calibration stored under a key, or None: where the cache
        misses, what it returns is used (``reproduce`` passes
        :func:`._shipped_calibrations.load`, the calibrations shipped with the package);
        it is not copied into the cache.
    """
    from . import _experiment_cache as cache_mod
    from .montecarlo._backends import execute

    tasks = _tasks(runs, mode, arl0, stretch, seed, max_samples, n_boot, case)
    n_workers = (os.cpu_count() or 1) if workers is None else positive_integer("workers", workers)
    directory = None if cache is None else Path(cache)
    found: dict[int, Any] = {}
    keys = {t.index: t.key() for t in tasks} if directory is not None else {}
    for t in tasks:
        hit = cache_mod.load(directory, keys[t.index]) if directory is not None else None
        if hit is None and shipped is not None and directory is not None:
            hit = shipped(keys[t.index])
        if hit is not None:
            found[t.index] = hit
    missing = [t for t in tasks if t.index not in found]
    done = execute(_calibrate, missing, workers=min(n_workers, max(1, len(missing))))
    for index, cal in done:
        found[index] = cal
        if directory is not None:
            cache_mod.store(directory, keys[index], cal)
    computed = {t.index for t in missing}
    return [_finish(t, found[t.index], cached=t.index not in computed) for t in tasks]


def calibration_keys(
    runs: Sequence[ExperimentRun],
    *,
    mode: str,
    arl0: float = 3600.0,
    stretch: float = 10.0,
    seed: int = 0,
    max_samples: float = CALIBRATION_SAMPLES,
    n_boot: int = 0,
    case: PaperCase = PAPER,
) -> list[str]:
    """The cache keys of :func:`calibrated_experiment`'s calibrations of ``runs``, in order."""
    tasks = _tasks(runs, mode, arl0, stretch, seed, max_samples, n_boot, case)
    return [t.key() for t in tasks]


def _tasks(
    runs: Sequence[ExperimentRun],
    mode: str,
    arl0: float,
    stretch: float,
    seed: int,
    max_samples: float,
    n_boot: int,
    case: PaperCase,
) -> list[_Task]:
    if not (math.isfinite(stretch) and stretch > 0):
        raise ValueError(f"stretch must be a positive number of seconds, got {stretch!r}")
    for run in runs:
        t0 = float(run.t[0])
        if t0 + stretch > case.exp_fault_start:
            raise ValueError(
                f"stretch must end before the fault at {case.exp_fault_start} s: the record "
                f"starts at {t0:g} s, so at most {case.exp_fault_start - t0:g} s, got {stretch}"
            )
    n_runs = _design_runs(max_samples)
    children = np.random.SeedSequence(seed).spawn(len(runs))
    return [
        _Task(i, run, child, mode, arl0, stretch, n_runs, n_boot, case)
        for i, (run, child) in enumerate(zip(runs, children, strict=True))
    ]


def _design_runs(max_samples: float) -> int:
    max_samples = number("max_samples", max_samples, "a number of samples", lambda v: True)
    n_runs = int(max_samples // CALIBRATION_RUN_LENGTH) if math.isfinite(max_samples) else -1
    if not MIN_CALIBRATION_RUNS <= n_runs <= MAX_CALIBRATION_RUNS:
        raise ValueError(
            f"max_samples must hold {MIN_CALIBRATION_RUNS} to {MAX_CALIBRATION_RUNS} runs of "
            f"{CALIBRATION_RUN_LENGTH} samples (the tail fit needs 200 blocks of four warm-ups; "
            f"{MIN_CALIBRATION_RUNS * CALIBRATION_RUN_LENGTH:.3g} to "
            f"{MAX_CALIBRATION_RUNS * CALIBRATION_RUN_LENGTH:.3g} samples), got {max_samples!r}"
        )
    return n_runs


@dataclass(frozen=True)
class _Task:
    index: int
    run: ExperimentRun
    seed: np.random.SeedSequence
    mode: str
    arl0: float
    stretch: float
    n_runs: int
    n_boot: int
    case: PaperCase

    def samples(self) -> int:
        return round(self.stretch / self.case.dt)

    def detector(self) -> Any:
        from detectors import AdaptiveGLRT

        c = self.case
        return AdaptiveGLRT(
            c.delta, _UNBOUNDED, c.gamma0, c.exp_h1, None, window=c.window, n0_min=2,
            mode=self.mode,
        )  # fmt: skip

    def key(self) -> str:
        """Everything the calibration depends on (:func:`._experiment_cache.cache_key`)."""
        from ._experiment_cache import cache_key

        stretch = np.ascontiguousarray(self.run.residual[: self.samples()], dtype=np.float64)
        params = sorted(self.detector().get_params().items())
        return cache_key(
            "calibrate_threshold", stretch.tobytes(), params, self.arl0, 1.0 / self.case.dt,
            self.seed.entropy, self.seed.spawn_key, self.n_runs, CALIBRATION_RUN_LENGTH,
            self.n_boot,
        )  # fmt: skip


def _calibrate(task: _Task) -> tuple[int, Any]:
    """One rig's calibration of h1 on its stretch (run in a worker process)."""
    from detectors import calibrate_threshold

    samples = task.n_runs * CALIBRATION_RUN_LENGTH
    cal = calibrate_threshold(
        task.detector(), task.run.residual[: task.samples()], arl0=task.arl0,
        fs=1.0 / task.case.dt, seed=task.seed, max_samples=samples, n_boot=task.n_boot,
        n_runs=task.n_runs, run_length=CALIBRATION_RUN_LENGTH,
    )  # fmt: skip
    return task.index, cal


def _finish(task: _Task, cal: Any, *, cached: bool) -> CalibratedRun:
    """The rig's whole record analysed again at its calibrated h1."""
    from ._analysis import analyse_residual

    run, case, mode = task.run, task.case, task.mode
    t0 = float(run.t[0])
    h1 = float(cal.threshold)
    h = max(case.h, h1 + (case.h - case.exp_h1))
    again = analyse_residual(
        run.residual, run.fault_active, mode=mode, case=dataclasses.replace(case, h=h),
        h1=h1, fig7_end=case.exp_fault_start + case.fig7_end - case.fault_start - t0,
        t0=t0,
    )  # fmt: skip
    stretch = (t0, t0 + task.samples() * case.dt)
    return CalibratedRun(
        run.seed, run.set_point, stretch, cal, h1, h, h1 / 2.0, run.analysis, again, cached
    )
