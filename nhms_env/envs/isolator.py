"""Model-bank Bayesian fault isolator for active diagnosis of the NHMS.

Why a model bank: passively, a leakage change and valve / supply actuator faults move the one
flow balance the same way (structural analysis, docs/structural.md), and at rest a valve gain
g is even *exactly* a leakage change ``cL (1/g - 1)``. What separates them is how their
signatures depend on the inputs: leakage acts through ``cL pL``, a valve gain through
``x_v sqrt(p - pL)`` and a supply bias through ``x_v / sqrt(p - pL)``, and each changes the
pressure dynamics (pole and input gain) differently. A model of each hypothesis, driven by the
applied inputs, predicts these responses along the actual trajectory; the isolator scores the
measured outputs against them.

Design (docs/envs.md): for every simulated fault kind h the bank runs the nominal plant and
two faulty copies at the ends (lo, hi) of the kind's magnitude range, all stepped with the
applied commands by one :class:`nhms_env.NHMSStepper`. Per sample the predicted output shift
is fitted by ``d(theta) = S1 theta + S2 theta^2`` through those two points (exact for sensor
biases, where ``S1`` is a unit vector and ``S2 = 0``). With the measured deviation
``e = y - y_nominal`` and white Gaussian noise of known covariance ``W^-1`` the log-likelihood
ratio of (h, theta) against no fault is, summed over samples,
``b1 theta + b2 theta^2 - (a11 theta^2 + 2 a12 theta^3 + a22 theta^4) / 2`` with
``b_i = sum S_i' W e`` and ``a_ij = sum S_i' W S_j``: five running sums per hypothesis. The
log-likelihood is tempered by ``T = temperature * dispersion * (1 + rho) / (1 - rho)``, the
residual mean square (noise units) and lag-1 autocorrelation of the best-fitting hypothesis:
the signal is hundreds of noise sigma, so the bank's small, slowly varying model error would
otherwise decide (quasi-likelihood dispersion and AR(1) effective sample size). The magnitude
is then marginalised over a uniform prior on a grid covering the range (widened by a quarter
on each side), giving the log Bayes factor of each hypothesis and the belief
``pi_h BF_h(T)``. Detection uses the ``detectors`` package: two-sided CUSUMs on the
nominal-model innovations of y1 and y2 (latched). A hypothesis is isolated once its belief
has held >= ``confidence`` (1 - alpha) for ``min_dwell`` samples after detection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from detectors import CUSUM

from ..faults import Fault
from ..params import NHMSParameters
from ..simulator import SensorNoise
from ..stepper import NHMSStepper
from ._core import _Threads
from .fault_sampler import DEFAULT_MAGNITUDES, FAULT_KINDS, HYPOTHESES, make_fault

__all__ = ["FaultIsolator"]

_SIMULATED = ("leakage", "friction", "valve_actuator", "supply_actuator")
# Nominal value of each kind's magnitude (theta = magnitude - nominal is the fault parameter).
_NOMINAL = {"friction": 1.0, "valve_actuator": 1.0}
_GRID = 201


def _grid(kind: str, lo: float, hi: float) -> np.ndarray:
    """Magnitude grid (in theta units) covering the prior range widened by a quarter each side."""
    w = hi - lo
    a, b = lo - 0.25 * w, hi + 0.25 * w
    nom = _NOMINAL.get(kind, 0.0)
    if kind == "leakage":
        a = max(a, 1e-6)
    elif kind in ("friction", "valve_actuator"):
        a = max(a, 1e-3)
    g = np.linspace(a, b, _GRID) - nom
    if kind in ("position_sensor", "pressure_sensor"):  # biases of either sign
        g = np.concatenate([-g[::-1], g])
    return g


#: Beliefs within this relative distance of the largest are a tie (rounding, not evidence).
_TIE_RTOL = 1e-6


def _most_probable(belief: np.ndarray) -> int:
    """Index of the most probable hypothesis; ties go to the first in HYPOTHESES order."""
    return int(np.flatnonzero(belief >= belief.max() * (1.0 - _TIE_RTOL))[0])


class FaultIsolator:
    """Belief over :data:`HYPOTHESES` from the measured outputs and the applied inputs.

    Parameters
    ----------
    params : NHMSParameters
        Model of the plant (the bank's copies use it).
    dt : float
        Sample interval, s.
    valve, supply : float
        Operating point (initial commands), m and bar.
    noise : SensorNoise
        Measurement noise (the likelihood's covariance).
    magnitudes : mapping, optional
        ``kind -> (low, high)`` magnitude ranges (units of :class:`FaultSampler`); default
        :data:`DEFAULT_MAGNITUDES`.
    prior : mapping, optional
        Prior probability of each hypothesis (default uniform over :data:`HYPOTHESES`).
    temperature : float
        Fixed factor on the data-driven temper (dispersion x AR(1) autocorrelation time of the
        best hypothesis' residual, see docs/envs.md); 1 by default.
    cusum_k, cusum_h : float
        Allowance and threshold (sigma units) of the detection CUSUMs.
    confidence : float
        Belief ``1 - alpha`` a fault hypothesis must hold, after detection, to be isolated
        (the sequential decision's error target alpha).
    min_dwell : int
        Consecutive samples the belief must stay >= ``confidence`` before isolation.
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
        temperature: float = 1.0,
        cusum_k: float = 0.5,
        cusum_h: float = 10.0,
        confidence: float = 0.95,
        min_dwell: int = 20,
        num_threads: int | None = 1,
    ) -> None:
        if not (
            isinstance(temperature, int | float) and math.isfinite(temperature) and temperature > 0
        ):
            raise ValueError(f"temperature must be a positive finite number, got {temperature!r}")
        if not (isinstance(confidence, int | float) and 0.5 < confidence < 1.0):
            raise ValueError(f"confidence must be a probability in (0.5, 1), got {confidence!r}")
        if (
            isinstance(min_dwell, bool)
            or not isinstance(min_dwell, int | np.integer)
            or min_dwell < 1
        ):
            raise ValueError(
                f"min_dwell must be a positive integer number of samples, got {min_dwell!r}"
            )
        if noise.position_std <= 0 or noise.pressure_std <= 0:
            raise ValueError(
                "noise standard deviations must be > 0 for a likelihood-based isolator"
            )
        mags = dict(DEFAULT_MAGNITUDES)
        mags.update(dict(magnitudes or {}))
        pr = np.full(len(HYPOTHESES), 1.0 / len(HYPOTHESES))
        if prior is not None:
            unknown = set(prior) - set(HYPOTHESES)
            if unknown:
                raise ValueError(f"prior keys must be in {HYPOTHESES}, got {sorted(unknown)}")
            pr = np.array([float(prior.get(h, 0.0)) for h in HYPOTHESES])
            if not (np.isfinite(pr).all() and (pr >= 0).all() and pr.sum() > 0):
                raise ValueError(f"prior must be non-negative with a positive sum, got {prior!r}")
            pr = pr / pr.sum()
        with np.errstate(divide="ignore"):
            self._log_prior = np.log(pr)
        self.params = params
        self.dt = dt
        self.valve = float(valve)
        self.supply = float(supply)
        self.noise = noise
        self.magnitudes = mags
        self.temperature = float(temperature)
        self.confidence = float(confidence)
        self.min_dwell = int(min_dwell)
        self._w = np.array([1.0 / noise.position_std**2, 1.0 / noise.pressure_std**2])
        # Bank: 0 nominal, then (lo, hi) copies of each simulated kind.
        self._bank = NHMSStepper(1 + 2 * len(_SIMULATED), dt)
        self._threads = _Threads(num_threads)
        self._theta = np.zeros((len(_SIMULATED), 2))
        self._bank_faults: list[tuple[Fault, ...]] = [()]
        for j, kind in enumerate(_SIMULATED):
            lo, hi = mags[kind]
            for c, m in enumerate((lo, hi)):
                self._theta[j, c] = m - _NOMINAL.get(kind, 0.0)
                self._bank_faults.append((make_fault(kind, m, 0.0),))
        t1, t2 = self._theta[:, 0], self._theta[:, 1]
        if np.any(t1 == t2) or np.any(t1 == 0) or np.any(t2 == 0):
            raise ValueError(
                "magnitude ranges of simulated kinds need low != high, both != nominal"
            )
        self._den = t1 * t2 * (t2 - t1)
        self._grids = [_grid(k, *mags[k]) for k in FAULT_KINDS]
        self._spacing = [float(abs(g[-1] - g[-2])) for g in self._grids]
        self._det = [CUSUM(k=cusum_k, h=cusum_h), CUSUM(k=cusum_k, h=cusum_h)]
        self._u = np.zeros((2, self._bank.n))
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Restart the bank at the operating point's equilibria and forget all evidence."""
        for i, fl in enumerate(self._bank_faults):
            self._bank.configure(
                i, params=self.params, faults=fl, valve=self.valve, supply=self.supply
            )
        self.sums = np.zeros((len(FAULT_KINDS), 5))  # b1, b2, a11, a12, a22
        # Lag-1 cross sums of the residual r = e - S1 theta - S2 theta^2 (coefficients of
        # theta^0..4 of sum r_k' W r_{k-1}), and sum e' W e: they give every hypothesis'
        # residual sum of squares and lag-1 autocovariance at any theta in O(1).
        self.lag_sums = np.zeros((len(FAULT_KINDS), 5))
        self.lag0 = 0.0
        self.energy = 0.0
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.n_samples = 0
        self.dispersion = 1.0
        self.rho = 0.0
        self.temper = self.temperature
        self._dwell = 0
        self._dwell_h = -1
        for d in self._det:
            d.reset()
        self.detected = False
        self.detection_step: int | None = None
        self.isolation_step: int | None = None
        self.isolated: str | None = None
        self._belief = np.exp(self._log_prior - self._log_prior.max())
        self._belief /= self._belief.sum()

    def step(self, valve: float, supply: float) -> None:
        """Advance the bank by one sample under the applied commands (m, bar)."""
        self._u[0] = valve
        self._u[1] = supply
        with self._threads:
            self._bank.step(self._u[0], self._u[1])

    def observe(self, y1: float, y2: float) -> np.ndarray:
        """Score the measurements of the current sample; returns the belief (a fresh array)."""
        x = self._bank.state
        y0 = np.array([x[0, 0], x[0, 2]])
        e = np.array([y1, y2]) - y0
        w = self._w
        # Predicted shifts of the simulated kinds at theta1, theta2 -> S1, S2 per kind.
        d = x[1:, [0, 2]] - y0  # (2 * K, 2)
        d1, d2 = d[0::2], d[1::2]
        t1, t2 = self._theta[:, 0:1], self._theta[:, 1:2]
        den = self._den[:, None]
        s1 = (d1 * t2 * t2 - d2 * t1 * t1) / den
        s2 = (d2 * t1 - d1 * t2) / den
        S1 = np.zeros((len(FAULT_KINDS), 2))
        S2 = np.zeros((len(FAULT_KINDS), 2))
        S1[[0, 1, 4, 5]] = s1
        S2[[0, 1, 4, 5]] = s2
        S1[2, 0] = 1.0  # position sensor bias
        S1[3, 1] = 1.0  # pressure sensor bias
        sm = self.sums
        sm[:, 0] += (S1 * w * e).sum(axis=1)
        sm[:, 1] += (S2 * w * e).sum(axis=1)
        sm[:, 2] += (S1 * w * S1).sum(axis=1)
        sm[:, 3] += (S1 * w * S2).sum(axis=1)
        sm[:, 4] += (S2 * w * S2).sum(axis=1)
        self.energy += float(e @ (w * e))
        if self._prev is not None:
            pS1, pS2, pe = self._prev
            we, wpe = w * e, w * pe
            lg = self.lag_sums
            self.lag0 += float(e @ wpe)
            lg[:, 0] += S1 @ wpe + pS1 @ we
            lg[:, 1] += S2 @ wpe + pS2 @ we - (S1 * w * pS1).sum(axis=1)
            lg[:, 2] += (S1 * w * pS2).sum(axis=1) + (S2 * w * pS1).sum(axis=1)
            lg[:, 3] += (S2 * w * pS2).sum(axis=1)
        self._prev = (S1, S2, e)
        k = self.n_samples
        self.n_samples += 1
        z1 = e[0] * math.sqrt(w[0])
        z2 = e[1] * math.sqrt(w[1])
        self._det[0].update(z1)
        self._det[1].update(z2)
        if not self.detected and (self._det[0].alarm or self._det[1].alarm):
            self.detected = True
            self.detection_step = k
        self._belief = self._posterior()
        j = _most_probable(self._belief)
        if self.detected and j > 0 and self._belief[j] >= self.confidence:
            self._dwell = self._dwell + 1 if j == self._dwell_h else 1
            self._dwell_h = j
        else:
            self._dwell = 0
            self._dwell_h = -1
        if self.isolation_step is None and self._dwell >= self.min_dwell:
            self.isolation_step = k
            self.isolated = HYPOTHESES[j]
        return self._belief.copy()

    def _fit(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per fault kind: maximum-likelihood theta, maximum log-likelihood ratio, curvature.

        Grid maximum refined by Newton steps on the quartic (bounded by the neighbouring
        nodes), so that the residual sum of squares is not inflated by the grid spacing.
        """
        n = len(FAULT_KINDS)
        th = np.empty(n)
        mx = np.empty(n)
        cv = np.empty(n)
        for j, g in enumerate(self._grids):
            b1, b2, a11, a12, a22 = self.sums[j]
            g2 = g * g
            ll = b1 * g + b2 * g2 - 0.5 * (a11 * g2 + 2.0 * a12 * g2 * g + a22 * g2 * g2)
            i = int(np.argmax(ll))
            lo, hi = g[max(i - 1, 0)], g[min(i + 1, g.size - 1)]
            t = float(g[i])
            best = float(ll[i])
            for _ in range(3):
                d1 = b1 + 2.0 * b2 * t - (a11 * t + 3.0 * a12 * t * t + 2.0 * a22 * t**3)
                d2 = 2.0 * b2 - (a11 + 6.0 * a12 * t + 6.0 * a22 * t * t)
                if d2 >= 0.0:
                    break
                tn = min(max(t - d1 / d2, lo), hi)
                v = b1 * tn + b2 * tn * tn - 0.5 * (a11 * tn**2 + 2 * a12 * tn**3 + a22 * tn**4)
                if v < best:
                    break
                t, best = tn, v
            th[j] = t
            mx[j] = best
            cv[j] = a11 + 6.0 * a12 * t + 6.0 * a22 * t * t - 2.0 * b2
        return th, mx, cv

    def log_bayes_factors(self, temper: float = 1.0) -> np.ndarray:
        """Log Bayes factor of each fault kind against no fault (FAULT_KINDS order).

        ``temper`` divides the log-likelihood before the magnitude is integrated over its
        uniform prior: on the grid while the tempered likelihood is wider than the grid
        spacing, by Laplace's method at the (refined) maximum once it is narrower (otherwise
        the nearest grid node's distance to the true magnitude, not the data, would decide).
        """
        _, mx, cv = self._fit()
        out = np.empty(len(FAULT_KINDS))
        for j, g in enumerate(self._grids):
            b1, b2, a11, a12, a22 = self.sums[j]
            h = self._spacing[j]
            curv = cv[j] / temper
            if curv > 0.0 and 1.0 / math.sqrt(curv) < 2.0 * h:
                out[j] = mx[j] / temper + 0.5 * math.log(2.0 * math.pi / curv)
                out[j] -= math.log(h * g.size)
            else:
                g2 = g * g
                ll = b1 * g + b2 * g2 - 0.5 * (a11 * g2 + 2.0 * a12 * g2 * g + a22 * g2 * g2)
                ll /= temper
                m = float(ll.max())
                out[j] = m + math.log(np.exp(ll - m).mean())
        return out

    def residual_statistics(self) -> tuple[np.ndarray, np.ndarray]:
        """Residual sum of squares (noise-weighted) and lag-1 autocovariance sum of every
        hypothesis at its maximum-likelihood magnitude (HYPOTHESES order)."""
        th, mx, _ = self._fit()
        rss = np.concatenate([[self.energy], self.energy - 2.0 * mx])
        lg = self.lag_sums
        lag = self.lag0 - th * (lg[:, 0] + th * (lg[:, 1] - th * (lg[:, 2] - th * lg[:, 3])))
        return rss, np.concatenate([[self.lag0], lag])

    def _temper(self) -> float:
        """Quasi-likelihood temper: dispersion x AR(1) integrated autocorrelation time.

        The best-fitting hypothesis' residual is the sensor noise plus the bank's model error.
        Its mean square in noise units (the dispersion, >= 1) inflates the noise variance, as
        an estimated dispersion does in a quasi-likelihood; its lag-1 autocorrelation rho
        (model error of a slowly settling plant is strongly correlated from sample to sample)
        reduces the effective number of independent samples by (1 + rho) / (1 - rho).
        """
        n = self.n_samples
        if n < 2:
            return self.temperature
        rss, lag = self.residual_statistics()
        b = int(np.argmin(rss))
        r = max(float(rss[b]), 1e-300)
        self.dispersion = max(1.0, r / (2.0 * n))
        self.rho = min(max(float(lag[b]) / r * n / (n - 1), 0.0), 0.999)
        return self.temperature * self.dispersion * (1.0 + self.rho) / (1.0 - self.rho)

    def _posterior(self) -> np.ndarray:
        self.temper = self._temper()
        lb = np.concatenate([[0.0], self.log_bayes_factors(self.temper)])
        lp = self._log_prior + lb
        lp -= lp.max()
        p = np.exp(lp)
        return np.asarray(p / p.sum())

    @property
    def belief(self) -> np.ndarray:
        """Current belief over :data:`HYPOTHESES` (a copy)."""
        return self._belief.copy()

    @property
    def decision(self) -> str:
        """The most probable hypothesis (ties: the first in :data:`HYPOTHESES`, see below).

        Hypotheses the data cannot tell apart (a friction fault while the plant rests) get
        beliefs equal up to rounding; the first of them in :data:`HYPOTHESES` order is named,
        so no_fault wins over a fault without evidence, whatever the rounding.
        """
        return HYPOTHESES[_most_probable(self._belief)]

    def magnitude_estimates(self) -> dict[str, float]:
        """Posterior-mean magnitude of each fault kind (units of :class:`FaultSampler`)."""
        out = {}
        for j, (kind, g) in enumerate(zip(FAULT_KINDS, self._grids, strict=True)):
            b1, b2, a11, a12, a22 = self.sums[j]
            g2 = g * g
            ll = b1 * g + b2 * g2 - 0.5 * (a11 * g2 + 2.0 * a12 * g2 * g + a22 * g2 * g2)
            p = np.exp(ll - ll.max())
            out[kind] = float((p * g).sum() / p.sum()) + _NOMINAL.get(kind, 0.0)
        return out
