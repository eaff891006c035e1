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
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .scenarios import PAPER, PaperCase

if TYPE_CHECKING:
    import pandas as pd

    from ._analysis import CaseResult
    from ._experiment import ExperimentRun

__all__ = ["CalibratedRun", "calibrated_experiment"]

#: The calibration's own bound on g: large enough never to be reached, finite as h must be.
_UNBOUNDED = 1e12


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
    max_samples: float = 3e6,
    n_boot: int = 0,
    case: PaperCase = PAPER,
    workers: int | None = None,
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
    max_samples, n_boot : float, int
        Simulation budget and bootstrap refits of :func:`detectors.calibrate_threshold`.
    workers : int, optional
        Processes the rigs are calibrated in (default: the machine's cores, at most one per
        rig). The calibrations are independent and seeded per rig, so the result does not
        depend on it; the compiled calibration holds the GIL, hence processes, not threads.
    """
    from .montecarlo._backends import execute

    if not (math.isfinite(stretch) and stretch > 0):
        raise ValueError(f"stretch must be a positive number of seconds, got {stretch!r}")
    for run in runs:
        t0 = float(run.t[0])
        if t0 + stretch > case.exp_fault_start:
            raise ValueError(
                f"stretch must end before the fault at {case.exp_fault_start} s: the record "
                f"starts at {t0:g} s, so at most {case.exp_fault_start - t0:g} s, got {stretch}"
            )
    n_workers = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    children = np.random.SeedSequence(seed).spawn(len(runs))
    tasks = [
        _Task(i, run, child, mode, arl0, stretch, max_samples, n_boot, case)
        for i, (run, child) in enumerate(zip(runs, children, strict=True))
    ]
    done = execute(_calibrate_one, tasks, workers=min(n_workers, max(1, len(tasks))))
    return [r for _, r in sorted(done, key=lambda item: item[0])]


@dataclass(frozen=True)
class _Task:
    index: int
    run: ExperimentRun
    seed: np.random.SeedSequence
    mode: str
    arl0: float
    stretch: float
    max_samples: float
    n_boot: int
    case: PaperCase


def _calibrate_one(task: _Task) -> tuple[int, CalibratedRun]:
    """One rig: calibrate h1 on its stretch, then analyse its whole record at that h1."""
    from detectors import AdaptiveGLRT, calibrate_threshold

    from ._analysis import analyse_residual

    run, case, mode = task.run, task.case, task.mode
    t0 = float(run.t[0])
    n = round(task.stretch / case.dt)
    det = AdaptiveGLRT(
        case.delta, _UNBOUNDED, case.gamma0, case.exp_h1, None, window=case.window,
        n0_min=2, mode=mode,
    )  # fmt: skip
    cal = calibrate_threshold(
        det, run.residual[:n], arl0=task.arl0, fs=1.0 / case.dt, seed=task.seed,
        max_samples=task.max_samples, n_boot=task.n_boot,
    )  # fmt: skip
    h1 = float(cal.threshold)
    h = max(case.h, h1 + (case.h - case.exp_h1))
    again = analyse_residual(
        run.residual, run.fault_active, mode=mode, case=dataclasses.replace(case, h=h),
        h1=h1, fig7_end=case.exp_fault_start + case.fig7_end - case.fault_start - t0,
        t0=t0,
    )  # fmt: skip
    return task.index, CalibratedRun(
        run.seed, run.set_point, (t0, t0 + n * case.dt), cal, h1, h, h1 / 2.0, run.analysis, again
    )
