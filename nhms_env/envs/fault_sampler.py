"""Random fault scenarios for the environments, drawn from the environment's ``np_random``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..faults import ActuatorFault, Fault, FrictionFault, LeakageFault, SensorFault

__all__ = ["FAULT_KINDS", "HYPOTHESES", "FaultSampler", "make_fault"]

#: Fault kinds a :class:`FaultSampler` can draw (equal to the simulator's fault labels).
FAULT_KINDS: tuple[str, ...] = (
    "leakage",
    "friction",
    "position_sensor",
    "pressure_sensor",
    "valve_actuator",
    "supply_actuator",
)
#: Diagnosis hypotheses: no fault, then one single fault of each kind.
HYPOTHESES: tuple[str, ...] = ("no_fault", *FAULT_KINDS)

#: Default magnitude ranges ``(low, high)`` of each kind, in the unit of its parameter:
#: leakage: added c_L [cm^3/s/bar]; friction: multiplier of Fc, Fs and sigma2 [-];
#: position sensor: bias [m]; pressure sensor: bias [bar]; valve actuator: gain [-];
#: supply actuator: bias [bar]. The leakage, valve and supply ranges are chosen to move the
#: operating point's load pressure by about the same 1.5-5.5 bar, so that the size of the
#: static shift alone cannot tell them apart (as passively it cannot in practice).
DEFAULT_MAGNITUDES: dict[str, tuple[float, float]] = {
    "leakage": (0.02, 0.08),
    "friction": (2.0, 4.0),
    "position_sensor": (1e-3, 3e-3),
    "pressure_sensor": (0.5, 1.5),
    "valve_actuator": (0.7, 0.9),
    "supply_actuator": (-7.0, -2.0),
}
# Kinds whose drawn magnitude gets a random sign (sensor biases can go either way).
_SIGNED = {"position_sensor", "pressure_sensor"}


def _check_onset(onset: Any) -> Any:
    if hasattr(onset, "rvs"):
        return onset
    if isinstance(onset, int | float | np.floating | np.integer) and not isinstance(onset, bool):
        onset = (onset, onset)
    try:
        a, b = (float(v) for v in onset)
    except (TypeError, ValueError):
        raise ValueError(
            "onset must be a time >= 0 s, a range (low, high) or a frozen scipy.stats "
            f"distribution, got {onset!r}"
        ) from None
    if not (math.isfinite(a) and math.isfinite(b) and 0.0 <= a <= b):
        raise ValueError(
            f"onset must be a time >= 0 s or a range (low, high) with 0 <= low <= high s, "
            f"got {onset!r}"
        )
    return (a, b)


def make_fault(kind: str, magnitude: float, start: float = 0.0) -> Fault:
    """One permanent fault of ``kind`` with ``magnitude`` (units as in :class:`FaultSampler`).

    Parameters
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    magnitude : float
        Added c_L [cm^3/s/bar] (leakage), friction multiplier [-], sensor bias [m or bar],
        valve gain [-] (valve_actuator) or supply bias [bar] (supply_actuator).
    start : float
        Onset, s.
    """
    m = float(magnitude)
    if kind == "leakage":
        return LeakageFault(start, m)
    if kind == "friction":
        return FrictionFault(start, coulomb=m, stiction=m, viscous=m)
    if kind == "position_sensor":
        return SensorFault("position", start, bias=m)
    if kind == "pressure_sensor":
        return SensorFault("pressure", start, bias=m)
    if kind == "valve_actuator":
        return ActuatorFault("valve", start, gain=m)
    if kind == "supply_actuator":
        return ActuatorFault("supply", start, bias=m)
    raise ValueError(f"kind must be one of {FAULT_KINDS}, got {kind!r}")


@dataclass(frozen=True)
class FaultSampler:
    """Draws one random single-fault scenario (kind, size, onset) per episode.

    Parameters
    ----------
    kinds : sequence of str
        Hypotheses to draw from: ``"no_fault"`` and any of :data:`FAULT_KINDS`
        (default: all of :data:`HYPOTHESES`).
    probabilities : sequence of float, optional
        Probability of each entry of ``kinds`` (default: uniform); must sum to 1.
    magnitudes : mapping, optional
        ``kind -> (low, high)`` ranges overriding :data:`DEFAULT_MAGNITUDES`; the magnitude is
        uniform on the range (sensor biases get a random sign as well).
    onset : float, (float, float) or distribution
        Onset time of the fault, s: a fixed time; a range ``(low, high)``, drawn uniformly on
        the env's sample grid ``k dt`` (e.g. ``(0, 0.5)``: uniform over the first half of a
        1 s episode); or a frozen ``scipy.stats`` distribution (any object with
        ``rvs(random_state=...)``), drawn with the env's Generator, clipped at 0 and rounded up
        to the sample grid. ``0`` (default): the fault is present from the start, and the
        plant starts at its *faulty* equilibrium (the fault predates the episode). Any later
        onset starts the plant at its fault-free equilibrium; the diagnoser is told nothing.

    Notes
    -----
    Randomness comes only from the Generator passed to :meth:`sample` (the env's
    ``np_random``): the draw order is kind, magnitude, sign (signed kinds only), onset.
    """

    kinds: Sequence[str] = HYPOTHESES
    probabilities: Sequence[float] | None = None
    magnitudes: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    onset: Any = (0.0, 0.0)

    def __post_init__(self) -> None:
        kinds = tuple(self.kinds)
        if not kinds or any(k not in HYPOTHESES for k in kinds) or len(set(kinds)) != len(kinds):
            raise ValueError(
                f"kinds must be a non-empty sequence of distinct names from {HYPOTHESES}, "
                f"got {self.kinds!r}"
            )
        object.__setattr__(self, "kinds", kinds)
        if self.probabilities is not None:
            pr = np.asarray(self.probabilities, dtype=np.float64)
            if (
                pr.shape != (len(kinds),)
                or not np.isfinite(pr).all()
                or (pr < 0).any()
                or abs(pr.sum() - 1.0) > 1e-9
            ):
                raise ValueError(
                    f"probabilities must be {len(kinds)} non-negative numbers summing to 1, "
                    f"got {self.probabilities!r}"
                )
            object.__setattr__(self, "probabilities", tuple(float(p) for p in pr))
        mags = dict(DEFAULT_MAGNITUDES)
        for k, rng in dict(self.magnitudes).items():
            if k not in FAULT_KINDS:
                raise ValueError(f"magnitudes keys must be in {FAULT_KINDS}, got {k!r}")
            lo, hi = (float(v) for v in rng)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"magnitudes[{k!r}] must be a finite (low, high), got {rng!r}")
            mags[k] = (lo, hi)
        for k, (lo, hi) in mags.items():
            try:  # validate the whole range against the fault's own rules
                make_fault(k, lo)
                make_fault(k, hi)
            except ValueError as exc:
                raise ValueError(f"magnitudes[{k!r}] = {(lo, hi)} is not allowed: {exc}") from exc
        object.__setattr__(self, "magnitudes", mags)
        object.__setattr__(self, "onset", _check_onset(self.onset))

    def typical(self, kind: str) -> float:
        """Mid-range magnitude of ``kind`` (the isolator's linearisation point)."""
        lo, hi = self.magnitudes[kind]
        m = 0.5 * (lo + hi)
        return abs(m) if kind in _SIGNED else m

    def sample(self, rng: np.random.Generator, dt: float = 1e-3) -> tuple[str, tuple[Fault, ...]]:
        """Draw ``(kind, faults)``; ``faults`` is empty for ``"no_fault"``.

        Parameters
        ----------
        rng : numpy.random.Generator
            The environment's ``np_random``.
        dt : float
            Sample interval of the env, s (onsets fall on ``k dt``).
        """
        i = int(rng.choice(len(self.kinds), p=self.probabilities))
        kind = self.kinds[i]
        if kind == "no_fault":
            return kind, ()
        lo, hi = self.magnitudes[kind]
        m = float(rng.uniform(lo, hi))
        if kind in _SIGNED and rng.random() < 0.5:
            m = -m
        return kind, (make_fault(kind, m, self.draw_onset(rng, dt)),)

    def predates_probability(self, dt: float = 1e-3) -> float:
        """Probability that a drawn fault is present from the first sample (onset 0)."""
        if not isinstance(self.onset, tuple):
            return 0.0
        a, b = self.onset
        ka, kb = math.ceil(a / dt - 1e-9), math.floor(b / dt + 1e-9)
        if ka > 0:
            return 0.0
        return 1.0 / (kb - ka + 1) if kb > ka else 1.0

    def draw_onset(self, rng: np.random.Generator, dt: float = 1e-3) -> float:
        """One onset time on the sample grid, s (see ``onset``)."""
        if not isinstance(self.onset, tuple):
            t = float(np.asarray(self.onset.rvs(random_state=rng)).reshape(-1)[0])
            if not math.isfinite(t):
                raise ValueError(f"the onset distribution drew {t}, not a finite time")
            return math.ceil(max(t, 0.0) / dt - 1e-9) * dt
        a, b = self.onset
        ka, kb = math.ceil(a / dt - 1e-9), math.floor(b / dt + 1e-9)
        k0 = int(rng.integers(ka, kb + 1)) if kb > ka else ka
        return k0 * dt
