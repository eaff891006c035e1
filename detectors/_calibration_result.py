"""The one family of threshold calibration results, and the one way to check them.

Every calibration result (:class:`~detectors.thresholds.GLRTThreshold` for a false-alarm
probability, :class:`~detectors.calibration.ARLCalibration` and
:class:`~detectors.data_calibration.DataCalibration` for an in-control ARL) is a
:class:`ThresholdCalibration`: a threshold for one parameter, the figure it was calibrated
for (``"pfa"`` or ``"arl0"``), the calibration's own interval of that figure, the in-control
noise it assumed, ``apply(detector)`` and ``check(detector)``.

``check`` measures the figure this threshold actually gives on independent simulated
in-control data (the calibration's own noise model; seeds are the caller's, so use one
independent of the calibration's) and tests it against the calibration's interval: one
:class:`CalibrationCheck` row. :func:`detectors.check_calibration` is calibrate-then-check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from . import _arl_sim as sim
from ._arl_measure import measure_arl0
from ._checks import confidence_level, integer, positive
from ._random import generator
from .proportion import clopper_pearson

__all__ = ["CalibrationCheck", "ThresholdCalibration"]

COLUMNS = [
    "figure",
    "nominal",
    "threshold",
    "calibration_low",
    "calibration_high",
    "realised",
    "realised_low",
    "realised_high",
    "method",
    "passed",
]


@dataclass(frozen=True)
class CalibrationCheck:
    """Nominal against realised false-alarm figures of one detector.

    Attributes
    ----------
    detector : str
        ``repr`` of the checked detector.
    threshold_param : str
    rows : pandas.DataFrame
        One row per figure: ``figure`` (``"arl0"`` [samples] or ``"pfa"``), ``nominal``,
        ``threshold`` (calibrated value), ``calibration_low/high`` (the calibration's own
        interval of the figure at that threshold), ``realised`` with
        ``realised_low/high`` (independent measurement), ``method``, ``passed``.
    confidence : float
    """

    detector: str
    threshold_param: str
    rows: pd.DataFrame
    confidence: float

    @property
    def passed(self) -> bool:
        """True if every row passed."""
        return bool(self.rows["passed"].all())

    def to_frame(self) -> pd.DataFrame:
        """The table."""
        return self.rows

    def summary(self) -> str:
        """The table as text, with the verdict."""
        with pd.option_context("display.width", 160, "display.max_columns", 20):
            table = self.rows.to_string(index=False, float_format=lambda v: f"{v:.4g}")
        verdict = "PASSED" if self.passed else "FAILED"
        return f"calibration check of {self.detector} ({self.threshold_param}): {verdict}\n{table}"

    def plot(self, *, ax: Any = None) -> Any:
        """Realised against nominal (log-log), with intervals and the identity line."""
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (4.5, 4))
        r = self.rows
        ax.errorbar(
            r["nominal"],
            r["realised"],
            yerr=[r["realised"] - r["realised_low"], r["realised_high"] - r["realised"]],
            fmt="o",
            capsize=3,
        )
        lo = float(min(r["nominal"].min(), r["realised_low"].min()))
        hi = float(max(r["nominal"].max(), r["realised_high"].max()))
        ax.plot([lo, hi], [lo, hi], "k:", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("nominal")
        ax.set_ylabel("realised")
        return fig


def _log_se(low: float, high: float, conf: float) -> float:
    z = float(stats.norm.isf(0.5 * (1.0 - conf)))
    if not (low > 0 and math.isfinite(high)):
        return math.inf
    return (math.log(high) - math.log(low)) / (2.0 * z)


class ThresholdCalibration:
    """Base of the calibration results: a threshold, what it was calibrated for, a check.

    Subclasses are frozen dataclasses with the fields ``threshold_param`` (str),
    ``threshold`` (float), ``confidence`` and ``method`` (str), and define :attr:`figure`,
    :attr:`nominal` and :attr:`nominal_interval` (by default the ARL0 results' ``arl0_target``,
    ``arl0_low`` and ``arl0_high``); a ``noise`` field, where they have one, is
    the in-control model the calibration assumed (:meth:`noise_model`; white otherwise).
    """

    threshold_param: str
    threshold: float
    confidence: float
    method: str

    #: ``"arl0"`` (in-control ARL [samples]) or ``"pfa"`` (alarm probability per record)
    figure: str = "arl0"

    # the ARL0 results' fields, read by the defaults below (a pfa result overrides them)
    arl0_target: float
    arl0_low: float
    arl0_high: float

    @property
    def nominal(self) -> float:
        """The figure the threshold was calibrated for (ARL0 [samples] or a probability)."""
        return self.arl0_target

    @property
    def nominal_interval(self) -> tuple[float, float]:
        """The calibration's interval of the figure at ``threshold`` (NaN where unstated)."""
        return self.arl0_low, self.arl0_high

    def noise_model(self) -> Any:
        """The in-control noise the calibration assumed (its ``noise``, else white)."""
        noise = getattr(self, "noise", None)
        return sim.WhiteNoise() if noise is None else noise

    def apply(self, detector: Any) -> Any:
        """A copy of ``detector`` with the calibrated threshold."""
        return sim.with_threshold(detector, self.threshold_param, self.threshold)

    def check(
        self,
        detector: Any = None,
        *,
        seed: Any = None,
        n_runs: int = 1000,
        confidence: float = 0.99,
        max_samples: float = 2e7,
    ) -> CalibrationCheck:
        """Measure the figure this threshold gives on independent in-control data.

        Parameters
        ----------
        detector : detector instance
            The detector the threshold is for (its threshold is replaced by ``apply``).
            Needed for an ``arl0`` calibration; a ``pfa`` one of the GLRT scan needs none.
        seed : None, int, SeedSequence or numpy.random.Generator
            Use one independent of the calibration's.
        n_runs : int
            Simulated runs (>= 100); an ``arl0`` check shortens them to fit ``max_samples``.
        confidence : float
            Level of the measured interval and of the two-sided test (as
            :func:`detectors.check_calibration`: a correct threshold fails 1 % of seeds).
        max_samples : float
            Simulated samples an ``arl0`` check may spend.

        Returns
        -------
        CalibrationCheck
            One row; ``passed`` when the realised figure is consistent with the nominal one
            given the calibration's interval and the measurement's.
        """
        conf = confidence_level(confidence)
        runs = integer(n_runs, "n_runs", minimum=100)
        budget = positive(max_samples, "max_samples")
        if self.figure == "pfa":
            row = self._pfa_row(seed, runs, conf)
            return CalibrationCheck(repr(self), self.threshold_param, _frame(row), conf)
        if detector is None:
            raise ValueError("check of an ARL0 calibration needs the detector it is for")
        row = self._arl_row(self.apply(detector), seed, runs, conf, budget)
        return CalibrationCheck(repr(detector), self.threshold_param, _frame(row), conf)

    def _arl_row(
        self, tuned: Any, seed: Any, runs: int, conf: float, budget: float
    ) -> dict[str, Any]:
        arl0 = self.nominal
        lo, hi = self.nominal_interval
        length = max(sim.BASE, int(8 * arl0) // sim.BASE * sim.BASE)
        if runs * length > budget:
            runs = max(100, int(budget // length))
        got = measure_arl0(
            tuned,
            seed=seed,
            method="alarms",
            n_runs=runs,
            run_length=length,
            max_samples=max(budget, runs * length),
            confidence=conf,
            noise=self.noise_model(),
        )
        exact = self.method == "markov-chain"  # the chain's numerical error is negligible
        se = math.hypot(
            0.0 if exact else _log_se(lo, hi, self.confidence),
            _log_se(got.ci_low, got.ci_high, conf),
        )
        z = float(stats.norm.isf(0.5 * (1.0 - conf)))
        ok = math.isfinite(got.arl) and abs(math.log(got.arl) - math.log(arl0)) <= z * se
        return _row(
            "arl0", arl0, self.threshold, lo, hi, got.arl, got.ci_low, got.ci_high, self.method, ok
        )

    def _pfa_row(self, seed: Any, runs: int, conf: float) -> dict[str, Any]:
        maxima = self._null_maxima(generator(seed), runs)
        hits = int(np.count_nonzero(maxima > self.threshold))
        r_lo, r_hi = clopper_pearson(hits, runs, conf)
        lo, hi = self.nominal_interval
        p_lo = self.nominal if not math.isfinite(lo) else lo
        p_hi = self.nominal if not math.isfinite(hi) else hi
        # realised count against Binomial(runs, p) for p anywhere in the calibration's interval
        ok = (
            stats.binom.ppf(0.5 * (1 - conf), runs, p_lo)
            <= hits
            <= stats.binom.ppf(0.5 * (1 + conf), runs, p_hi)
        )
        return _row(
            "pfa", self.nominal, self.threshold, lo, hi, hits / runs, r_lo, r_hi,
            f"{self.method}; checked on {runs} independent records", bool(ok),
        )  # fmt: skip

    def _null_maxima(self, rng: np.random.Generator, runs: int) -> np.ndarray:
        """Largest in-control statistic of each of ``runs`` records (``pfa`` results)."""
        raise NotImplementedError


def _row(*values: Any) -> dict[str, Any]:
    return dict(zip(COLUMNS, values, strict=True))


def _frame(row: dict[str, Any]) -> pd.DataFrame:
    return pd.DataFrame([row], columns=COLUMNS)
