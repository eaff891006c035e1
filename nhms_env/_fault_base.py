"""The fault contract: :class:`Fault`, its declared :class:`Effect` and :class:`FaultKind`.

Public through :mod:`nhms_env.faults` (the built-in kinds are declared there).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import FrozenInstanceError, dataclass
from typing import Any, ClassVar

import numpy as np

from ._validate import real_number
from .params import PARAMETER_NAMES

#: Input targets: the applied valve opening [m] and supply pressure [bar].
INPUTS = ("valve", "supply")
#: Measurement targets: the position [m] and pressure [bar] measurements.
MEASUREMENTS = ("y1", "y2")
#: Everything a fault can change: the plant's parameters, its inputs, its measurements.
TARGETS: tuple[str, ...] = (*PARAMETER_NAMES, *INPUTS, *MEASUREMENTS)
#: How a fault changes its target: ``add`` its magnitude, ``scale`` by it; ``noise`` (on
#: ``y1``/``y2`` only) multiplies that sensor's noise standard deviation.
MODES = ("add", "scale", "noise")


def finite(owner: str, name: str, value: object, unit: str) -> float:
    return real_number(f"{owner}.{name}", value, unit)


def set_interval(fault: object, owner: str, start: object, end: object) -> None:
    """Check a fault's ``start`` and ``end`` (s; ``end`` None: to the end of the run) and store
    them on the frozen ``fault``."""
    s = finite(owner, "start", start, "s")
    if s < 0.0:
        raise ValueError(f"{owner}.start must be >= 0 s, got {s}")
    e = None if end is None else finite(owner, "end", end, "s")
    if e is not None and e <= s:
        raise ValueError(f"{owner}.end ({e} s) must be later than start ({s} s)")
    object.__setattr__(fault, "start", s)
    object.__setattr__(fault, "end", e)


def non_negative(owner: str, name: str, value: object) -> float:
    """``value`` as a finite float >= 0 (a dimensionless factor), or a ValueError."""
    v = finite(owner, name, value, "")
    if v < 0.0:
        raise ValueError(f"{owner}.{name} must be >= 0, got {v}")
    return v


def _check_ramp(owner: str, ramp: object) -> float:
    r = finite(owner, "ramp", ramp, "s")
    if r < 0.0:
        raise ValueError(f"{owner}.ramp must be >= 0 s, got {r}")
    return r


def _check_target(owner: str, target: object, mode: object) -> None:
    if mode not in MODES:
        raise ValueError(f"{owner}.mode must be one of {MODES}, got {mode!r}")
    if target not in TARGETS:
        raise ValueError(f"{owner}.target must be one of {TARGETS}, got {target!r}")
    if mode == "noise" and target not in MEASUREMENTS:
        raise ValueError(f"{owner}: mode 'noise' needs a target in {MEASUREMENTS}, got {target!r}")


@dataclass(frozen=True)
class Effect:
    """One change a fault makes while active (from its ``start``).

    Parameters
    ----------
    target : str
        One of :data:`TARGETS`.
    mode : {"add", "scale", "noise"}
        ``add``: the target gains ``magnitude * r(t) + rate * (t - start)``; ``scale``: it is
        multiplied by ``1 + (magnitude - 1) r(t)``; ``noise``: the sensor noise sd is
        multiplied by ``magnitude``. ``r`` rises linearly from 0 to 1 over ``ramp`` s.
    magnitude : float
        Full size, in the target's unit (add) or dimensionless (scale, noise).
    ramp : float
        Rise time, s (0: a step).
    rate : float
        Growth rate of an added value (a drift), target unit per s; add mode only.
    """

    target: str
    mode: str
    magnitude: float
    ramp: float = 0.0
    rate: float = 0.0

    def __post_init__(self) -> None:
        _check_target("Effect", self.target, self.mode)
        if self.rate != 0.0 and self.mode != "add":
            raise ValueError(f"Effect.rate needs mode 'add', got mode {self.mode!r}")


class Fault:
    """Base of all fault kinds: an activity interval ``[start, end)`` and declared effects.

    A subclass declares the class attributes ``target`` (one of :data:`TARGETS`, or a tuple of
    them that the magnitude changes alike) and ``mode`` (one of :data:`MODES`), and then takes
    ``(start, magnitude, end=None, ramp=0.0)``. Optional declarations: ``name`` (the label;
    default the class name without ``Fault``, in snake case), ``unit`` (of the magnitude, for
    messages), ``magnitudes`` (the ``(low, high)`` range a ``FaultSampler`` draws from),
    ``signed`` (the sampler gives the magnitude a random sign) and ``limits`` (the allowed
    magnitudes; default any finite value to add, >= 0 to scale).
    """

    target: ClassVar[str | tuple[str, ...]]
    mode: ClassVar[str]
    name: ClassVar[str] = ""
    unit: ClassVar[str] = ""
    magnitudes: ClassVar[tuple[float, float] | None] = None
    signed: ClassVar[bool] = False
    limits: ClassVar[tuple[float, float] | None] = None

    start: float
    end: float | None
    magnitude: float
    ramp: float

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "name" not in cls.__dict__:
            base = re.sub(r"Fault$", "", cls.__name__) or cls.__name__
            cls.name = re.sub(r"(?<!^)(?=[A-Z])", "_", base).lower()
        if "target" in cls.__dict__ or "mode" in cls.__dict__:
            mode = getattr(cls, "mode", None)
            targets = _as_targets(getattr(cls, "target", None))
            for t in targets or (None,):
                _check_target(cls.__name__, t, mode)
            if cls.magnitudes is not None:
                lo, hi = (float(v) for v in cls.magnitudes)
                if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                    raise ValueError(f"{cls.__name__}.magnitudes must be a finite (low, high)")

    def __init__(
        self, start: float, magnitude: float, end: float | None = None, ramp: float = 0.0
    ) -> None:
        owner = type(self).__name__
        if not hasattr(type(self), "target"):
            raise TypeError(f"{owner} declares no target: set the class attributes target, mode")
        set_interval(self, owner, start, end)
        object.__setattr__(self, "magnitude", _check_magnitude(type(self), magnitude))
        object.__setattr__(self, "ramp", _check_ramp(owner, ramp))

    # frozen, compared and shown like the dataclasses of the built-in kinds
    def _key(self) -> tuple[Any, ...]:
        return (self.start, self.magnitude, self.end, self.ramp)

    def __setattr__(self, name: str, value: object) -> None:
        raise FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete field {name!r}")

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash((type(self), self._key()))

    def __repr__(self) -> str:
        return (
            f"{type(self).__qualname__}(start={self.start!r}, magnitude={self.magnitude!r}, "
            f"end={self.end!r}, ramp={self.ramp!r})"
        )

    @property
    def label(self) -> str:
        """The fault's name in trajectories and reports."""
        return type(self).name

    def effects(self) -> tuple[Effect, ...]:
        """What the fault changes while active: its declared target(s) and mode."""
        cls = type(self)
        return tuple(
            Effect(t, cls.mode, self.magnitude, self.ramp) for t in _as_targets(cls.target)
        )

    @classmethod
    def from_magnitude(cls, start: float, magnitude: float) -> Fault:
        """A permanent fault of this kind with ``magnitude`` from ``start`` [s]."""
        return cls(start, magnitude)

    @classmethod
    def kinds(cls) -> tuple[FaultKind, ...]:
        """The sampler's and the reports' kinds this class declares (one, by default)."""
        return (
            FaultKind(
                cls.name,
                cls.mode,
                cls.magnitudes,
                cls.signed,
                cls.from_magnitude,
                _as_targets(cls.target),
            ),
        )

    def active(self, t: np.ndarray | float) -> np.ndarray:
        """Boolean activity at time(s) ``t`` [s]: ``start <= t < end``."""
        tt = np.asarray(t, dtype=np.float64)
        on = tt >= self.start
        if self.end is not None:
            on &= tt < self.end
        return np.asarray(on)

    def event_times(self) -> tuple[float, ...]:
        """Times at which the fault changes the model non-smoothly, s."""
        times = [self.start] if self.end is None else [self.start, self.end]
        for r in sorted({e.ramp for e in self.effects() if e.ramp > 0.0}):
            if self.end is None or self.start + r < self.end:
                times.append(self.start + r)
        return tuple(times)


def _as_targets(target: object) -> tuple[str, ...]:
    if isinstance(target, tuple):
        return target
    return () if target is None else (target,)  # type: ignore[return-value]


def _check_magnitude(cls: type[Fault], magnitude: object) -> float:
    owner = cls.__name__
    unit = cls.unit if cls.mode == "add" else ""
    m = finite(owner, "magnitude", magnitude, unit)
    lo, hi = cls.limits or ((-math.inf, math.inf) if cls.mode == "add" else (0.0, math.inf))
    if not lo <= m <= hi:
        what = f"multiplies {cls.target}" if cls.mode != "add" else f"adds to {cls.target}"
        raise ValueError(
            f"{owner}.magnitude must be in [{lo:g}, {hi:g}] {unit}".rstrip()
            + f" (it {what}), got {m}"
        )
    return m


@dataclass(frozen=True)
class FaultKind:
    """One kind a :class:`~nhms_env.envs.FaultSampler` draws and a report names.

    Parameters
    ----------
    name : str
        The label of its faults.
    mode : str
        ``add`` or ``scale``: what "no fault" is (0 or 1), for scaling magnitudes.
    magnitudes : (float, float) or None
        The default range of its magnitude.
    signed : bool
        Whether a drawn magnitude gets a random sign.
    make : callable
        ``make(start, magnitude) -> Fault``.
    targets : tuple of str
        What its magnitude changes (for the structural model).
    """

    name: str
    mode: str
    magnitudes: tuple[float, float] | None
    signed: bool
    make: Callable[[float, float], Fault]
    targets: tuple[str, ...] = ()


for _cls in (Effect, Fault, FaultKind):
    _cls.__module__ = "nhms_env.faults"  # documented and pickled under their public module
