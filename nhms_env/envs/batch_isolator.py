"""Batched model-bank fault isolator: nuisance marginalisation and onset detection.

Approximations, in the order they enter (docs/envs.md, "The isolator", says why each):

1. **Linearised nuisance.** The uncertain plant parameters (log-factors of c_L, flow gain and
   beta, Gaussian prior with the given relative sds) enter the predicted outputs linearly
   through finite-difference sensitivities of a bank copy around a *centre*; the centre is
   moved to the nuisance estimate once, at detection (re-linearisation).
2. **Additive fault signatures.** Each fault kind's output shift is a quadratic in its
   magnitude, fitted through two copies at the centre parameters, and adds to the nuisance
   effect (no fault x nuisance cross terms).
3. **Exact Gaussian marginalisation of the nuisance** under 1-2 and white Gaussian noise of
   the nominal levels; the magnitude is integrated over a uniform prior on a grid (Laplace's
   method once the likelihood is narrower than the grid).
4. **Onset by GLR.** Two onset models per fault kind: present before the episode, or
   switching on at the change time estimated by CUSUM detectors (``detectors.CUSUM``, the
   last zero of the alarming sum); a kind's evidence is the larger of the two.
5. **Quasi-likelihood temper.** The log-likelihood ratios are divided by ``T = temperature x
   dispersion x (1 + rho) / (1 - rho)``, the residual mean square (noise units, >= 1) and
   lag-1 autocorrelation of the best-fitting model's residual: what 1-4 leave out is treated
   as noise of unknown size and AR(1) correlation.

The result is a posterior in the quasi-Bayesian sense; its calibration is measured, not
proven (benchmarks/results/active_diagnosis.md: reliability diagrams and ECE).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from detectors import CUSUM

from ..params import NHMSParameters
from ..simulator import SensorNoise
from . import _evidence as ev
from ._bank import NOMINAL, NUISANCE_NAMES, ModelBank
from ._core import _Threads as Threads
from .fault_sampler import DEFAULT_MAGNITUDES, FAULT_KINDS, HYPOTHESES

__all__ = ["DEFAULT_NUISANCE", "BatchFaultIsolator"]

#: Default nuisance prior: relative sd of c_L, the flow gain and beta (issue 12's mismatch).
DEFAULT_NUISANCE: dict[str, float] = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1}
_GRID = 101
#: Samples per block of the sandwich temper (batch means of the score).
BLOCK = 50
#: Beliefs within this relative distance of the largest are a tie (rounding, not evidence).
_TIE_RTOL = 1e-6
_NK = len(FAULT_KINDS)


def _grid(kind: str, lo: float, hi: float) -> np.ndarray:
    """Magnitude grid (theta units) covering the prior range widened by a quarter each side."""
    w = hi - lo
    a, b = lo - 0.25 * w, hi + 0.25 * w
    nom = NOMINAL.get(kind, 0.0)
    if kind == "leakage":
        a = max(a, 1e-6)
    elif kind in ("friction", "valve_actuator"):
        a = max(a, 1e-3)
    g = np.linspace(a, b, _GRID) - nom
    if kind in ("position_sensor", "pressure_sensor"):  # biases of either sign
        g = np.concatenate([-g[::-1], g])
    return g


def _most_probable(belief: np.ndarray) -> int:
    """Index of the most probable hypothesis; ties go to the first in HYPOTHESES order."""
    return int(np.flatnonzero(belief >= belief.max() * (1.0 - _TIE_RTOL))[0])


def _check(temperature: float, confidence: float, min_dwell: int, noise: SensorNoise) -> None:
    if not (
        isinstance(temperature, int | float) and math.isfinite(temperature) and temperature > 0
    ):
        raise ValueError(f"temperature must be a positive finite number, got {temperature!r}")
    if not (isinstance(confidence, int | float) and 0.5 < confidence < 1.0):
        raise ValueError(f"confidence must be a probability in (0.5, 1), got {confidence!r}")
    if isinstance(min_dwell, bool) or not isinstance(min_dwell, int | np.integer) or min_dwell < 1:
        raise ValueError(
            f"min_dwell must be a positive integer number of samples, got {min_dwell!r}"
        )
    if noise.position_std <= 0 or noise.pressure_std <= 0:
        raise ValueError("noise standard deviations must be > 0 for a likelihood-based isolator")


def _log_prior(prior: Mapping[str, float] | None) -> np.ndarray:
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
        return np.log(pr)


def _nuisance(nuisance: Mapping[str, float] | None) -> dict[str, float]:
    nz = dict(DEFAULT_NUISANCE if nuisance is None else nuisance)
    for k, v in nz.items():
        if k not in NUISANCE_NAMES:
            raise ValueError(f"nuisance keys must be in {NUISANCE_NAMES}, got {k!r}")
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v <= 1:
            raise ValueError(f"nuisance[{k!r}] must be a relative sd in [0, 1], got {v!r}")
    # log-normal factor with relative sd r has log-sd sqrt(log(1 + r^2))
    return {k: math.sqrt(math.log1p(float(v) ** 2)) for k, v in nz.items()}


class BatchFaultIsolator:
    """Beliefs over :data:`HYPOTHESES` for ``n`` episodes at once (see :class:`FaultIsolator`).

    ``reset(rows)`` restarts some episodes; ``step(valve, supply)`` advances every episode's
    bank under its applied commands (arrays (n,)); ``observe(y)`` scores the measurements
    ``y`` (n, 2) of every episode and returns the beliefs (n, 7).
    """

    hypotheses = HYPOTHESES

    def __init__(
        self,
        n: int,
        params: NHMSParameters,
        dt: float,
        valve: float,
        supply: float,
        noise: SensorNoise,
        *,
        magnitudes: Mapping[str, tuple[float, float]] | None = None,
        prior: Mapping[str, float] | None = None,
        nuisance: Mapping[str, float] | None = None,
        temperature: float = 1.0,
        cusum_k: float = 0.5,
        cusum_h: float = 10.0,
        confidence: float = 0.95,
        min_dwell: int = 20,
        num_threads: int | None = 1,
    ) -> None:
        _check(temperature, confidence, min_dwell, noise)
        mags = dict(DEFAULT_MAGNITUDES)
        mags.update(dict(magnitudes or {}))
        theta = np.array([[m - NOMINAL.get(k, 0.0) for m in mags[k]] for k in mags])
        if np.any(theta[:, 0] == theta[:, 1]) or np.any(theta == 0):
            raise ValueError(
                "magnitude ranges of the fault kinds need low != high, both != nominal"
            )
        self._log_prior = _log_prior(prior)
        self.nuisance = _nuisance(nuisance)
        self.n = int(n)
        self.params, self.dt, self.noise = params, dt, noise
        self.magnitudes = mags
        self.temperature = float(temperature)
        self.confidence = float(confidence)
        self.min_dwell = int(min_dwell)
        self.cusum = (float(cusum_k), float(cusum_h))
        CUSUM(k=cusum_k, h=cusum_h)  # validates both
        self.bank = ModelBank(self.n, params, dt, float(valve), float(supply), self.nuisance, mags)
        self.D = self.bank.D
        self._p0_inv = np.diag(1.0 / self.bank.prior_sd**2) if self.D else np.zeros((0, 0))
        self._w = np.array([1.0 / noise.position_std**2, 1.0 / noise.pressure_std**2])
        self._threads = Threads(num_threads)
        self._grids = [_grid(k, *mags[k]) for k in FAULT_KINDS]
        self._spacing = np.array([abs(g[-1] - g[-2]) for g in self._grids])
        self.sums = ev.Sums.zeros(self.n, 2 * _NK, self.D)
        self._cap = 0
        self._blocks: dict[str, np.ndarray] = {}
        self._alloc(1024)
        n_ = self.n
        self.n_samples = np.zeros(n_, dtype=np.int64)
        self._det = [
            [CUSUM(k=cusum_k, h=cusum_h, two_sided=False) for _ in range(4)] for _ in range(n_)
        ]
        self._last_zero = np.zeros((n_, 4), dtype=np.int64)
        self.detected = np.zeros(n_, dtype=bool)
        self.detection_step = np.full(n_, -1, dtype=np.int64)
        self.onset_step = np.full(n_, -1, dtype=np.int64)
        self.isolation_step = np.full(n_, -1, dtype=np.int64)
        self.isolated = np.full(n_, -1, dtype=np.int64)
        self._dwell = np.zeros(n_, dtype=np.int64)
        self._dwell_h = np.full(n_, -1, dtype=np.int64)
        self.belief = np.tile(np.exp(self._log_prior - self._log_prior.max()), (n_, 1))
        self.belief /= self.belief.sum(axis=1, keepdims=True)
        self.temper = np.full(n_, self.temperature)
        self.dispersion = np.ones(n_)
        self.rho = np.zeros(n_)
        self.theta_hat = np.zeros((n_, 2 * _NK))
        self.variant_temper = np.ones((n_, 2 * _NK))
        self._prev: list[np.ndarray] | None = None
        self._M = np.tile(np.linalg.inv(self._p0_inv) if self.D else self._p0_inv, (n_, 1, 1))
        self._dhat = np.zeros((n_, self.D))
        self.reset()

    def _alloc(self, cap: int) -> None:
        old = (self._y, self._u, self._N, self._c) if self._cap else None
        n, D = self.n, self.D
        self._y = np.zeros((n, cap, 2))  # measured outputs
        self._u = np.zeros((n, cap, 2))  # applied commands of each step
        self._N = np.zeros((n, cap, D, 2))  # nuisance sensitivities (no-fault estimate)
        self._c = np.zeros((n, cap, 2))  # centre outputs
        blocks = ev.block_zeros(n, cap // BLOCK + 1, 2 * _NK, D)
        if old is not None:
            for new, o in zip((self._y, self._u, self._N, self._c), old, strict=True):
                new[:, : self._cap] = o
            for key, arr in blocks.items():
                arr[:, : self._blocks[key].shape[1]] = self._blocks[key]
        self._blocks = blocks
        self._cap = cap

    # ----------------------------------------------------------------- state
    def reset(self, rows: np.ndarray | None = None) -> None:
        """Restart episodes ``rows`` (default all) at the operating point, forgetting all."""
        idx = np.arange(self.n) if rows is None else np.flatnonzero(np.asarray(rows))
        for b in idx:
            self.bank.configure(int(b), np.zeros(self.D), -1)
            for d in self._det[b]:
                d.reset()
        self.sums.clear_rows(idx)
        for arr in self._blocks.values():
            arr[idx] = 0.0
        self.n_samples[idx] = 0
        self._last_zero[idx] = 0
        self.detected[idx] = False
        self.detection_step[idx] = -1
        self.onset_step[idx] = -1
        self.isolation_step[idx] = -1
        self.isolated[idx] = -1
        self._dwell[idx] = 0
        self._dwell_h[idx] = -1
        p = np.exp(self._log_prior - self._log_prior.max())
        self.belief[idx] = p / p.sum()
        self.temper[idx] = self.temperature
        self.dispersion[idx] = 1.0
        self.rho[idx] = 0.0
        self.theta_hat[idx] = 0.0
        if self.D:
            self._M[idx] = np.linalg.inv(self._p0_inv)
        self._dhat[idx] = 0.0
        if self._prev is not None:
            for a in self._prev:
                a[idx] = 0.0
        self._fresh = np.zeros(self.n, dtype=bool)
        self._fresh[idx] = True

    def step(self, valve: np.ndarray, supply: np.ndarray) -> None:
        """Advance every episode's bank by one sample under its applied commands (m, bar)."""
        v = np.asarray(valve, dtype=np.float64).reshape(self.n)
        s = np.asarray(supply, dtype=np.float64).reshape(self.n)
        k = self.n_samples
        if int(k.max()) >= self._cap:
            self._alloc(2 * self._cap)
        rows = np.arange(self.n)
        self._u[rows, k - 1, 0] = v
        self._u[rows, k - 1, 1] = s
        with self._threads:
            self.bank.step(v, s)

    def observe(self, y: np.ndarray) -> np.ndarray:
        """Score the measurements (n, 2) of the current sample; returns the beliefs (n, 7)."""
        return self.observe_rows(y, np.ones(self.n, dtype=bool))

    def observe_rows(self, y: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """As :meth:`observe` for the episodes in ``mask`` only (the others are unchanged)."""
        y = np.asarray(y, dtype=np.float64).reshape(self.n, 2)
        rows = np.flatnonzero(mask)
        k = self.n_samples.copy()
        bank = self.bank
        c, N, S1, S2 = bank.signatures(bank.outputs(), k, bank.onset)
        e = y - c
        if int(k.max()) >= self._cap:
            self._alloc(2 * self._cap)
        kr = k[rows]
        self._y[rows, kr] = y[rows]
        self._N[rows, kr] = N[rows]
        self._c[rows, kr] = c[rows]
        alarms = self._detect(e, N, k, mask)
        prev = None if self._prev is None else tuple(self._prev)
        inc = ev.increments(self._w, e, N, S1, S2, prev)  # type: ignore[arg-type]
        if prev is not None:
            for key in ("Lee", "Le1", "Le2", "L11", "L12", "L22", "LeS", "LSS", "LS1", "LS2"):
                inc[key][self._fresh] = 0.0
        self.sums.add({key: v[rows] for key, v in inc.items()}, rows)
        blk = kr // BLOCK
        for key, arr in self._blocks.items():
            arr[rows, blk] += inc[key][rows]
        if self._prev is None:
            self._prev = [np.zeros_like(a) for a in (e, N, S1, S2)]
        for arr, new in zip(self._prev, (e, N, S1, S2), strict=True):
            arr[rows] = new[rows]
        self._fresh[rows] = False
        self.n_samples[rows] += 1
        if alarms.size:
            self._rebuild(alarms)
        self._posterior()
        self._decide(k, mask)
        return self.belief.copy()

    # ------------------------------------------------------------- detection
    def _detect(self, e: np.ndarray, N: np.ndarray, k: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """CUSUMs on the standardised innovations of the nuisance-adapted no-fault model."""
        pred = np.einsum("bi,bic->bc", self._dhat, N)
        var = 1.0 / self._w + np.einsum("bic,bij,bjc->bc", N, self._M, N)
        z = (e - pred) / np.sqrt(var)
        out = []
        for b in np.flatnonzero(mask & ~self.detected):
            dets = self._det[b]
            zb = (z[b, 0], -z[b, 0], z[b, 1], -z[b, 1])
            for j in range(4):
                s = dets[j].update(float(zb[j]))
                if s == 0.0:
                    self._last_zero[b, j] = k[b]
                if dets[j].alarm:
                    self.detected[b] = True
                    self.detection_step[b] = k[b]
                    self.onset_step[b] = self._last_zero[b, j] + 1
            if self.detected[b]:
                out.append(int(b))
        return np.array(out, dtype=np.int64)

    def _rebuild(self, idx: np.ndarray) -> None:
        """Re-centre the bank of the episodes ``idx`` on the no-fault nuisance estimate from the
        samples before the estimated onset, add the onset model, and re-sum their history."""
        n = int(self.n_samples[idx].max())
        bank = self.bank
        centres = bank.centre[idx].copy()
        for i, b in enumerate(idx):
            k0 = int(self.onset_step[b])
            if self.D and k0 > 0:
                Nh = self._N[b, :k0]
                eh = self._y[b, :k0] - self._c[b, :k0]
                A = np.einsum("kic,kjc->ij", Nh * self._w, Nh)
                be = np.einsum("kic,kc->i", Nh * self._w, eh)
                m = -centres[i]
                d = m + np.linalg.solve(A + self._p0_inv, be - A @ m)
                lim = 3.0 * bank.prior_sd
                centres[i] = np.clip(centres[i] + d, -lim, lim)
        with self._threads:
            Y = bank.replay(idx, centres, self.onset_step[idx], self._u[idx], n)
        for i, b in enumerate(idx):
            nb = int(self.n_samples[b])
            kk = np.arange(nb)[:, None]
            c, N, S1, S2 = bank.signatures(Y[:nb, i : i + 1], kk, self.onset_step[b : b + 1])
            e = self._y[b : b + 1, :nb].transpose(1, 0, 2) - c
            first = ev.increments(self._w, e[:1], N[:1], S1[:1], S2[:1], None, time_axis=True)
            rest = ev.increments(
                self._w, e[1:], N[1:], S1[1:], S2[1:],
                (e[:-1], N[:-1], S1[:-1], S2[:-1]), time_axis=True,
            )  # fmt: skip
            tot = {key: first[key] + rest[key] for key in first}
            self.sums.set_rows(tot, np.array([b]))
            per = ev.increments(self._w, e, N, S1, S2, None)
            starts = np.arange(0, nb, BLOCK)
            for key, arr in self._blocks.items():
                arr[b] = 0.0
                arr[b, : starts.size] = np.add.reduceat(per[key][:, 0], starts, axis=0)
            self._N[b, :nb] = N[:, 0]
            self._c[b, :nb] = c[:, 0]
            assert self._prev is not None
            for arr, new in zip(self._prev, (e, N, S1, S2), strict=True):
                arr[b] = new[-1, 0]

    # ------------------------------------------------------------- posterior
    def _posterior(self) -> None:
        s = self.sums
        m = -self.bank.centre
        M, u0, d0 = ev.posterior_nuisance(s, m, self._p0_inv)
        self._M, self._dhat = M, d0
        kq = ev.quartic(s, m, M, u0)
        th = self._fit(kq)
        self.theta_hat = th
        v = u0[:, None, :] - s.c1 * th[..., None] - s.c2 * (th * th)[..., None]
        delta = m[:, None, :] + np.einsum("bij,bvj->bvi", M, v)
        self.temper = self._temper(s, th, delta, d0)
        T = np.maximum(
            self.temper[:, None], self.temperature * ev.sandwich(self._blocks, th, delta)
        )
        self.variant_temper = T
        lbf = self._log_bf(kq, th, T)
        lbf[~self.detected, _NK:] = -np.inf
        kinds = np.maximum(lbf[:, :_NK], lbf[:, _NK:])
        lp = self._log_prior + np.concatenate([np.zeros((self.n, 1)), kinds], axis=1)
        lp -= lp.max(axis=1, keepdims=True)
        p = np.exp(lp)
        self.belief = p / p.sum(axis=1, keepdims=True)

    def _fit(self, kq: tuple[np.ndarray, ...]) -> np.ndarray:
        """Maximum-likelihood theta of every variant: grid maximum refined by Newton steps on
        the quartic (kept between the neighbouring nodes)."""
        th = np.empty((self.n, 2 * _NK))
        for j, g in enumerate(self._grids):
            cols = [j, _NK + j]
            kj = tuple(a[:, cols, None] for a in kq)
            ll = ev.poly(kj, g)  # (n, 2, G)
            i = ll.argmax(axis=-1)
            lo = g[np.maximum(i - 1, 0)]
            hi = g[np.minimum(i + 1, g.size - 1)]
            t = g[i]
            kk = tuple(a[:, cols] for a in kq)
            best = ev.poly(kk, t)
            for _ in range(3):
                d1, d2 = ev.dpoly(kk, t)
                with np.errstate(divide="ignore", invalid="ignore"):
                    tn = np.clip(np.where(d2 < 0, t - d1 / d2, t), lo, hi)
                v = ev.poly(kk, tn)
                better = v > best
                t = np.where(better, tn, t)
                best = np.where(better, v, best)
            th[:, cols] = t
        return th

    def _temper(
        self,
        s: ev.Sums,
        th: np.ndarray,
        delta: np.ndarray,
        d0: np.ndarray,
    ) -> np.ndarray:
        """Quasi-likelihood temper per episode from the best-fitting model's residual."""
        rss, lag = ev.residual_stats(s, th, delta)
        rss0, lag0 = self._no_fault_stats(s, d0)
        rss[~self.detected, _NK:] = np.inf
        rss = np.concatenate([rss0[:, None], rss], axis=1)
        lag = np.concatenate([lag0[:, None], lag], axis=1)
        best = rss.argmin(axis=1)
        r = np.maximum(rss[np.arange(self.n), best], 1e-300)
        lg = lag[np.arange(self.n), best]
        n = self.n_samples.astype(np.float64)
        ok = n >= 2
        self.dispersion = np.where(ok, np.maximum(1.0, r / (2.0 * np.maximum(n, 1))), 1.0)
        rho = lg / r * n / np.maximum(n - 1.0, 1.0)
        self.rho = np.where(ok, np.clip(rho, 0.0, 0.999), 0.0)
        return self.temperature * self.dispersion * (1.0 + self.rho) / (1.0 - self.rho)

    @staticmethod
    def _no_fault_stats(s: ev.Sums, d0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual sum of squares and lag-1 sum of the no-fault model at the nuisance mean."""
        rss = s.E - 2.0 * (d0 * s.be).sum(-1) + np.einsum("bi,bij,bj->b", d0, s.A, d0)
        lss = 0.5 * (s.LSS + np.swapaxes(s.LSS, -1, -2))
        lag = s.Lee - (d0 * s.LeS).sum(-1) + np.einsum("bi,bij,bj->b", d0, lss, d0)
        return rss, lag

    def _log_bf(self, kq: tuple[np.ndarray, ...], th: np.ndarray, temper: np.ndarray) -> np.ndarray:
        """Log Bayes factor of every variant against no fault, tempered, magnitude integrated
        over its uniform prior (grid, or Laplace's method when narrower than the grid)."""
        out = np.empty((self.n, 2 * _NK))
        for j, g in enumerate(self._grids):
            cols = [j, _NK + j]
            T = temper[:, cols]
            kj = tuple(a[:, cols, None] for a in kq)
            grid = ev.log_mean_exp(ev.poly(kj, g) / T[..., None])
            kk = tuple(a[:, cols] for a in kq)
            t = th[:, cols]
            _, d2 = ev.dpoly(kk, t)
            curv = -d2 / T
            h = self._spacing[j]
            with np.errstate(divide="ignore", invalid="ignore"):
                narrow = (curv > 0) & (1.0 / np.sqrt(np.maximum(curv, 1e-300)) < 2.0 * h)
                lap = (
                    ev.poly(kk, t) / T
                    + 0.5 * (ev.LOG_2PI - np.log(np.maximum(curv, 1e-300)))
                    - math.log(h * g.size)
                )
            out[:, cols] = np.where(narrow, lap, grid)
        return out

    def _decide(self, k: np.ndarray, mask: np.ndarray) -> None:
        """Sequential decision: isolate once a fault's belief held >= confidence min_dwell
        samples after detection."""
        b = self.belief
        j = self.decisions
        conf = self.detected & (j > 0) & (b[np.arange(self.n), j] >= self.confidence)
        same = conf & (j == self._dwell_h)
        dwell = np.where(same, self._dwell + 1, np.where(conf, 1, 0))
        self._dwell = np.where(mask, dwell, self._dwell)
        self._dwell_h = np.where(mask, np.where(conf, j, -1), self._dwell_h)
        new = mask & (self.isolation_step < 0) & (self._dwell >= self.min_dwell)
        self.isolation_step[new] = k[new]
        self.isolated[new] = j[new]

    # ------------------------------------------------------------------ read
    @property
    def decisions(self) -> np.ndarray:
        """Index into :data:`HYPOTHESES` of each episode's most probable hypothesis."""
        b = self.belief
        return (b >= b.max(axis=1, keepdims=True) * (1.0 - _TIE_RTOL)).argmax(axis=1)

    def magnitude_estimates(self, b: int) -> dict[str, float]:
        """Maximum-likelihood magnitude of each fault kind in episode ``b`` (the onset model
        with the larger evidence), units of :class:`FaultSampler`."""
        out = {}
        for j, kind in enumerate(FAULT_KINDS):
            t = self.theta_hat[b, j]
            if self.detected[b]:
                t = self.theta_hat[b, _NK + j] if self._onset_better(b, j) else t
            out[kind] = float(t) + NOMINAL.get(kind, 0.0)
        return out

    def _onset_better(self, b: int, j: int) -> bool:
        s = self.sums
        m = -self.bank.centre
        M, u0, _ = ev.posterior_nuisance(s, m, self._p0_inv)
        kq = ev.quartic(s, m, M, u0)
        kk = tuple(a[b, [j, _NK + j]] for a in kq)
        v = ev.poly(kk, self.theta_hat[b, [j, _NK + j]])
        return bool(v[1] > v[0])
