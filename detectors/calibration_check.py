"""A calibration check users can run on any detector: nominal against realised false alarms.

For each requested figure the check calibrates the detector's threshold with this package's
own machinery and then measures, on independent simulated in-control data (white standard
normal noise, seeds disjoint from the calibration's), the figure that threshold actually
gives:

``arl0``
    in-control average run length [samples] (:func:`detectors.calibrate_arl`, then
    :func:`detectors.measure_arl0` with ``method="alarms"``);
``pfa``
    probability of an alarm within the first ``n_samples`` samples after ``reset()``
    (threshold: the simulated ``1 - pfa`` quantile of the running maximum of the statistic
    for ``threshold_crossing`` detectors; realised: the fraction of independent runs that
    alarm, with a Clopper-Pearson interval).

The realised figures come from the configured detector's own alarms, so a detector that
breaks its ``threshold_crossing`` promise (an alarm that is not a statistic crossing) fails.

A row passes when the realised figure is consistent with the nominal one given both the
calibration's stated uncertainty and the measurement's (a two-sided test at
``1 - confidence`` in log ARL for ``arl0``, and on the binomial counts for ``pfa``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from . import _arl_sim as sim
from ._arl_measure import threshold_name
from ._calibration_result import COLUMNS, CalibrationCheck
from ._checks import _real, confidence_level, integer, positive
from ._random import seed_sequence
from .calibration import calibrate_arl
from .proportion import clopper_pearson

__all__ = ["CalibrationCheck", "check_calibration"]


def _arl_row(detector: Any, arl0: float, root: Any, conf: float, budget: float) -> dict[str, Any]:
    cal = calibrate_arl(
        detector, arl0, seed=sim.child(root, 0), confidence=conf, max_samples=budget
    )
    check = cal.check(
        detector, seed=sim.child(root, 1), n_runs=1000, confidence=conf, max_samples=budget
    )
    return dict(check.rows.iloc[0])


def _pfa_row(
    detector: Any, name: str, pfa: float, n: int, root: Any, conf: float, n_runs: int
) -> dict[str, Any]:
    if not getattr(detector, "threshold_crossing", False):
        raise ValueError(
            f"pfa checks need a threshold_crossing detector; {type(detector).__name__} is not"
        )
    length = math.ceil(n / sim.BASE) * sim.BASE
    free = sim.never_alarming(detector, name)
    cal_runs = sim.simulate(free, sim.child(root, 2), n_runs, length, sim.WhiteNoise())
    maxima = np.array([_max_within(r, n) for r in cal_runs])
    k = max(1, round(pfa * (n_runs + 1)))
    thr = float(np.sort(maxima)[::-1][k - 1])
    c_lo, c_hi = stats.beta.ppf([0.5 * (1 - conf), 0.5 * (1 + conf)], k, n_runs - k + 1)
    # realised: the configured detector's own alarms, not its statistic
    tuned = sim.with_threshold(detector, name, thr)
    rl = sim.simulate(tuned, sim.child(root, 3), n_runs, length, sim.WhiteNoise(), free=False)
    hits = int(sum(0 < v <= n for v in rl))
    r_lo, r_hi = clopper_pearson(hits, n_runs, conf)
    # realised count against Binomial(n_runs, p) for p anywhere in the calibration's interval
    ok = (
        stats.binom.ppf(0.5 * (1 - conf), n_runs, c_lo)
        <= hits
        <= stats.binom.ppf(0.5 * (1 + conf), n_runs, c_hi)
    )
    return {
        "figure": "pfa",
        "nominal": pfa,
        "threshold": thr,
        "calibration_low": float(c_lo),
        "calibration_high": float(c_hi),
        "realised": hits / n_runs,
        "realised_low": r_lo,
        "realised_high": r_hi,
        "method": f"order statistic of {n_runs} runs of {n} samples",
        "passed": bool(ok),
    }


def _max_within(run: sim.RunData, n: int) -> float:
    j = int(np.searchsorted(run.record_t, n, side="left"))
    return float(run.record_v[j - 1]) if j else -math.inf


def check_calibration(
    detector: Any,
    *,
    pfa: float | None = None,
    arl0: float | None = None,
    seed: Any = None,
    n_samples: int | None = None,
    n_runs: int = 4000,
    confidence: float = 0.99,
    max_samples: float = 2e7,
) -> CalibrationCheck:
    """Nominal against realised false-alarm figures for any protocol-conforming detector.

    Parameters
    ----------
    detector : detector instance
        A configured detector with a ``threshold_param``.
    pfa : float, optional
        Check the probability of an alarm within ``n_samples`` samples of a fresh start.
    arl0 : float, optional
        Check the in-control ARL [samples]. Without ``pfa`` and ``arl0``: ``arl0 = 5000``.
    seed : None, int, SeedSequence or numpy.random.Generator
    n_samples : int, optional
        Record length of the ``pfa`` check (default: the detector's ``window`` if it has
        one, else 1000).
    n_runs : int
        Runs of the ``pfa`` calibration and of its independent measurement.
    confidence : float
        Level of the intervals and of the pass test.
    max_samples : float
        Budget of each ``arl0`` calibration and measurement.

    Returns
    -------
    CalibrationCheck
        ``summary()`` (str), ``to_frame()``, ``passed``.
    """
    name = threshold_name(detector)
    conf = confidence_level(confidence)
    budget = positive(max_samples, "max_samples")
    runs = integer(n_runs, "n_runs", minimum=100)
    root = seed_sequence(seed)
    if pfa is None and arl0 is None:
        arl0 = 5000.0
    rows = []
    if arl0 is not None:
        rows.append(_arl_row(detector, positive(arl0, "arl0"), root, conf, budget))
    if pfa is not None:
        p = _real(pfa, "pfa", "a probability in (0, 1)")
        if not 0.0 < p < 1.0:
            raise ValueError(f"pfa must be a probability in (0, 1), got {pfa!r}")
        if p * runs < 10:
            raise ValueError(f"pfa = {p} needs n_runs >= {math.ceil(10 / p)} (10 expected alarms)")
        default_n = getattr(detector, "window", None)
        n = integer(
            n_samples if n_samples is not None else (default_n or 1000), "n_samples", minimum=1
        )
        rows.append(_pfa_row(detector, name, p, n, root, conf, runs))
    return CalibrationCheck(repr(detector), name, pd.DataFrame(rows, columns=COLUMNS), conf)
