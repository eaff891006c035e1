"""A closed-loop perturbation: the pulsed PRBS design, with the energy moved by the belief.

:class:`AdaptiveDesignPolicy` reads the isolator's belief from the observation (entries 4-10,
:data:`HYPOTHESES` order, present with and without ``normalize_obs``) and decides, at each
of a few decision times, where the rest of its budget goes:

* it waits for the fault: the friction pulse (a short strong force that reaches breakaway,
  :mod:`.pulsed`) is fired once, at ``pulse_start``, by default ``max(0.6 s, latest_onset +
  onset_margin)``: after the latest onset the policy must cover, so that whatever fault the
  plant has is active when it fires (0.6 s, the pulsed design's time, for onsets up to
  0.5 s; 0.85 s for onsets up to 0.8 s). One pulse, not two: a confirmatory second pulse
  while friction leads was tried and gained nothing (benchmarks/results/active_diagnosis.md,
  "Closed loop, third version");
* the pulse fires only while the belief still gives friction a chance (friction at rest is
  invisible, so the belief then sits on no_fault / friction); once the belief has settled on
  a flow or sensor fault, the pulse's energy goes to the carrier, which excites the pressure
  dynamics that separate leakage, valve gain and supply bias;
* a reserve pulse at ``late_pulse`` s exists only when the caller puts the first pulse
  before ``latest_onset`` (``pulse_start`` given): it probes a fault that may have started
  after the first pulse, and fires only while no_fault / friction is still in play, else
  its energy also goes to the carrier;
* the carrier (two-channel PRBS, bits of ``period`` steps) is re-planned at every bit so that
  the budget still planned for it is spread evenly over the steps left.

The spend is tracked by the policy itself (mean 0.5 ||a||^2 over ``horizon``, the env's unit)
and every action is scaled so that the running spend never passes ``energy``: the policy
plans within its budget and does not rely on the env's ``energy_budget`` clamp.

Approximations (stated, not proven):

* the belief is read as the posterior it claims to be (it is quasi-Bayesian:
  docs/envs.md, "The isolator"); "friction in play" is the crude test
  ``b_no_fault + b_friction >= in_play``, not an expected-information computation;
* the value of the pulse and the carrier is taken from the open-loop design (pulse for
  friction, carrier for the flow trio) rather than recomputed per episode from the
  hypotheses' predicted outputs; the shares (30 % of the budget in the pulse, 70 % in the
  carrier) were chosen on training seeds (benchmarks/results/active_diagnosis.md, "Closed
  loop"), not optimised per budget or per plant;
* the decision times are fixed by the onset prior's support (``latest_onset``), not by an
  estimate of the onset in this episode: the policy waits as long as the prior says a fault
  may still start, and the isolator then has ``1 s - pulse_start`` to read the pulse
  (0.15 s for onsets up to 0.8 s; measured enough: friction reaches belief ~1 within 50 ms
  of the pulse);
* the policy relies on the isolator re-linearising an undetected episode after the pulse
  (samples 700, 800 and 900, :mod:`.batch_isolator`): the pulse drives a mismatched healthy
  plant into breakaway, where the linearisation learnt near rest is poor, and before those
  re-centres existed that error was read as friction in about 1 healthy plant in 11 of the
  headline cell (benchmarks/results/active_diagnosis.md, "Closed loop, third version"). A
  pulse after 0.9 s (``pulse_start`` or ``late_pulse``) gets no re-centre after it;
* the policy does not separate leakage from valve gain: at rest the two are the same c_L
  change, and no input within E = 0.006 separates them by itself (``design_input``'s
  separation <= 3.1); the carrier only keeps the pressure dynamics excited for the isolator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import (
    finite_non_negative,
    finite_positive,
    in_unit_interval,
    number,
    positive_integer,
)
from .fault_sampler import HYPOTHESES
from .policies import Policy

__all__ = ["AdaptiveDesignPolicy"]

#: The open-loop pulsed design's pulse time (:func:`.pulsed_at`), s: the earliest first pulse.
_PULSED_START = 0.6

_NO_FAULT = 4 + HYPOTHESES.index("no_fault")
_FRICTION = 4 + HYPOTHESES.index("friction")


@dataclass
class AdaptiveDesignPolicy(Policy):
    """Belief-driven PRBS carrier plus friction pulses within a hard energy budget.

    Parameters
    ----------
    energy : float
        Energy budget, mean 0.5 ||a||^2 of the normalised action over ``horizon`` steps, > 0.
    pulse_share : float
        Share of the budget planned for the first pulse, in [0, 1].
    late_share : float
        Share planned for the reserve pulse, in [0, 1 - pulse_share]; used only when the
        first pulse is before ``latest_onset``.
    pulse_width : int
        Steps per pulse (>= 1); the pulses must fit within amplitude 1.
    pulse_start : float, optional
        Time of the first pulse, s; default ``max(0.6, latest_onset + onset_margin)``. It
        must end within the horizon.
    late_pulse : float, optional
        Time of the reserve pulse, s (after the first pulse ends, ending within the horizon);
        default ``latest_onset + onset_margin`` (or right after the first pulse).
    latest_onset : float
        Latest fault onset the policy should cover, s (>= 0): 0.5 for the benchmark's
        onsets U(0, 0.5) s, 0.8 for U(0, 0.8) s.
    onset_margin : float
        Time between ``latest_onset`` and the default pulse, s (>= 0).
    in_play : float
        The pulses fire only while ``b_no_fault + b_friction >= in_play``, in [0, 1].
    split : float
        Share of the pulse energy on the valve channel, in [0, 1].
    period : int
        Steps per carrier bit (>= 1).
    horizon : int
        Episode length in steps (the env's ``horizon``).
    seed : int, optional
        Seed of the carrier bits; ``reset(seed)`` overrides it.
    dt : float
        Env sample interval, s.

    Raises
    ------
    ValueError
        For an argument out of range (named), or pulses that need an amplitude above 1.
    """

    energy: float
    pulse_share: float = 0.3
    late_share: float = 0.15
    pulse_width: int = 5
    pulse_start: float | None = None
    late_pulse: float | None = None
    latest_onset: float = 0.5
    onset_margin: float = 0.05
    in_play: float = 0.5
    split: float = 0.5
    period: int = 50
    horizon: int = 1000
    seed: int | None = 0
    dt: float = 1e-3

    def __post_init__(self) -> None:
        e = self.energy
        number("energy", e, "a positive finite number", finite_positive)
        for name in ("pulse_share", "late_share", "in_play", "split"):
            number(name, getattr(self, name), "a number in [0, 1]", in_unit_interval)
        if self.pulse_share + self.late_share > 1.0:
            raise ValueError(
                f"pulse_share + late_share must be <= 1, got {self.pulse_share + self.late_share!r}"
            )
        for name in ("pulse_width", "period", "horizon"):
            positive_integer(name, getattr(self, name))
        number("dt", self.dt, "a positive time step in s", finite_positive)
        lo = self.latest_onset
        number("latest_onset", lo, "a time >= 0 in s", finite_non_negative)
        number("onset_margin", self.onset_margin, "a time >= 0 in s", finite_non_negative)
        after = lo + self.onset_margin  # the first time every fault has started, s
        t1 = max(_PULSED_START, after) if self.pulse_start is None else self.pulse_start
        number("pulse_start", t1, "a time >= 0 in s", finite_non_negative)
        self._k1 = round(t1 / self.dt)
        if self._k1 + self.pulse_width > self.horizon:
            raise ValueError(
                f"the first pulse ({t1!r} s) ends after the horizon ({self.horizon} steps): "
                "lower latest_onset or onset_margin, or set pulse_start"
            )
        # the reserve pulse only where a fault can start after the first one
        self._late = float(self.late_share) if lo > t1 else 0.0
        if self.late_pulse is None:
            t2 = max(after, t1 + self.pulse_width * self.dt)
        else:
            t2 = number("late_pulse", self.late_pulse, "a time >= 0 in s", finite_non_negative)
        self._k2 = round(t2 / self.dt)
        if (self._late > 0 or self.late_pulse is not None) and (
            self._k1 + self.pulse_width > self._k2 or self._k2 + self.pulse_width > self.horizon
        ):
            raise ValueError(
                "late_pulse: the reserve pulse must start after the first one ends "
                f"({t1!r} s + {self.pulse_width} steps) and end within the horizon "
                f"({self.horizon} steps), got {t2!r} s"
            )
        self._total = float(e) * self.horizon  # the budget as a sum of 0.5 ||a||^2
        for name in ("pulse_share", "late_share"):
            per_step = getattr(self, name) * self._total / self.pulse_width
            amp = math.sqrt(2.0 * per_step * max(self.split, 1.0 - self.split))
            if amp > 1.0:
                raise ValueError(
                    f"{name}: the pulse needs amplitude {amp:.3g} > 1; widen it (pulse_width) "
                    f"or lower {name}"
                )
        self.reset(self.seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(self.seed if seed is None else seed)
        self._spent = 0.0
        self._reserved = (self.pulse_share + self._late) * self._total
        self._pulse_amp = np.zeros(2)
        self._pulse_end = -1
        self._sign = 1.0
        self._k = 0
        self._bits = np.ones(2)
        self._level = 0.0
        self._carrier_steps = 0

    @property
    def spent(self) -> float:
        """Energy spent so far in this episode (mean 0.5 ||a||^2 over ``horizon``)."""
        return self._spent / self.horizon

    def _steps_left(self, k: int) -> int:
        """Carrier steps from k to the end (the pulse steps still planned excluded)."""
        left = self.horizon - k
        for kp, share in ((self._k1, self.pulse_share), (self._k2, self._late)):
            if kp >= k and share > 0:
                left -= self.pulse_width
        return max(left, 1)

    def _decide_pulse(self, obs: np.ndarray, share: float) -> None:
        """At a pulse time: fire (friction still in play) or hand the share to the carrier."""
        planned = share * self._total
        self._reserved = max(self._reserved - planned, 0.0)
        b = np.asarray(obs, dtype=np.float64)
        if share > 0 and b[_NO_FAULT] + b[_FRICTION] >= self.in_play:
            per_step = planned / self.pulse_width
            self._pulse_amp = np.array(
                [math.sqrt(2 * per_step * self.split), math.sqrt(2 * per_step * (1 - self.split))]
            )
            self._pulse_end = self._k + self.pulse_width
            self._sign = -1.0 if self._k == self._k2 else 1.0
        self._carrier_steps = 0  # re-plan the carrier now

    def act(self, obs: np.ndarray, k: int) -> np.ndarray:
        self._k = k
        if k == self._k1:
            self._decide_pulse(obs, self.pulse_share)
        elif k == self._k2 and self._late > 0:
            self._decide_pulse(obs, self._late)
        if k < self._pulse_end:
            a = self._sign * self._pulse_amp
        else:
            if self._carrier_steps % self.period == 0:
                self._bits = np.where(self._rng.random(2) < 0.5, -1.0, 1.0)
                free = max(self._total - self._spent - self._reserved, 0.0)
                # per-step 0.5 ||a||^2 = level^2 with +-level on both channels
                self._level = min(1.0, math.sqrt(free / self._steps_left(k)))
            self._carrier_steps += 1
            a = self._level * self._bits
        return self._within_budget(np.asarray(a, dtype=np.float64))

    def _within_budget(self, a: np.ndarray) -> np.ndarray:
        """Scale ``a`` so the spend stays within the budget; book what it costs."""
        a = np.clip(a, -1.0, 1.0)
        cost = 0.5 * float(a @ a)
        left = max(self._total - self._spent, 0.0)
        if cost > left:
            a = a * math.sqrt(left / cost) * (1.0 - 1e-12) if cost > 0 else a
            cost = 0.5 * float(a @ a)
        self._spent += cost
        return a
