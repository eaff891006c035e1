"""Perturbations designed for information, and a cross-entropy search at fixed energy.

:func:`design_input` is auxiliary-signal design in the spirit of Campbell & Nikoukhah
(*Auxiliary Signal Design for Failure Detection*, 2004): among two-tone sinusoids of a given
mean perturbation energy it picks the one that maximises the *worst-case separation* between
the hypotheses' predicted outputs. The separation of fault i from hypothesis j is the part of
i's predicted output shift (nominal model, typical magnitude, onset at the first sample) that
neither j's own signature (at any magnitude) nor the nuisance (c_L, flow gain, beta) can
explain, in noise units: ``|| P_perp[N, S_j] (y_i - y_0) ||^2_W`` summed over the design
horizon. It is the non-centrality of the GLR test between the two, so maximising its minimum
over pairs makes the weakest pair as separable as the energy allows.

:func:`optimise_cem_energy` searches the same family (energy split and two log-frequencies)
by the cross-entropy method, scored by the mean log-belief in the truth on stratified training
episodes (a proper scoring rule: it rewards right *and* calibrated beliefs).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import finite_positive, number, positive_integer
from ..params import NHMSParameters
from ..simulator import SensorNoise
from ..stepper import NHMSStepper
from ._bank import NUISANCE_NAMES, SIMULATED, _field
from ._defaults import PLANT_DEFAULTS
from .fault_sampler import DEFAULT_MAGNITUDES, FAULT_KINDS, FaultSampler, make_fault
from .policies import SinusoidPolicy, stratified_seeds

__all__ = ["CEMEnergyResult", "DesignResult", "design_input", "optimise_cem_energy", "sinusoid_at"]


def sinusoid_at(
    energy: float,
    split: float,
    frequency: Sequence[float],
    dt: float = 1e-3,
    horizon: int = 1000,
) -> Any:
    """Two-tone sinusoid of mean perturbation energy ``energy`` (mean 0.5 ||a||^2), a fraction
    ``split`` of it on the valve channel; amplitudes are capped at 1. ``energy`` is also the
    policy's budget over ``horizon`` steps, which it never exceeds (:class:`SinusoidPolicy`)."""
    if not (math.isfinite(energy) and energy >= 0):
        raise ValueError(f"energy must be a finite number >= 0, got {energy!r}")
    if not 0.0 <= split <= 1.0:
        raise ValueError(f"split must be in [0, 1], got {split!r}")
    a0 = min(1.0, math.sqrt(4.0 * energy * split))
    a1 = min(1.0, math.sqrt(4.0 * energy * (1.0 - split)))
    freq = tuple(float(f) for f in frequency)
    return SinusoidPolicy((a0, a1), freq, 0.0, dt, energy=float(energy), horizon=horizon)


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`design_input`: the chosen policy and every candidate's criterion."""

    policy: SinusoidPolicy
    energy: float
    candidates: np.ndarray  # (n, 3): split, valve frequency [Hz], supply frequency [Hz]
    separation: np.ndarray  # (n, pairs): separation of each ordered pair, noise units
    pairs: tuple[tuple[str, str], ...]

    @property
    def worst(self) -> np.ndarray:
        """Worst-case separation of each candidate."""
        return np.asarray(self.separation.min(axis=1))

    def to_frame(self) -> Any:
        import pandas as pd

        df = pd.DataFrame(self.candidates, columns=["split", "f_valve_hz", "f_supply_hz"])
        df["worst_separation"] = self.worst
        df["worst_pair"] = ["/".join(self.pairs[int(i)]) for i in self.separation.argmin(axis=1)]
        return df.sort_values("worst_separation", ascending=False, ignore_index=True)

    def summary(self) -> str:
        best = int(np.argmax(self.worst))
        s, f0, f1 = self.candidates[best]
        pair = self.pairs[int(self.separation[best].argmin())]
        return (
            f"designed input at energy {self.energy:g}: split {s:.2f} to the valve, "
            f"{f0:g} Hz / {f1:g} Hz; worst pair {pair[0]} vs {pair[1]}, separation "
            f"{self.worst[best]:.3g} (noise units) of {len(self.candidates)} candidates"
        )

    def plot(self, *, ax: Any = None) -> Any:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6, 3.5)) if ax is None else ax.figure
        ax = fig.add_subplot() if ax is None else ax
        order = np.argsort(self.worst)
        ax.plot(self.worst[order], lw=1)
        ax.set_yscale("log")
        ax.set_xlabel("candidate (sorted)")
        ax.set_ylabel("worst-case separation")
        return fig


def _params_at(p: NHMSParameters, name: str, logf: float) -> NHMSParameters:
    f = _field(name)
    return p.replace(**{f: getattr(p, f) * math.exp(logf)})


def design_input(
    energy: float,
    *,
    params: NHMSParameters | None = PLANT_DEFAULTS.params,
    dt: float = PLANT_DEFAULTS.dt,
    valve: float = PLANT_DEFAULTS.valve,
    supply: float = PLANT_DEFAULTS.supply,
    valve_range: float = PLANT_DEFAULTS.valve_range,
    supply_range: float = PLANT_DEFAULTS.supply_range,
    noise: SensorNoise | None = PLANT_DEFAULTS.noise,
    magnitudes: Mapping[str, tuple[float, float]] | None = None,
    nuisance: Mapping[str, float] | None = None,
    duration: float = 0.5,
    frequencies: Sequence[float] = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 13.0),
    splits: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0),
) -> DesignResult:
    """The two-tone sinusoid of mean energy ``energy`` with the largest worst-case separation.

    Parameters
    ----------
    energy : float
        Mean perturbation energy 0.5 ||a||^2 per step (normalised actions), > 0.
    params, dt, valve, supply, valve_range, supply_range, noise
        The nominal model and operating point, as the env's.
    magnitudes : mapping, optional
        Fault magnitude ranges; the design uses each kind's mid-range (sensor biases: +).
    nuisance : mapping, optional
        Relative sds of the nuisance the diagnoser integrates out (default c_L 0.1, flow
        gain 0.05, beta 0.1); their directions are projected out of the separation.
    duration : float
        Design horizon, s.
    frequencies, splits
        The candidate grid: tone frequencies (Hz) of each channel and the valve's share of
        the energy.
    """
    number("energy", energy, "a positive finite number", finite_positive)
    prm = NHMSParameters.with_base_leakage() if params is None else params
    nz = SensorNoise() if noise is None else noise
    mags = dict(DEFAULT_MAGNITUDES)
    mags.update(dict(magnitudes or {}))
    nus = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1} if nuisance is None else dict(nuisance)
    names = [k for k in NUISANCE_NAMES if nus.get(k, 0.0) > 0]
    cands = np.array(list(itertools.product(splits, frequencies, frequencies)), dtype=float)
    T = max(2, round(duration / dt))
    rows = 1 + len(names) + len(SIMULATED)
    st = NHMSStepper(len(cands) * rows, dt)
    specs: list[tuple[NHMSParameters, tuple]] = [(prm, ())]
    specs += [(_params_at(prm, k, 0.5 * math.sqrt(math.log1p(nus[k] ** 2))), ()) for k in names]
    typ = {k: 0.5 * (lo + hi) for k, (lo, hi) in mags.items()}
    specs += [(prm, (make_fault(k, typ[k], dt),)) for k in SIMULATED]
    for c in range(len(cands)):
        for r, (p, fl) in enumerate(specs):
            st.configure(c * rows + r, params=p, faults=fl, valve=valve, supply=supply)
    pols = [sinusoid_at(energy, s, (f0, f1), dt) for s, f0, f1 in cands]
    amp = np.array([p._a for p in pols])
    frq = np.array([p._f for p in pols])
    Y = np.empty((T, len(cands), rows, 2))
    for k in range(T):
        Y[k] = st.state[:, [0, 2]].reshape(len(cands), rows, 2)
        a = amp * np.sin(2.0 * math.pi * frq * k * dt)
        st.step(
            np.repeat(valve + valve_range * a[:, 0], rows),
            np.repeat(supply + supply_range * a[:, 1], rows),
        )
    sep, pairs = _separations(Y, nz, names, nus, typ)
    best = int(np.argmax(sep.min(axis=1)))
    s, f0, f1 = cands[best]
    return DesignResult(sinusoid_at(energy, s, (f0, f1), dt), float(energy), cands, sep, pairs)


def _separations(
    Y: np.ndarray,
    nz: SensorNoise,
    names: list[str],
    nus: Mapping[str, float],
    typ: Mapping[str, float],
) -> tuple[np.ndarray, tuple[tuple[str, str], ...]]:
    """Worst-case separations of every candidate from the copies' outputs Y (T, C, rows, 2)."""
    T, C = Y.shape[:2]
    sw = np.array([1.0 / nz.position_std, 1.0 / nz.pressure_std])
    c0 = Y[:, :, 0]
    D = len(names)
    steps = np.array([0.5 * math.sqrt(math.log1p(nus[k] ** 2)) for k in names])
    N = (Y[:, :, 1 : 1 + D] - c0[:, :, None]) / steps[:, None] if D else np.zeros((T, C, 0, 2))
    shifts = {}
    for j, kind in enumerate(SIMULATED):
        shifts[kind] = Y[:, :, 1 + D + j] - c0
    one = np.zeros((T, C, 2))
    for kind, ch in (("position_sensor", 0), ("pressure_sensor", 1)):
        s = one.copy()
        s[:, :, ch] = typ[kind]
        shifts[kind] = s

    # whitened, stacked over (time, channel): (C, 2T, .)
    def flat(a: np.ndarray) -> np.ndarray:
        return np.moveaxis(a * sw, 1, 0).reshape(C, -1)

    Nf = np.moveaxis(N * sw, 1, 0).transpose(0, 2, 1, 3).reshape(C, D, -1)
    S = {k: flat(v) for k, v in shifts.items()}
    pairs = [(i, "no_fault") for i in FAULT_KINDS]
    pairs += [(i, j) for i in FAULT_KINDS for j in FAULT_KINDS if i != j]
    out = np.empty((C, len(pairs)))
    for p, (fi, fj) in enumerate(pairs):
        basis = Nf if fj == "no_fault" else np.concatenate([Nf, S[fj][:, None, :]], axis=1)
        for c in range(C):
            x = S[fi][c]
            B = basis[c].T
            if B.shape[1]:
                coef, *_ = np.linalg.lstsq(B, x, rcond=None)
                x = x - B @ coef
            out[c, p] = float(x @ x)
    return out, tuple(pairs)


@dataclass(frozen=True)
class CEMEnergyResult:
    """Outcome of :func:`optimise_cem_energy`."""

    policy: SinusoidPolicy
    params: np.ndarray  # (split, log f_valve, log f_supply)
    history: np.ndarray  # (iteration, best score, mean elite score)
    seeds: tuple[int, ...]

    def summary(self) -> str:
        s, l0, l1 = self.params
        return (
            f"CEM at fixed energy: split {s:.2f}, {math.exp(l0):.2f} Hz / {math.exp(l1):.2f} Hz, "
            f"best mean log-belief {self.history[-1, 1]:.3f} on {len(self.seeds)} episodes"
        )


def optimise_cem_energy(
    env_kwargs: Mapping[str, Any],
    energy: float,
    *,
    iterations: int = 4,
    population: int = 8,
    elite: int = 3,
    per_hypothesis: int = 3,
    seed: int = 0,
) -> CEMEnergyResult:
    """Cross-entropy search over (split, log f_valve, log f_supply) at fixed ``energy``.

    Each candidate is scored by the mean log-belief in the true hypothesis (floored at 1e-6)
    over the same stratified training episodes (``per_hypothesis`` of each hypothesis the
    env's sampler draws, seeds from ``10**6 + 1000 seed``, disjoint from evaluation seeds).
    """
    from .evaluation import run_episodes

    for name, v in (("iterations", iterations), ("population", population)):
        positive_integer(name, v)
    if not 1 <= elite <= population:
        raise ValueError(f"elite must be in [1, population], got {elite!r}")
    dt = float(env_kwargs.get("dt", 1e-3))
    sampler = env_kwargs.get("fault_sampler") or FaultSampler()
    seeds = _stratified_seeds(sampler, dt, per_hypothesis, 10**6 + 1000 * seed)
    rng = np.random.default_rng(seed)
    mean = np.array([0.5, math.log(3.0), math.log(2.0)])
    std = np.array([0.3, 0.8, 0.8])
    lo = np.array([0.0, math.log(0.3), math.log(0.3)])
    hi = np.array([1.0, math.log(20.0), math.log(20.0)])
    best_x, best_s, hist = mean.copy(), -np.inf, []
    for it in range(iterations):
        xs = np.clip(mean + std * rng.standard_normal((population, 3)), lo, hi)
        scores = np.empty(population)
        for j, x in enumerate(xs):
            pol = sinusoid_at(energy, float(x[0]), np.exp(x[1:]), dt)
            r = run_episodes(env_kwargs, pol, seeds)
            scores[j] = float(
                np.log(np.maximum(r.belief[np.arange(len(seeds)), r.truth], 1e-6)).mean()
            )
        order = np.argsort(scores)[::-1][:elite]
        mean = xs[order].mean(axis=0)
        std = xs[order].std(axis=0) + np.array([0.05, 0.1, 0.1])
        if scores[order[0]] > best_s:
            best_s, best_x = float(scores[order[0]]), xs[order[0]].copy()
        hist.append((it, best_s, float(scores[order].mean())))
    pol = sinusoid_at(energy, float(best_x[0]), np.exp(best_x[1:]), dt)
    return CEMEnergyResult(pol, best_x, np.array(hist), tuple(seeds))


def _stratified_seeds(sampler: FaultSampler, dt: float, per: int, start: int) -> list[int]:
    """:func:`~nhms_env.envs.stratified_seeds` of ``sampler`` (the name existing code uses)."""
    return stratified_seeds(sampler, per, start, dt=dt)
