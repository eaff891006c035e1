"""Thresholds calibrated on a fault-free stretch of the user's own residual.

A model residual is rarely white unit-variance noise on a real rig: it is coloured by
unmodelled dynamics and its level and spread differ from the model's. The calibration
learns the in-control behaviour from the recording itself:

1. an autoregressive model ``x_t - m = sum_i phi_i (x_{t-i} - m) + e_t`` is fitted to the
   stretch (Yule-Walker equations, Levinson-Durbin recursion), its order ``p`` the one of
   ``0 .. max_order`` with the smallest Schwarz criterion (BIC) ``n ln s2_p + p ln n``
   (``s2_p`` the order-``p`` innovation variance, ``n`` the stretch's length). BIC is
   consistent: on a true AR(p) it picks ``p`` with probability tending to one, where AIC
   keeps a fixed chance of overfitting (on 4000-sample AR(1) stretches AIC picked orders up
   to 16, each spurious order a noisier model and threshold); the tests check the choice
   and the interval's coverage across true orders 0 to 3;
2. in-control streams are simulated from it with innovations resampled from the fitted
   ones (the AR sieve bootstrap: Kreiss 1992, Buhlmann 1997), so a non-Gaussian innovation
   law is kept;
3. the threshold for ``arl0`` is found on those streams (:func:`detectors.calibrate_arl`);
4. honest uncertainty: the model is itself estimated from a finite stretch. ``n_boot``
   parametric-bootstrap stretches of the same length are drawn from the fitted model,
   refitted, and the ARL0 of the calibrated threshold is measured under each refit. In
   log ARL, the ARL0 on the real process is the calibration's estimate plus a model error
   distributed (the bootstrap principle) as the refits' ARL0 about the fitted model's;
   the interval is normal in log ARL with the calibration's own variance and the
   refits' variance (which also holds their simulation noise) added.

The model assumes the stretch is stationary and its dependence is captured by an AR
process of modest order (up to ``max_order``); long-memory or strongly nonlinear
residuals need a longer stretch or a different model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import signal, stats

from . import _arl_sim as sim
from ._calibration_result import ThresholdCalibration
from ._checks import as_signal, confidence_level, integer, positive
from ._random import seed_sequence
from .arl import arl0_samples
from .calibration import DEFAULT_MAX_SAMPLES, calibrate_arl, measure_arl0

__all__ = ["ARNoise", "DataCalibration", "calibrate_threshold"]


@dataclass(frozen=True)
class ARNoise:
    """An AR(p) in-control process with resampled innovations (the calibration's noise).

    Attributes
    ----------
    mean : float
        Process mean (unit of the residual).
    phi : ndarray
        AR coefficients ``phi_1 .. phi_p`` (empty for white noise).
    innovations : ndarray
        Centred innovations to resample (unit of the residual).
    """

    mean: float
    phi: NDArray
    innovations: NDArray

    def __post_init__(self) -> None:
        # the filter's denominator and the burn-in length depend on phi only: computed once,
        # not in every simulated run's start (a root finding per run was a third of the cost
        # of a direct ARL0 measurement on short runs)
        a = np.concatenate(([1.0], -np.asarray(self.phi, dtype=float)))
        burn = 0
        if a.size > 1:
            root = float(np.abs(np.roots(a)).max())
            burn = int(min(20_000, 20 + 20 * math.log(1e-8) / math.log(max(root, 1e-3))))
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_burn", burn)

    def _filter(self, e: NDArray, past: NDArray | None) -> tuple[NDArray, NDArray]:
        p = self.phi.size
        if p == 0:
            return e, np.zeros(0)
        a: NDArray = self._a  # type: ignore[attr-defined]
        if past is None:
            y = signal.lfilter([1.0], a, e)
        else:
            # the initial state of the transposed direct form II for the past outputs (what
            # scipy.signal.lfiltic([1], a, past[::-1]) computes, the same sums in the same
            # order, without its per-call argument handling)
            recent = np.concatenate((past[::-1], np.zeros(max(0, p - past.size))))
            zi = np.zeros(p)
            for m in range(p):
                zi[m] -= np.sum(a[m + 1 :] * recent[: p - m], axis=0)
            y, _ = signal.lfilter([1.0], a, e, zi=zi)
        return y, y[-p:].copy()

    def start(self, rng: np.random.Generator) -> Any:
        """Past values from the stationary law (after a burn-in)."""
        if self.phi.size == 0:
            return None
        _, past = self._filter(rng.choice(self.innovations, self._burn), None)  # type: ignore[attr-defined]
        return past

    def sample(self, rng: np.random.Generator, n: int, state: Any) -> tuple[NDArray, Any]:
        """The next ``n`` samples of the process and its new state."""
        y, past = self._filter(rng.choice(self.innovations, n), state)
        return y + self.mean, past


def _levinson(acov: NDArray, max_order: int) -> tuple[list[NDArray], NDArray]:
    """Yule-Walker AR coefficients and innovation variances of every order up to
    ``max_order`` by the Levinson-Durbin recursion (Brockwell & Davis 1991, Sec. 5.2)."""
    phis: list[NDArray] = [np.zeros(0)]
    var = np.empty(max_order + 1)
    var[0] = acov[0]
    phi = np.zeros(0)
    for p in range(1, max_order + 1):
        k = (acov[p] - float(np.dot(phi, acov[p - 1 : 0 : -1]))) / var[p - 1]
        phi = np.concatenate((phi - k * phi[::-1], [k]))
        var[p] = var[p - 1] * (1.0 - k * k)
        phis.append(phi)
    return phis, var


def _fit_ar(x: NDArray, max_order: int) -> tuple[ARNoise, int]:
    """AR model of ``x``: Yule-Walker, order by BIC, innovations = the fitted residuals."""
    n = x.size
    mean = float(x.mean())
    d = x - mean
    spec = np.fft.rfft(d, 2 * n)
    acov = np.fft.irfft(spec * np.conj(spec))[: max_order + 1] / n
    phis, var = _levinson(acov, max_order)
    bic = n * np.log(np.maximum(var, 1e-300)) + math.log(n) * np.arange(max_order + 1)
    order = int(np.argmin(bic))
    phi = phis[order]
    if order:
        # Yule-Walker is always stationary; a root near the unit circle means the stretch
        # drifts (or holds a fault) and its memory is not identified by its length
        root = float(np.abs(np.roots(np.concatenate(([1.0], -phi)))).max())
        memory = math.inf if root >= 1.0 else -1.0 / math.log(root)
        if memory > n / 20:
            raise ValueError(
                f"the residual's fitted AR({order}) model is nearly non-stationary (memory "
                f"{memory:.3g} samples, more than a twentieth of the {n}-sample stretch): the "
                "stretch drifts or holds a fault; choose a longer stretch without trend"
            )
    innov = signal.lfilter(np.concatenate(([1.0], -phi)), [1.0], d)[order:]
    return ARNoise(mean, phi, innov - innov.mean()), order


@dataclass(frozen=True)
class DataCalibration(ThresholdCalibration):
    """A threshold calibrated on a recorded fault-free stretch.

    Attributes
    ----------
    threshold_param : str
    threshold : float
        The calibrated value.
    arl0_target : float
        Requested ARL0 [samples].
    arl0_low, arl0_high : float
        Interval [samples] of the ARL0 the threshold gives on the recorded process
        (model and simulation uncertainty, module docstring).
    confidence : float
    ar_order : int
        Order of the fitted AR model (0: white).
    noise : ARNoise
        The fitted in-control model (pass it as ``noise=`` to :func:`calibrate_arl` or
        :func:`measure_arl0` to reuse it).
    calibration : ARLCalibration
        The simulation-based calibration on the fitted model.
    bootstrap_arl0 : ndarray
        ARL0 of ``threshold`` under each refitted bootstrap model [samples].
    n_samples : int
        Length of the stretch.
    fs : float or None
        Sampling rate [Hz] if given.
    """

    threshold_param: str
    threshold: float
    arl0_target: float
    arl0_low: float
    arl0_high: float
    confidence: float
    ar_order: int
    noise: ARNoise
    calibration: Any
    bootstrap_arl0: NDArray
    n_samples: int
    fs: float | None = None

    @property
    def method(self) -> str:  # type: ignore[override]
        """How the threshold was found: the fitted AR model and the simulation's method."""
        return f"AR({self.ar_order}) model, {self.calibration.method}"

    def to_frame(self) -> pd.DataFrame:
        """One-row table (seconds as well when ``fs`` was given)."""
        row: dict[str, Any] = {
            "threshold_param": self.threshold_param,
            "threshold": self.threshold,
            "arl0_target": self.arl0_target,
            "arl0_low": self.arl0_low,
            "arl0_high": self.arl0_high,
            "confidence": self.confidence,
            "ar_order": self.ar_order,
            "n_samples": self.n_samples,
        }
        if self.fs:
            for k in ("arl0_target", "arl0_low", "arl0_high"):
                row[f"{k}_s"] = row[k] / self.fs
        return pd.DataFrame([row])

    def summary(self) -> str:
        """The threshold and the ARL0 interval it gives, as text."""
        unit = "samples" if not self.fs else "s"
        scale = 1.0 if not self.fs else 1.0 / self.fs
        return (
            f"{self.threshold_param} = {self.threshold:.5g} for ARL0 = "
            f"{self.arl0_target * scale:.5g} {unit}, calibrated on {self.n_samples} samples "
            f"(AR({self.ar_order}) model, {self.bootstrap_arl0.size} bootstrap refits): "
            f"ARL0 in [{self.arl0_low * scale:.4g}, {self.arl0_high * scale:.4g}] {unit} "
            f"({100 * self.confidence:g}%)"
        )

    def plot(self, *, ax: Any = None) -> Any:
        """Histogram of the bootstrap ARL0s (log scale) with the target and the interval."""
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (6, 3.5))
        finite = self.bootstrap_arl0[np.isfinite(self.bootstrap_arl0)]
        if finite.size:
            ax.hist(np.log10(finite), bins=min(20, max(5, finite.size // 3)))
        for v, style in ((self.arl0_target, "-"), (self.arl0_low, ":"), (self.arl0_high, ":")):
            if v > 0 and math.isfinite(v):
                ax.axvline(math.log10(v), color="k", ls=style, lw=0.9)
        ax.set_xlabel("log10 ARL0 [samples] under bootstrap models")
        return fig


def calibrate_threshold(
    detector: Any,
    residual: ArrayLike,
    *,
    arl0: float,
    fs: float | None = None,
    seed: Any = None,
    max_order: int = 30,
    n_boot: int = 40,
    confidence: float = 0.9,
    max_samples: float = DEFAULT_MAX_SAMPLES,
    client: Any = None,
    n_runs: int | None = None,
    run_length: int | None = None,
) -> DataCalibration:
    """Calibrate ``detector``'s threshold to ARL0 on a fault-free stretch of a residual.

    Parameters
    ----------
    detector : detector instance
        Configured detector with a ``threshold_param``.
    residual : array_like, shape (samples,)
        Fault-free stretch of the user's residual (any unit, coloured or not; >= 200
        samples, more is better: the interval reflects it).
    arl0 : float
        Target ARL0: samples, or seconds when ``fs`` is given.
    fs : float, optional
        Sampling rate [Hz] of the residual; then ``arl0`` is in seconds.
    seed : None, int, SeedSequence or numpy.random.Generator
    max_order : int
        Largest AR order considered by BIC (and at most a tenth of the stretch).
    n_boot : int
        Bootstrap refits for the interval (0: no interval).
    confidence : float
        Level of the ARL0 interval.
    max_samples : float
        Budget of the main calibration; each bootstrap measurement gets a twentieth of it
        (so the whole costs about ``(1 + n_boot / 20) max_samples`` simulated samples), or,
        when its ARL0 is read from a tail fit, at least the 20 runs of the warm-up plus 12
        of the main fit's blocks that a fit needs (about 1.3e6 samples for a windowed GLRT of
        1201 samples, whose blocks are four warm-ups long).
    client : dask.distributed.Client, optional
    n_runs, run_length : int, optional
        Design of the main calibration (:func:`calibrate_arl`'s; default: its own). Fewer,
        longer runs spend less of a budget on warm-ups: a windowed GLRT's tail-fit blocks
        are four warm-ups long.

    Returns
    -------
    DataCalibration
    """
    x = as_signal(residual, "residual", allow_2d=False, min_len=200)
    if float(np.std(x)) == 0.0:
        raise ValueError("residual must not be constant")
    rate = None if fs is None else positive(fs, "fs")
    target = arl0_samples(arl0, rate) if rate else positive(arl0, "arl0")
    order_cap = integer(max_order, "max_order", minimum=0)
    boots = integer(n_boot, "n_boot", minimum=0)
    conf = confidence_level(confidence)
    budget = positive(max_samples, "max_samples")
    root = seed_sequence(seed)
    noise, order = _fit_ar(x, min(order_cap, x.size // 10))
    cal = calibrate_arl(
        detector,
        target,
        seed=sim.child(root, 0),
        max_samples=budget,
        confidence=conf,
        client=client,
        noise=noise,
        n_runs=n_runs,
        run_length=run_length,
    )
    tuned = cal.apply(detector)
    share = budget / 20.0
    direct_length = math.ceil(4.0 * target / sim.BASE) * sim.BASE
    boot_runs = int(min(200, share // direct_length))
    # each refit's ARL0: direct runs when 50 or more of 4 ARL0 fit its share, else the tail fit
    design: dict[str, Any] = (
        {"n_runs": boot_runs, "run_length": direct_length, "method": "direct"}
        if boot_runs >= 50
        else _refit_tail_design(cal, share)
    )
    boot = np.empty(boots)
    for b in range(boots):
        rng = np.random.default_rng(sim.child(root, 1 + b))
        state = noise.start(rng)
        stretch, _ = noise.sample(rng, x.size, state)
        try:
            refit, _ = _fit_ar(stretch, min(order_cap, x.size // 10))
        except ValueError:  # a non-stationary refit: that replicate is dropped
            boot[b] = math.nan
            continue
        boot[b] = measure_arl0(
            tuned,
            seed=sim.child(root, 10_000 + b),
            max_samples=max(share, design.get("n_runs", 0) * design.get("run_length", 0)),
            client=client,
            noise=refit,
            **design,
        ).arl
    boot = boot[~np.isnan(boot)]
    lo, hi = _interval(cal, boot, conf)
    return DataCalibration(
        cal.threshold_param, cal.threshold, target, lo, hi, conf, order, noise, cal, boot,
        int(x.size), rate,
    )  # fmt: skip


#: runs and blocks per run of a refit's tail fit: 240 blocks, 20% above the fit's minimum of
#: 200 (``_arl_tail``), so that a refit whose memory is a little longer still fits
_REFIT_RUNS, _REFIT_BLOCKS = 20, 12


def _refit_tail_design(cal: Any, share: float) -> dict[str, Any]:
    """Runs of a refit's tail fit, from the main calibration's warm-up and block length.

    100 runs sharing the refit's share spent a warm-up on each run and, for a detector with
    a long warm-up (a windowed GLRT: blocks of four warm-ups), left each run shorter than a
    block below ~2e7 samples of budget, so every refit failed. Runs of the warm-up plus
    twelve blocks hold a fit in the fewest samples; more runs are added while the share
    allows (at most 200).
    """
    if cal.method != "tail-fit" or cal.block_length <= 0:
        return {"n_runs": 100}
    length = math.ceil((cal.warmup + (1 + _REFIT_BLOCKS) * cal.block_length) / sim.BASE)
    length *= sim.BASE
    runs = int(min(200, max(_REFIT_RUNS, share // length)))
    return {"n_runs": runs, "run_length": length}


def _interval(cal: Any, boot: NDArray, conf: float) -> tuple[float, float]:
    if boot.size < 2 or not np.all(np.isfinite(boot)):
        return math.nan, math.nan
    z = float(stats.norm.isf(0.5 * (1.0 - conf)))
    centre = math.log(cal.arl0)
    half = 0.5 * (math.log(cal.arl0_high) - math.log(cal.arl0_low))
    var_cal = (half / float(stats.norm.isf(0.5 * (1.0 - cal.confidence)))) ** 2
    logs = np.log(boot)
    # the refits scatter about the fitted model as the fitted model about the truth
    shift = float(np.mean(logs)) - math.log(cal.arl0)
    spread = math.sqrt(var_cal + float(np.var(logs, ddof=1)))
    return math.exp(centre - shift - z * spread), math.exp(centre - shift + z * spread)
