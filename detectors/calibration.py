"""Streams calibrated to an in-control average run length (ARL0).

:func:`threshold_for_arl` returns the value of a detector's threshold parameter
(``detector.threshold_param``) that gives in-control ARL ``arl0`` samples: under white
standard normal input (the detector's own standardisation, ``mu0`` and ``sigma``, applies),
a run length counting the samples from a fresh detector (after ``reset()``) up to and
including its first alarm, warm-up included. :func:`calibrate_arl` returns the same with
its uncertainty, and :func:`measure_arl0` the ARL0 a configured detector actually has.

How (``method="auto"``):

``"markov-chain"``
    :class:`CUSUM` (the class itself): Brook & Evans' chain, exact to about 1e-5 relative
    per side, two sides combined as in :func:`detectors.cusum_arl` (within 0.2% of
    simulation). Two-sided ``k = 0.5``, ARL0 465 gives ``h = 4.9991``.
``"direct"``
    Other ``threshold_crossing`` detectors when ``4 arl0`` samples per run fit at least 200
    runs into ``max_samples``: one pass per run with the threshold at ``inf`` gives every
    threshold's run length; the estimate and its exact interval are model-free apart from
    memorylessness of the censored tail.
``"tail-fit"``
    Longer ARL0 (operational rates: one hour at 1 kHz is 3.6e6 samples): a generalised
    Pareto fit to block maxima of threshold-free runs, extrapolated to the target
    (:mod:`detectors._arl_tail`); validated against direct simulation in the tests and
    docs/calibration.md.
``"search"``
    Detectors without ``threshold_crossing``: bisection on the threshold, every step
    simulated on the same seeds (common random numbers).

``client`` (a ``dask.distributed.Client``) spreads the runs over a cluster; run ``i`` always
uses the ``i``-th child of the seed, so the result equals the local one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import optimize

from . import _arl_sim as sim
from . import _arl_tail as tail
from ._arl_measure import (
    DEFAULT_MAX_SAMPLES,
    check_arl0,
    current_threshold,
    cusum_arl_of,
    is_plain_cusum,
    measure_arl0,
    round_length,
    simulation_design,
    threshold_name,
)
from ._calibration_result import ThresholdCalibration
from ._checks import confidence_level, integer, positive
from ._random import seed_sequence
from .arl import ARLEstimate, arl_interval

__all__ = ["ARLCalibration", "calibrate_arl", "measure_arl0", "threshold_for_arl"]

#: default simulation budget (samples) of the simulated methods
_METHODS = ("auto", "markov-chain", "direct", "tail-fit", "search")
_SEARCH_RUNS = 300


@dataclass(frozen=True)
class ARLCalibration(ThresholdCalibration):
    """A detector threshold calibrated to an in-control ARL, with its uncertainty.

    Attributes
    ----------
    detector : str
        ``repr`` of the detector that was calibrated.
    threshold_param : str
        Name of the calibrated parameter.
    threshold : float
        Its calibrated value.
    arl0_target : float
        Requested ARL0 [samples].
    arl0, arl0_low, arl0_high : float
        Estimated ARL0 at ``threshold`` and its interval [samples] (all equal for the
        Markov chain, whose numerical error is negligible).
    threshold_low, threshold_high : float
        Interval of thresholds whose ARL0 could be ``arl0_target`` (NaN where unavailable).
    confidence : float
    method : str
        ``"markov-chain"``, ``"direct"``, ``"tail-fit"`` or ``"search"``.
    n_runs, run_length, samples : int
        Simulated runs, samples per run and in total (0 for the chain).
    warmup : int
        Samples at the start of a run in which the statistic did not move.
    block_length : int
        Block length of the tail fit [samples] (0 otherwise).
    curve_threshold, curve_arl : ndarray
        ARL0 [samples] against threshold around the result, for :meth:`plot`.
    noise : noise model or None
        The ``noise=`` it was calibrated under (None: white); ``check()`` measures under it.
    """

    detector: str
    threshold_param: str
    threshold: float
    arl0_target: float
    arl0: float
    arl0_low: float
    arl0_high: float
    threshold_low: float
    threshold_high: float
    confidence: float
    method: str
    n_runs: int = 0
    run_length: int = 0
    samples: int = 0
    warmup: int = 0
    block_length: int = 0
    curve_threshold: NDArray = field(default_factory=lambda: np.zeros(0))
    curve_arl: NDArray = field(default_factory=lambda: np.zeros(0))

    noise: Any = None

    def to_frame(self) -> pd.DataFrame:
        """One-row table of the scalar fields."""
        row = {k: v for k, v in self.__dict__.items() if not k.startswith("curve_")}
        row.pop("noise")
        return pd.DataFrame([row])

    def summary(self) -> str:
        """The calibrated threshold and its accuracy, as text."""
        pct = f"{100 * self.confidence:g}%"
        text = (
            f"{self.detector}: {self.threshold_param} = {self.threshold:.5g} for ARL0 = "
            f"{self.arl0_target:.5g} samples ({self.method})\n  estimated ARL0 {self.arl0:.5g},"
            f" {pct} interval [{self.arl0_low:.5g}, {self.arl0_high:.5g}]"
        )
        if math.isfinite(self.threshold_low) or math.isfinite(self.threshold_high):
            text += (
                f"; threshold {pct} interval [{self.threshold_low:.5g}, {self.threshold_high:.5g}]"
            )
        if self.samples:
            text += (
                f"\n  {self.n_runs} runs of {self.run_length} samples ({self.samples:.3g} in all)"
            )
        return text

    def plot(self, *, ax: Any = None) -> Any:
        """ARL0 against the threshold (log scale), the result marked."""
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (6, 3.5))
        if self.curve_threshold.size:
            ax.plot(self.curve_threshold, self.curve_arl, lw=1.0)
        ax.errorbar(
            [self.threshold],
            [self.arl0],
            yerr=[[self.arl0 - self.arl0_low], [self.arl0_high - self.arl0]],
            fmt="o",
            capsize=4,
        )
        ax.axhline(self.arl0_target, color="k", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel(self.threshold_param)
        ax.set_ylabel("ARL0 [samples]")
        return fig


def _calibrate_cusum(detector: Any, arl0: float, confidence: float) -> ARLCalibration:
    def f(h: float) -> float:
        return math.log(cusum_arl_of(detector, h)) - math.log(arl0)

    lo, hi = 1e-6, 1.0
    if f(lo) > 0:
        raise ValueError(
            f"arl0 = {arl0} is below the CUSUM's ARL at h -> 0 ({math.exp(f(lo)) * arl0:.4g})"
        )
    while f(hi) < 0:
        hi *= 2.0
    h = float(optimize.brentq(f, lo, hi, xtol=1e-7, rtol=1e-10))
    a = cusum_arl_of(detector, h)
    grid = np.linspace(0.8 * h, 1.2 * h, 9)
    return ARLCalibration(
        repr(detector), "h", h, arl0, a, a, a, h, h, confidence, "markov-chain",
        curve_threshold=grid, curve_arl=np.array([cusum_arl_of(detector, g) for g in grid]),
    )  # fmt: skip


def _validated_clone(detector: Any, name: str, value: float, arl0: float) -> Any:
    try:
        return sim.with_threshold(detector, name, value)
    except ValueError as exc:
        raise ValueError(
            f"ARL0 = {arl0:.5g} samples needs {name} = {value:.5g} for "
            f"{type(detector).__name__}, which it refuses ({exc}); ask for a shorter ARL0 or "
            "raise the detector's bound (for AdaptiveGLRT, h >= h1)"
        ) from exc


def _check_bounded(runs: list[sim.RunData], name: str, arl0: float, conf: float) -> bool:
    """True if the statistic has an upper bound that several runs reached (an atom at the
    top, as the clipped g of AdaptiveGLRT has at h); raises ValueError when ``arl0`` needs
    a threshold at or above it."""
    tops = np.array([r.record_v[-1] for r in runs])
    top = float(tops.max())
    reached = int(np.count_nonzero(tops == top))
    if reached < 2:
        return False
    best = tail.direct_estimate(runs, float(np.nextafter(top, -np.inf)), conf)
    if best.ci_high < arl0:
        raise ValueError(
            f"the statistic never exceeds {top:.5g} (reached in {reached} runs), so no {name} "
            f"at or above it alarms: the longest finite ARL0 is about {best.arl:.4g} samples "
            f"({100 * conf:g}% interval [{best.ci_low:.4g}, {best.ci_high:.4g}]), below the "
            f"requested {arl0:.5g}; raise the detector's bound (for AdaptiveGLRT, h)"
        )
    return True


def _directly_reached(runs: list[sim.RunData], arl0: float, conf: float) -> bool:
    """True if half the runs or more alarm at the threshold the direct estimate gives."""
    found = tail.direct_threshold(runs, arl0, conf)
    return found is not None and 2 * tail.direct_estimate(runs, found[0], conf).n_alarms >= len(
        runs
    )


def _direct_curve(
    runs: list[sim.RunData], lo: float, hi: float, conf: float
) -> tuple[NDArray, NDArray]:
    grid = np.linspace(lo, hi, 11)
    return grid, np.array([tail.direct_estimate(runs, g, conf).arl for g in grid])


def _simulated(
    detector: Any,
    name: str,
    arl0: float,
    design: tuple[str, int, int],
    root: np.random.SeedSequence,
    confidence: float,
    client: Any,
    noise: Any,
    forced: bool = False,
) -> ARLCalibration:
    mode, n_runs, length = design
    runs = sim.simulate(
        sim.never_alarming(detector, name), root, n_runs, length, noise, client=client
    )
    warm = tail.warmup_of(runs)
    if arl0 <= warm + 1:
        raise ValueError(
            f"arl0 = {arl0:.5g} samples is within the detector's warm-up of {warm} samples, in "
            "which it cannot alarm"
        )
    block = 0
    if _check_bounded(runs, name, arl0, confidence):
        mode = "direct"
    if mode == "tail-fit" and not forced and _directly_reached(runs, arl0, confidence):
        mode = "direct"
    if mode == "direct":
        found = tail.direct_threshold(runs, arl0, confidence)
        if found is None:
            raise ValueError(
                f"arl0 = {arl0:.5g} samples is shorter than the ARL of every threshold the "
                "simulated statistic reached"
            )
        h, h_lo, h_hi = found
        est = tail.direct_estimate(runs, h, confidence)
        lo = h_lo if math.isfinite(h_lo) else 0.9 * h
        grid, curve = _direct_curve(runs, lo, h_hi if math.isfinite(h_hi) else 1.1 * h, confidence)
    else:
        fit = tail.fit_tail(runs)
        h, h_lo, h_hi = fit.threshold(arl0, confidence)
        est = fit.estimate(h, confidence)
        block = fit.block
        grid = np.linspace(fit.u, max(h_hi, h) if math.isfinite(h_hi) else h, 11)
        curve = np.array([fit.estimate(g, confidence).arl for g in grid])
    _validated_clone(detector, name, h, arl0)
    return ARLCalibration(
        repr(detector), name, h, arl0, est.arl, est.ci_low, est.ci_high, h_lo, h_hi,
        confidence, mode, n_runs, length, n_runs * length, warm, block, grid, curve,
    )  # fmt: skip


def _search(
    detector: Any,
    name: str,
    arl0: float,
    design: tuple[int, int],
    root: np.random.SeedSequence,
    confidence: float,
    client: Any,
    noise: Any,
) -> ARLCalibration:
    n_runs, length = design

    def arl_at(h: float) -> ARLEstimate:
        det = _validated_clone(detector, name, h, arl0)
        rl = np.array(sim.simulate(det, root, n_runs, length, noise, free=False, client=client))
        cens = rl < 0
        return arl_interval(np.where(cens, length, rl), confidence, censored=cens)

    h0 = current_threshold(detector, name)
    lo = hi = h0 if math.isfinite(h0) and h0 > 0 else 1.0
    if arl_at(lo).arl < arl0:
        for _ in range(60):
            lo, hi = hi, 2.0 * hi
            if arl_at(hi).arl >= arl0:
                break
    else:
        for _ in range(60):
            hi, lo = lo, 0.5 * lo
            if arl_at(lo).arl < arl0:
                break
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if arl_at(mid).arl >= arl0:
            hi = mid
        else:
            lo = mid
        if hi / lo - 1.0 < 1e-4:
            break
    est = arl_at(hi)
    return ARLCalibration(
        repr(detector), name, hi, arl0, est.arl, est.ci_low, est.ci_high, math.nan, math.nan,
        confidence, "search", n_runs, length, n_runs * length,
    )  # fmt: skip


def calibrate_arl(
    detector: Any,
    arl0: float,
    *,
    seed: Any = None,
    method: str = "auto",
    n_runs: int | None = None,
    run_length: int | None = None,
    max_samples: float = DEFAULT_MAX_SAMPLES,
    confidence: float = 0.95,
    client: Any = None,
    noise: Any = None,
) -> ARLCalibration:
    """Calibrate a detector's threshold to an in-control ARL; the result carries its accuracy.

    Parameters
    ----------
    detector : detector instance
        A configured detector with a ``threshold_param`` (any protocol-conforming one; it
        needs ``clone`` or ``set_params`` to change the threshold, ``reset`` and ``run``).
    arl0 : float
        Target in-control ARL [samples] (module docstring for the run-length convention).
    seed : None, int, SeedSequence or numpy.random.Generator
        Root of the simulation's seeds; the same seed gives the same threshold.
    method : {"auto", "markov-chain", "direct", "tail-fit", "search"}
        See the module docstring; ``"auto"`` picks the first that applies (and reads the
        result directly when the tail-fit design's runs reach ``arl0`` in half of them).
    n_runs, run_length : int, optional
        Simulation design (defaults: 1000 runs of ``4 arl0`` samples for ``"direct"``, 200
        runs sharing ``max_samples`` for ``"tail-fit"``, 300 runs for ``"search"``).
    max_samples : float
        Budget of simulated samples; a design above it is refused with a ValueError that
        states its size. The default 1.5e7 takes about a minute for a windowed GLRT with
        1200 candidates on a quiet two-core machine (2.5e5 samples/s).
    confidence : float
        Level of the reported intervals.
    client : dask.distributed.Client, optional
        Run the simulation on this cluster.
    noise : object, optional
        In-control input other than white standard normal noise: an object with
        ``start(rng) -> state`` and ``sample(rng, n, state) -> (samples, state)`` (see
        :func:`detectors.calibrate_threshold`).

    Returns
    -------
    ARLCalibration
    """
    name = threshold_name(detector)
    target = check_arl0(arl0)
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    conf = confidence_level(confidence)
    budget = positive(max_samples, "max_samples")
    root = seed_sequence(seed)
    if method == "markov-chain" or (
        method == "auto" and noise is None and is_plain_cusum(detector)
    ):
        if not (is_plain_cusum(detector) and noise is None):
            raise ValueError("method='markov-chain' applies to CUSUM under white noise only")
        return _calibrate_cusum(detector, target, conf)
    white = sim.WhiteNoise() if noise is None else noise
    crossing = bool(getattr(detector, "threshold_crossing", False))
    if method == "search" or (method == "auto" and not crossing):
        runs = _SEARCH_RUNS if n_runs is None else integer(n_runs, "n_runs", minimum=10)
        length = round_length(4.0 * target if run_length is None else run_length)
        cost = 40.0 * runs * target
        if cost > budget:
            raise ValueError(
                f"calibrating {type(detector).__name__} (no threshold_crossing) to ARL0 = "
                f"{target:.5g} by search needs about {cost:.3g} simulated samples, above "
                f"max_samples = {budget:.3g}; raise max_samples, lower n_runs, or declare "
                "threshold_crossing = True if its statistic allows it"
            )
        cal = _search(detector, name, target, (runs, length), root, conf, client, white)
        return replace(cal, noise=noise)
    if not crossing:
        raise ValueError(f"method={method!r} needs a threshold_crossing detector")
    design = simulation_design(target, method, n_runs, run_length, budget)
    if design[1] * design[2] > budget:
        raise ValueError(
            f"{design[1]} runs of {design[2]} samples ({float(design[1]) * design[2]:.3g} "
            f"samples) exceed max_samples = {budget:.3g}"
        )
    cal = _simulated(
        detector, name, target, design, root, conf, client, white, forced=method != "auto"
    )
    return replace(cal, noise=noise)


def threshold_for_arl(detector: Any, arl0: float, *, seed: Any = None, **kwargs: Any) -> float:
    """The value of ``detector.threshold_param`` that gives in-control ARL ``arl0`` samples.

    ``calibrate_arl(detector, arl0, seed=seed, **kwargs).threshold``; see
    :func:`calibrate_arl` for the options (``method``, ``max_samples``, ``client``, ...).
    """
    return calibrate_arl(detector, arl0, seed=seed, **kwargs).threshold
