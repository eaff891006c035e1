"""Model-bank fault isolator for active diagnosis of the NHMS (one episode).

Why a model bank: passively, a leakage change and valve / supply actuator faults move the one
flow balance the same way (structural analysis, docs/structural.md), and at rest a valve gain
g is even *exactly* a leakage change ``cL (1/g - 1)``. What separates them is how their
signatures depend on the inputs: leakage acts through ``cL pL``, a valve gain through
``x_v sqrt(p - pL)`` and a supply bias through ``x_v / sqrt(p - pL)``, and each changes the
pressure dynamics (pole and input gain) differently. A model of each hypothesis, driven by the
applied inputs, predicts these responses along the actual trajectory.

:class:`FaultIsolator` is one episode of :class:`~nhms_env.envs.batch_isolator.
BatchFaultIsolator`, whose module docstring lists the approximations it makes.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..params import NHMSParameters
from ..simulator import SensorNoise
from .batch_isolator import DEFAULT_NUISANCE, BatchFaultIsolator, _most_probable
from .fault_sampler import HYPOTHESES

__all__ = ["DEFAULT_NUISANCE", "BatchFaultIsolator", "FaultIsolator", "_most_probable"]


class FaultIsolator:
    """Belief over :data:`HYPOTHESES` from the measured outputs and the applied inputs.

    Parameters
    ----------
    params : NHMSParameters
        The nominal model (the bank's copies use it; the true plant may differ).
    dt : float
        Sample interval, s.
    valve, supply : float
        Operating point (initial commands), m and bar.
    noise : SensorNoise
        Nominal measurement noise (the likelihood's covariance).
    magnitudes : mapping, optional
        ``kind -> (low, high)`` magnitude ranges (units of :class:`FaultSampler`); default
        :data:`DEFAULT_MAGNITUDES`. The magnitude prior is uniform on the range widened by a
        quarter on each side.
    prior : mapping, optional
        Prior probability of each hypothesis (default uniform over :data:`HYPOTHESES`).
    nuisance : mapping, optional
        Relative standard deviation of the uncertain plant parameters ``cL``, ``flow_gain``
        and ``beta`` (log-normal prior, integrated out); default :data:`DEFAULT_NUISANCE`
        (0.1, 0.05, 0.1). ``{}`` trusts the nominal model exactly.
    onset_prior : float
        Prior probability that a fault predates the episode (the plant starts at its faulty
        equilibrium); the rest goes to an onset during the episode (estimated by detection).
    temperature : float
        Fixed factor on the data-driven temper (dispersion x AR(1) autocorrelation time of the
        best model's residual); 1 by default.
    cusum_k, cusum_h : float
        Allowance and threshold (sigma units of the standardised innovation) of the four
        one-sided detection CUSUMs (``detectors.CUSUM``).
    confidence : float
        Belief ``1 - alpha`` a fault hypothesis must hold, after detection, to be isolated.
    min_dwell : int
        Consecutive samples the belief must stay >= ``confidence`` before isolation.
    max_rebuilds : int
        Onset re-estimations per episode (each later alarm moves the onset estimate).
    evidence_error : float
        Relative uncertainty of each log Bayes factor (model error of the approximations):
        the belief is the moderated softmax of the log posteriors (0: plain softmax).
    num_threads : int or None
        numba threads for the bank's stepper.
    """

    hypotheses = HYPOTHESES

    def __init__(
        self,
        params: NHMSParameters,
        dt: float,
        valve: float,
        supply: float,
        noise: SensorNoise,
        *,
        magnitudes: Mapping[str, tuple[float, float]] | None = None,
        prior: Mapping[str, float] | None = None,
        nuisance: Mapping[str, float] | None = None,
        onset_prior: float = 0.5,
        temperature: float = 1.0,
        cusum_k: float = 0.5,
        cusum_h: float = 10.0,
        confidence: float = 0.95,
        min_dwell: int = 20,
        max_rebuilds: int = 3,
        evidence_error: float = 0.05,
        num_threads: int | None = 1,
    ) -> None:
        self.batch = BatchFaultIsolator(
            1, params, dt, valve, supply, noise, magnitudes=magnitudes, prior=prior,
            nuisance=nuisance, onset_prior=onset_prior, temperature=temperature,
            cusum_k=cusum_k, cusum_h=cusum_h, confidence=confidence, min_dwell=min_dwell,
            max_rebuilds=max_rebuilds, evidence_error=evidence_error, num_threads=num_threads,
        )  # fmt: skip
        self.params = params
        self.dt = dt
        self.noise = noise
        self.magnitudes = self.batch.magnitudes
        self.temperature = self.batch.temperature
        self.confidence = self.batch.confidence
        self.min_dwell = self.batch.min_dwell
        self._v = np.zeros(1)
        self._s = np.zeros(1)
        self._y = np.zeros((1, 2))

    @classmethod
    def of_batch(cls, batch: BatchFaultIsolator) -> FaultIsolator:
        """A view of episode 0 of a batch (the env's isolator), sharing its state."""
        self = cls.__new__(cls)
        self.batch = batch
        self.params, self.dt, self.noise = batch.params, batch.dt, batch.noise
        self.magnitudes = batch.magnitudes
        self.temperature = batch.temperature
        self.confidence = batch.confidence
        self.min_dwell = batch.min_dwell
        self._v = np.zeros(1)
        self._s = np.zeros(1)
        self._y = np.zeros((1, 2))
        return self

    def reset(self) -> None:
        """Restart the bank at the operating point's equilibria and forget all evidence."""
        self.batch.reset()

    def step(self, valve: float, supply: float) -> None:
        """Advance the bank by one sample under the applied commands (m, bar)."""
        self._v[0] = valve
        self._s[0] = supply
        self.batch.step(self._v, self._s)

    def observe(self, y1: float, y2: float) -> np.ndarray:
        """Score the measurements of the current sample; returns the belief (a fresh array)."""
        self._y[0, 0] = y1
        self._y[0, 1] = y2
        return self.batch.observe(self._y)[0]

    @property
    def belief(self) -> np.ndarray:
        """Current belief over :data:`HYPOTHESES` (a copy)."""
        return self.batch.belief[0].copy()

    @property
    def decision(self) -> str:
        """The most probable hypothesis (ties: the first in :data:`HYPOTHESES`).

        Hypotheses the data cannot tell apart (a friction fault while the plant rests) get
        beliefs equal up to rounding; the first of them in :data:`HYPOTHESES` order is named,
        so no_fault wins over a fault without evidence, whatever the rounding.
        """
        return HYPOTHESES[_most_probable(self.batch.belief[0])]

    @property
    def detected(self) -> bool:
        """True once a detection CUSUM has alarmed (latched)."""
        return bool(self.batch.detected[0])

    @property
    def detection_step(self) -> int | None:
        """Sample index of the detection, or None."""
        k = int(self.batch.detection_step[0])
        return None if k < 0 else k

    @property
    def onset_step(self) -> int | None:
        """Estimated onset (sample index: the alarming CUSUM's last zero + 1), or None."""
        k = int(self.batch.onset_step[0])
        return None if k < 0 else k

    @property
    def isolation_step(self) -> int | None:
        """Sample index of the first isolation, or None."""
        k = int(self.batch.isolation_step[0])
        return None if k < 0 else k

    @property
    def isolated(self) -> str | None:
        """The hypothesis named at the first isolation, or None."""
        j = int(self.batch.isolated[0])
        return None if j < 0 else HYPOTHESES[j]

    @property
    def n_samples(self) -> int:
        """Samples scored since the last reset."""
        return int(self.batch.n_samples[0])

    @property
    def temper(self) -> float:
        """Current quasi-likelihood temper T (>= temperature)."""
        return float(self.batch.temper[0])

    @property
    def dispersion(self) -> float:
        """Residual mean square of the best model in noise units (>= 1)."""
        return float(self.batch.dispersion[0])

    @property
    def rho(self) -> float:
        """Lag-1 autocorrelation of the best model's residual, clipped to [0, 0.999]."""
        return float(self.batch.rho[0])

    @property
    def nuisance_estimate(self) -> dict[str, float]:
        """Posterior-mean factor of each nuisance parameter under no fault (true / nominal)."""
        bank = self.batch.bank
        d = bank.centre[0] + self.batch._dhat[0]
        return {k: float(np.exp(v)) for k, v in zip(bank.names, d, strict=True)}

    def magnitude_estimates(self) -> dict[str, float]:
        """Maximum-likelihood magnitude of each fault kind (units of :class:`FaultSampler`)."""
        return self.batch.magnitude_estimates(0)
