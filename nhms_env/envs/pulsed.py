"""A perturbation that concentrates part of its energy in time: PRBS carrier plus pulses.

Why: measured, at a small energy budget a perturbation spread evenly over the episode (PRBS,
sinusoid) leaves a third to a half of the friction faults decided as no_fault. Our reading
of the LuGre model: a small force keeps the piston in the pre-sliding regime, where the
bristle stiffness sigma0 (not changed by a friction fault) dominates and the friction
parameters (Fc, Fs, sigma2) barely show. The force
has to reach breakaway for friction to show, and a perturbation's energy grows with the
square of its amplitude, so a few short strong pulses buy far more friction evidence per unit
of energy than the same energy spread thin. On the nominal model (the separation of
:mod:`.design`: onset at the first sample, mid-range magnitudes, nuisance projected out, in
noise units) at E = 0.0025 over 1 s, ``pulsed_at(0.0025)`` (half the energy in one 5-step
pulse on both channels, half in the carrier) separates friction from no fault by 86, a PRBS
carrying the whole budget by 9. The flow faults (leakage, valve gain, supply bias) instead
need sustained, moderate excitation of the pressure dynamics, which the PRBS carrier gives.

The pulses are placed after the latest possible onset (the default sampler's random onsets
lie in the first half of the episode), so the fault is active when they fire, and early
enough that the isolator's onset detection, rebuild and dwell (docs/envs.md, "The
isolator") have time to act before the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import finite_positive, in_unit_interval, number, positive_integer
from .policies import Policy

__all__ = ["PulsedPRBSPolicy", "pulsed_at"]


@dataclass
class PulsedPRBSPolicy(Policy):
    """PRBS carrier with a fraction of the energy budget in a few short, strong pulses.

    The mean perturbation energy over ``horizon`` steps, mean 0.5 ||a||^2 of the normalised
    action, is exactly ``energy``: ``pulse_share`` of it in ``pulses`` pulses of
    ``pulse_width`` steps (alternating sign, a share ``split`` of their energy on the valve),
    the rest in a two-channel PRBS (+-c on each channel, bits of ``period`` steps, from a
    seeded numpy Generator) on every step outside the pulses.

    Parameters
    ----------
    energy : float
        Mean perturbation energy per step, > 0 (normalised actions).
    pulse_share : float
        Fraction of the energy in the pulses, in [0, 1].
    pulses : int
        Number of pulses (>= 1), evenly spaced from ``pulse_start`` to ``pulse_end`` (one
        pulse fires at ``pulse_start``).
    pulse_width : int
        Steps per pulse (>= 1).
    pulse_start, pulse_end : float
        Time of the first and the last pulse, s (``0 <= pulse_start <= pulse_end``, the
        last pulse must end within the horizon).
    split : float
        Share of the pulse energy on the valve channel, in [0, 1].
    period : int
        Steps per PRBS bit (>= 1).
    horizon : int
        Episode length in steps (the env's ``horizon``; the energy is averaged over it).
    seed : int, optional
        Seed of the PRBS bits; ``reset(seed)`` overrides it.
    dt : float
        Env sample interval, s.

    Raises
    ------
    ValueError
        For an argument out of range, or when the pulses would need an amplitude above 1
        (widen them or lower ``pulse_share``).
    """

    energy: float
    pulse_share: float = 0.5
    pulses: int = 1
    pulse_width: int = 5
    pulse_start: float = 0.6
    pulse_end: float = 0.6
    split: float = 0.5
    period: int = 50
    horizon: int = 1000
    seed: int | None = 0
    dt: float = 1e-3

    def __post_init__(self) -> None:
        number("energy", self.energy, "a positive finite number", finite_positive)
        for name in ("pulse_share", "split"):
            number(name, getattr(self, name), "a number in [0, 1]", in_unit_interval)
        for name in ("pulses", "pulse_width", "period", "horizon"):
            positive_integer(name, getattr(self, name))
        number("dt", self.dt, "a positive time step in s", finite_positive)
        if not 0.0 <= self.pulse_start <= self.pulse_end:
            raise ValueError(
                f"need 0 <= pulse_start <= pulse_end (s), got {self.pulse_start!r}, "
                f"{self.pulse_end!r}"
            )
        times = np.linspace(self.pulse_start, self.pulse_end, self.pulses)
        self._starts = np.round(times / self.dt).astype(np.int64)
        n_pulse = self.pulses * self.pulse_width
        if np.any(np.diff(self._starts) < self.pulse_width):
            raise ValueError("pulses overlap: space pulse_start..pulse_end wider or narrow them")
        if self._starts[-1] + self.pulse_width > self.horizon:
            raise ValueError(
                f"the last pulse ends after the horizon ({self.horizon} steps): move pulse_end"
            )
        if n_pulse >= self.horizon and self.pulse_share < 1.0:
            raise ValueError("the pulses fill the horizon: no steps left for the carrier")
        total = float(self.energy) * self.horizon  # sum over the episode of 0.5 ||a||^2
        per_step = self.pulse_share * total / n_pulse
        self._pulse = np.array(
            [math.sqrt(2.0 * per_step * self.split), math.sqrt(2.0 * per_step * (1 - self.split))]
        )
        if self._pulse.max() > 1.0:
            raise ValueError(
                f"the pulses need amplitude {self._pulse.max():.3g} > 1: widen them "
                "(pulse_width, pulses) or lower pulse_share"
            )
        rest = self.horizon - n_pulse
        self._carrier = math.sqrt((1.0 - self.pulse_share) * total / rest) if rest else 0.0
        if self._carrier > 1.0:
            raise ValueError(f"the carrier needs amplitude {self._carrier:.3g} > 1")
        self.reset(self.seed)

    @property
    def pulse_amplitude(self) -> np.ndarray:
        """Pulse amplitude per channel (valve, supply), normalised."""
        return self._pulse.copy()

    @property
    def carrier_amplitude(self) -> float:
        """PRBS level on each channel, normalised."""
        return self._carrier

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(self.seed if seed is None else seed)
        self._bits = np.ones(2)

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        i = int(np.searchsorted(self._starts, k, side="right")) - 1
        if i >= 0 and k < self._starts[i] + self.pulse_width:
            return np.asarray((-1.0 if i % 2 else 1.0) * self._pulse)
        # the carrier's bits count carrier steps only, so the pulses cut no bit short
        carrier_step = k - int(np.clip(k - self._starts, 0, self.pulse_width).sum())
        if carrier_step % self.period == 0:
            self._bits = np.where(self._rng.random(2) < 0.5, -1.0, 1.0)
        return np.asarray(self._carrier * self._bits)


def pulsed_at(
    energy: float,
    *,
    pulse_share: float = 0.5,
    pulses: int = 1,
    min_width: int = 5,
    pulse_start: float = 0.6,
    pulse_end: float | None = None,
    split: float = 0.5,
    period: int = 50,
    horizon: int = 1000,
    seed: int | None = 0,
    dt: float = 1e-3,
) -> PulsedPRBSPolicy:
    """:class:`PulsedPRBSPolicy` of mean energy ``energy`` whose pulses are the narrowest of
    at least ``min_width`` steps that stay within amplitude 1 (a full-amplitude step on both
    channels carries 1 unit of 0.5 ||a||^2). ``pulse_end`` defaults to ``pulse_start``;
    the other arguments are the policy's."""
    number("energy", energy, "a positive finite number", finite_positive)
    positive_integer("min_width", min_width)
    positive_integer("pulses", pulses)
    need = pulse_share * float(energy) * horizon / pulses  # pulse steps at amplitude 1
    return PulsedPRBSPolicy(
        float(energy),
        pulse_share=pulse_share,
        pulses=pulses,
        pulse_width=max(min_width, math.ceil(need - 1e-9)),
        pulse_start=pulse_start,
        pulse_end=pulse_start if pulse_end is None else pulse_end,
        split=split,
        period=period,
        horizon=horizon,
        seed=seed,
        dt=dt,
    )
