"""Batched model-bank fault isolator: nuisance marginalisation and onset detection.

Approximations, in the order they enter (docs/envs.md, "The isolator", says why each):

1. **Linearised nuisance.** The uncertain plant parameters (log-factors of c_L, flow gain and
   beta, Gaussian prior with the given relative sds) enter the predicted outputs linearly,
   through finite-difference sensitivities of bank copies around a *centre*. The centre is
   moved to the no-fault nuisance estimate (re-linearisation, the bank replayed from sample
   0) at samples 100, 200, 400, 700, 800 and 900 while nothing is detected, and at each
   detection from the samples before the estimated onset. The late ones follow a probing
   pulse (0.6-0.85 s in the pulsed and adaptive designs): a strong pulse drives a mismatched
   healthy plant into a regime (breakaway) where the near-rest linearisation is poor, and
   without them the no-fault model's linearisation error was read as friction (13 of 150
   healthy plants of the headline cell, 2 with them: benchmarks/results/active_diagnosis.md,
   "Closed loop, third version").
2. **Additive fault signatures.** Each fault kind's output shift is a quadratic in its
   magnitude, fitted through two copies at the centre parameters, added to the nuisance
   effect (no fault x nuisance cross terms).
3. **Exact Gaussian marginalisation of the nuisance** under 1-2 and white Gaussian noise of
   the nominal levels; the magnitude is integrated over a uniform prior on a grid (Laplace's
   method once the likelihood is narrower than the grid).
4. **Two onset models per fault kind**, mixed with prior weights ``onset_prior`` and
   ``1 - onset_prior``: the fault predates the episode (plant at its faulty equilibrium), or
   it switches on at an estimated onset from the fault-free equilibrium: the first sample
   until a detection, then the change time of the alarming CUSUM (``detectors.CUSUM`` on the
   standardised innovations of the nuisance-adapted no-fault model; its last zero + 1). The
   onset is a plug-in estimate (no integral over it). While the posterior still prefers no
   fault after a detection (an alarm the data did not confirm), the CUSUMs keep watching
   and a later alarm moves the onset, up to ``max_rebuilds`` times.
5. **Quasi-likelihood temper.** Each variant's log-likelihood ratio is divided by the larger
   of ``temperature x dispersion x (1 + rho) / (1 - rho)`` (residual mean square in noise
   units, >= 1, and lag-1 autocorrelation of the best model's residual) and ``temperature x``
   the variant's batch-means sandwich factor (empirical / model variance of its efficient
   magnitude score over 20-sample blocks, at its upper 90 % chi-square bound for the number
   of informative blocks): what 1-4 leave out is treated as noise of unknown size and
   correlation.

6. **Moderated belief.** Each hypothesis' log Bayes factor is taken as known to within
   ``evidence_error`` (5 %) of its size: the gaps between log posteriors are shrunk by
   MacKay's probit factor, so the signature and nuisance approximations cannot decide
   between two hypotheses that both fit by hundreds of nats.

Each step's work for all episodes is a few compiled calls over preallocated arrays: the
signatures, detection CUSUMs and running sums (:mod:`._iso_step_kernels`) and the posterior
from the sums (:mod:`._iso_kernels`, items 1-6 in this order); :mod:`._bank` integrates the
copies and :mod:`._rebuild` replays them.

The result is a quasi-Bayesian posterior; its calibration is measured, not proven
(benchmarks/results/active_diagnosis.md: reliability diagrams and ECE).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping

import numpy as np

from detectors import CUSUM

from .._sim_inputs import SUPPLY_LIMIT, VALVE_LIMIT
from .._threads import launch
from .._validate import whole_number
from ..params import NHMSParameters
from ..simulator import SensorNoise
from . import _evidence as ev
from . import _iso_kernels as ik
from . import _iso_step_kernels as sk
from . import _posterior as po
from ._bank import NOMINAL, ModelBank
from ._core import _Threads
from ._posterior import DEFAULT_NUISANCE, check_number, log_prior
from ._rebuild import SENSOR_CHANNEL, SIM_INDEX, RebuildState, rebuild
from .fault_sampler import DEFAULT_MAGNITUDES, FAULT_KINDS, HYPOTHESES

__all__ = ["DEFAULT_NUISANCE", "BatchFaultIsolator"]

_GRID = 101
BLOCK = 20  #: samples per block of the sandwich temper
#: samples at which an undetected episode is re-linearised: early, while the nuisance is being
#: learnt near rest, and again late (700-900), after the probing pulses of the pulsed and
#: adaptive designs (0.6-0.85 s) have moved the plant far from where it was linearised
RECENTRE_AT = (100, 200, 400, 700, 800, 900)
RELINEARISE_AFTER = (20, 60, 150, 400)  #: samples after a detection: signatures re-linearised
_TIE_RTOL = 1e-6  #: beliefs within this relative distance of the largest are a tie
_NK = len(FAULT_KINDS)
_HIST = ("y", "u", "N", "c")
_SERIAL = contextlib.nullcontext()
_RECENTRE = np.array(RECENTRE_AT, dtype=np.int64)
_RELIN = np.array(RELINEARISE_AFTER, dtype=np.int64)


def _most_probable(belief: np.ndarray) -> int:
    """Index of the most probable hypothesis; ties go to the first in HYPOTHESES order."""
    return int(np.flatnonzero(belief >= belief.max() * (1.0 - _TIE_RTOL))[0])


class BatchFaultIsolator:
    """Beliefs over :data:`HYPOTHESES` for ``n`` episodes at once (see :class:`FaultIsolator`
    for the parameters; ``onset_prior`` is the prior probability that a fault predates the
    episode, ``max_rebuilds`` the number of onset re-estimations per episode).

    ``reset(mask)`` restarts some episodes; ``step(valve, supply)`` advances every episode's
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
        self.evidence_error = check_number(
            "evidence_error", evidence_error, 0.0, 1.0, open_lo=False
        )
        self.temperature = check_number("temperature", temperature, 0.0, math.inf)
        self.confidence = check_number("confidence", confidence, 0.5, 1.0 - 1e-12)
        self.onset_prior = check_number("onset_prior", onset_prior, 0.0, 1.0, open_lo=False)
        for name, v in (("min_dwell", min_dwell), ("max_rebuilds", max_rebuilds)):
            whole_number(name, v)
        if noise.position_std <= 0 or noise.pressure_std <= 0:
            raise ValueError(
                "noise standard deviations must be > 0 for a likelihood-based isolator"
            )
        mags = dict(DEFAULT_MAGNITUDES)
        mags.update(dict(magnitudes or {}))
        theta = np.array([[m - NOMINAL.get(k, 0.0) for m in mags[k]] for k in mags])
        if np.any(theta[:, 0] == theta[:, 1]) or np.any(theta == 0):
            raise ValueError(
                "magnitude ranges of the fault kinds need low != high, both != nominal"
            )
        CUSUM(k=cusum_k, h=cusum_h)  # validates both
        self.min_dwell, self.max_rebuilds = int(min_dwell), int(max_rebuilds)
        self.cusum = (float(cusum_k), float(cusum_h))
        self._log_prior = log_prior(prior)
        self.nuisance = po.nuisance_log_sd(nuisance)
        self.n = n = int(n)
        self.params, self.dt, self.noise, self.magnitudes = params, dt, noise, mags
        self.bank = ModelBank(n, params, dt, float(valve), float(supply), self.nuisance, mags)
        self.D = self.bank.D
        self._p0_inv = np.diag(1.0 / self.bank.prior_sd**2) if self.D else np.zeros((0, 0))
        self._w0 = np.array([1.0 / noise.position_std**2, 1.0 / noise.pressure_std**2])
        self._w = np.tile(self._w0, (n, 1))  # per episode, updated at each rebuild
        self._dsum = np.zeros((n, 2))  # winsorised sums of (e_k - e_k-1)^2 / 2
        self._dn = np.zeros(n)
        with np.errstate(divide="ignore"):
            self._log_w = np.log([self.onset_prior, 1.0 - self.onset_prior])
        self._threads = _Threads(num_threads)
        self._grids = [po.magnitude_grid(k, *mags[k], _GRID) for k in FAULT_KINDS]
        self._spacing = np.array([abs(g[-1] - g[-2]) for g in self._grids])
        self._grid_size = np.array([g.size for g in self._grids], dtype=np.int64)
        self._grid_table = np.zeros((_NK, int(self._grid_size.max())))
        for j, g in enumerate(self._grids):
            self._grid_table[j, : g.size] = g
        self.sums = ev.Sums.zeros(n, 2 * _NK, self.D)
        self._h: dict[str, np.ndarray] = {}
        self._blocks: dict[str, np.ndarray] = {}
        self._cap = 0
        self._alloc(1024)
        V = 2 * _NK
        self._sig = (
            np.zeros((n, 2)),
            np.zeros((n, self.D, 2)),
            np.zeros((n, V, 2)),
            np.zeros((n, V, 2)),
        )
        self._cus = np.zeros((n, 4))  # the four one-sided CUSUM sums of each episode
        self._alarmed = np.zeros(n, dtype=bool)
        self._prev = [np.zeros((n, 2)), np.zeros((n, self.D, 2))]
        self._prev += [np.zeros((n, 2 * _NK, 2)), np.zeros((n, 2 * _NK, 2))]
        self.block = BLOCK
        i64 = np.int64
        self.n_samples = np.zeros(n, dtype=i64)  #: samples scored per episode
        self.rebuilds = np.zeros(n, dtype=i64)  #: onset (re-)estimations per episode
        self.detection_step = np.full(n, -1, dtype=i64)  #: first alarm, -1 none
        self.onset_step = np.full(n, -1, dtype=i64)  #: estimated onset sample, -1 none
        self.isolation_step = np.full(n, -1, dtype=i64)  #: first isolation, -1 none
        self.isolated = np.full(n, -1, dtype=i64)  #: index of the isolated hypothesis
        self._last_zero = np.zeros((n, 4), dtype=i64)
        self._dwell = np.zeros(n, dtype=i64)
        self._dwell_h = np.full(n, -1, dtype=i64)
        self.detected = np.zeros(n, dtype=bool)
        self.belief = np.zeros((n, len(HYPOTHESES)))
        self.temper, self.dispersion, self.rho = np.ones(n), np.ones(n), np.zeros(n)
        self.theta_hat = np.zeros((n, 2 * _NK))
        self.variant_temper = np.ones((n, 2 * _NK))
        self._lbf = np.zeros((n, 2 * _NK))
        self._usable = self._usable_variants()
        self._M = np.zeros((n, self.D, self.D))
        self._dhat = np.zeros((n, self.D))
        self._pred = np.zeros((n, 2))
        self._fresh = np.ones(n, dtype=bool)
        # scratch of observe_rows (the compiled bookkeeping's outputs)
        self._e, self._nv = np.zeros((n, 2)), np.zeros((n, 2))
        self._watch = np.zeros(n, dtype=bool)
        self._todo = np.zeros(n, dtype=i64)
        self._u_rows = (np.zeros(n * self.bank.R), np.zeros(n * self.bank.R))
        self._all = np.ones(n, dtype=bool)
        self._dec = np.zeros(n, dtype=i64)
        self.reset()

    def _alloc(self, cap: int) -> None:
        n, D = self.n, self.D
        shapes = {"y": (n, cap, 2), "u": (n, cap, 2), "N": (n, cap, D, 2), "c": (n, cap, 2)}
        new = {k: np.zeros(s) for k, s in shapes.items()}
        blocks = ev.block_zeros(n, cap // BLOCK + 1, 2 * _NK, D)
        for key, arr in self._h.items():
            new[key][:, : self._cap] = arr
        for key, arr in self._blocks.items():
            blocks[key][:, : arr.shape[1]] = arr
        self._h, self._blocks, self._cap = new, blocks, cap

    # ----------------------------------------------------------------- state
    def reset(self, mask: np.ndarray | None = None) -> None:
        """Restart the episodes in ``mask`` (default all) at the operating point."""
        idx = np.arange(self.n) if mask is None else np.flatnonzero(np.asarray(mask))
        self.bank.configure_many(idx, np.zeros((idx.size, self.D)), np.ones(idx.size, np.int64))
        self._cus[idx] = 0.0
        self.sums.clear_rows(idx)
        for arr in (*self._blocks.values(), *self._prev):
            arr[idx] = 0.0
        for arr in (self.n_samples, self._last_zero, self.rebuilds, self._dwell):
            arr[idx] = 0
        for arr in (self.detection_step, self.onset_step, self.isolation_step, self.isolated):
            arr[idx] = -1
        self._dwell_h[idx] = -1
        self.detected[idx] = False
        p = np.exp(self._log_prior - self._log_prior.max())
        self.belief[idx] = p / p.sum()
        self._update_decisions()
        self.temper[idx], self.dispersion[idx], self.rho[idx] = self.temperature, 1.0, 0.0
        self.theta_hat[idx] = 0.0
        if self.D:
            self._M[idx] = np.linalg.inv(self._p0_inv)
        self._dhat[idx] = 0.0
        self._pred[idx] = 0.0
        self._fresh[idx] = True
        self._w[idx] = self._w0
        self._dsum[idx] = 0.0
        self._dn[idx] = 0.0

    def step(self, valve: np.ndarray, supply: np.ndarray) -> None:
        """Advance every episode's bank by one sample under its applied commands (m, bar)."""
        # contiguous: one compiled type whether the commands are a column view or not
        v = np.ascontiguousarray(valve, dtype=np.float64).reshape(self.n)
        s = np.ascontiguousarray(supply, dtype=np.float64).reshape(self.n)
        k = self.n_samples
        if int(k.max()) >= self._cap:
            self._alloc(2 * self._cap)
        # history, the bank rows' commands and one test of every command (NaN fails it) in
        # one compiled call; the bank's stepper validates again (for its message) only if
        # that test failed
        u1, u2 = self._u_rows
        ok = sk.drive(v, s, k, self._h["u"], self.bank.R, VALVE_LIMIT, SUPPLY_LIMIT, u1, u2)
        with self._threads:
            self.bank.step_rows(u1, u2, check=not ok)

    def observe(self, y: np.ndarray) -> np.ndarray:
        """Score the measurements (n, 2) of the current sample; returns the beliefs (n, 7)."""
        return self.observe_rows(y, self._all)

    def observe_rows(self, y: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """As :meth:`observe` for the episodes in ``mask`` only (the others are unchanged)."""
        y = np.ascontiguousarray(y, dtype=np.float64).reshape(self.n, 2)
        # one array type for the kernels: a read-only or strided mask or a strided y (a
        # column view of the plant's observations) would compile them all again
        mask = np.asarray(mask, dtype=np.bool_)
        if not (mask.flags.writeable and mask.flags.c_contiguous):
            mask = mask.copy()
        k = self.n_samples.copy()
        if int(k.max()) >= self._cap:
            self._alloc(2 * self._cap)
        bank = self.bank
        c, N, S1, S2 = self._sig
        h, s, bl = self._h, self.sums, self._blocks
        pe, pN, p1, p2 = self._prev
        m = sk.observe(
            mask, y, bank.stepper.state.reshape(self.n, bank.R, 4), bank.steps, bank.theta, k,
            bank.onset, SIM_INDEX, SENSOR_CHANNEL, c, N, S1, S2, h["y"], h["N"], h["c"],
            self._w0, self._dsum, self._dn, self._fresh, self.detected, self.rebuilds,
            self.max_rebuilds, self._dec, self._e, self._nv, self._watch, self._dhat, self._M,
            self._cus, self._last_zero, self.onset_step, self.detection_step, self.cusum[0],
            self.cusum[1], self._alarmed, self._w, pe, pN, p1, p2, BLOCK,
            s.E, s.be, s.A, s.b1, s.b2, s.a11, s.a12, s.a22, s.c1, s.c2, s.Lee, s.Le1, s.Le2,
            s.L11, s.L12, s.L22, s.LeS, s.LSS, s.LS1, s.LS2, bl["be"], bl["A"], bl["b1"],
            bl["b2"], bl["a11"], bl["a12"], bl["a22"], bl["c1"], bl["c2"], self.n_samples,
            _RECENTRE, _RELIN, self._todo,
        )  # fmt: skip
        if m:
            self._rebuild(self._todo[:m].copy())
        self._posterior(update=False)
        sk.decide(
            mask, self.belief, k, self.detected, self.confidence, self.min_dwell, _TIE_RTOL,
            self._dec, self._dwell, self._dwell_h, self.isolation_step, self.isolated,
        )  # fmt: skip
        return self.belief.copy()

    # ------------------------------------------------------------- detection
    @property
    def noise_variance(self) -> np.ndarray:
        """Per episode, the sensor noise variances (m^2, bar^2) estimated from first
        differences of the residual (robust to its slow model-error part), the nominal ones
        until 20 samples are in."""
        with np.errstate(invalid="ignore", divide="ignore"):
            est = self._dsum / self._dn[:, None]
        return np.where(self._dn[:, None] >= 20, est, 1.0 / self._w0)

    def _rebuild(self, idx: np.ndarray) -> None:
        """Re-centre and replay the banks of episodes ``idx`` (see :func:`_rebuild.rebuild`)."""
        st = RebuildState(
            self.bank, self._w, self._w0, self.noise_variance, self._dn, self._h, self._p0_inv,
            self.theta_hat, self._grids, self.detected, self.onset_step, self.n_samples,
            self.sums, self._blocks, self._prev, self.block, self._threads,
        )  # fmt: skip
        rebuild(st, idx)

    # ------------------------------------------------------------- posterior
    def _usable_variants(self) -> np.ndarray:
        """(B, V) variants with prior weight: the predating model if onset_prior > 0, the
        onset model if onset_prior < 1."""
        u = np.ones((self.n, 2 * _NK), dtype=bool)
        u[:, :_NK] = self.onset_prior > 0.0
        u[:, _NK:] = self.onset_prior < 1.0
        return u

    def _posterior(self, update: bool = True) -> None:
        """Nuisance posterior, magnitude fit, tempers, Bayes factors and belief of every
        episode from its sums: one compiled call (:mod:`._iso_kernels`)."""
        s = self.sums
        bl = self._blocks
        used = int(self.n_samples.max()) // BLOCK + 1
        # one episode runs the serial kernel whatever the thread setting: no need to enter it
        with self._threads if self.n > 1 else _SERIAL:
            launch(
                ik.posterior_parallel, ik.posterior_serial, self.n,
                s.E, s.be, s.A, s.b1, s.b2, s.a11, s.a12, s.a22, s.c1, s.c2, s.Lee, s.Le1, s.Le2,
                s.L11, s.L12, s.L22, s.LeS, s.LSS, s.LS1, s.LS2, bl["be"], bl["A"], bl["b1"],
                bl["b2"], bl["a11"], bl["a12"], bl["a22"], bl["c1"], bl["c2"], used,
                self.bank.centre, self._p0_inv, self._grid_table, self._grid_size,
                self._spacing, self._usable, self.n_samples, self.temperature, self._log_w,
                self._log_prior, self.evidence_error, ev.CHI2_UPPER, self._M, self._dhat,
                self.theta_hat, self.temper, self.dispersion, self.rho, self.variant_temper,
                self._lbf, self.belief,
            )  # fmt: skip
        if update:
            self._update_decisions()

    def _onset_better(self, j: np.ndarray) -> np.ndarray:
        """Per episode: does the onset model of hypothesis j (index into HYPOTHESES, > 0)
        carry more prior-weighted evidence than the predating one?"""
        jj = np.maximum(j - 1, 0)
        rows = np.arange(self.n)
        lbf = self._lbf
        return np.asarray(self._log_w[1] + lbf[rows, _NK + jj] > self._log_w[0] + lbf[rows, jj])

    # ------------------------------------------------------------------ read
    def _update_decisions(self) -> None:
        b = self.belief
        top = b.max(axis=1, keepdims=True) * (1.0 - _TIE_RTOL)
        self._dec[:] = (b >= top).argmax(axis=1)

    def decision(self, b: int) -> int:
        """Index into :data:`HYPOTHESES` of episode ``b``'s most probable hypothesis."""
        return int(self._dec[b])

    @property
    def decisions(self) -> np.ndarray:
        """Index into :data:`HYPOTHESES` of each episode's most probable hypothesis (a copy)."""
        return self._dec.copy()

    def magnitude_estimates(self, b: int) -> dict[str, float]:
        """Maximum-likelihood magnitude of each fault kind in episode ``b`` (of the onset model
        with the larger prior-weighted evidence), units of :class:`FaultSampler`."""
        out = {}
        for j, kind in enumerate(FAULT_KINDS):
            better = bool(self._onset_better(np.full(self.n, j + 1))[b])
            t = self.theta_hat[b, _NK + j if better else j]
            out[kind] = float(t) + NOMINAL.get(kind, 0.0)
        return out
