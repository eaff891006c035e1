"""Fault objects for the NHMS simulator.

A simulation takes a list of faults. Overlapping faults compose (leakage magnitudes add,
friction and actuator gains multiply, biases add); an intermittent fault is several entries.
Each fault is active on ``[start, end)`` (``end=None``: until the end of the run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import to_float

__all__ = [
    "ACTUATORS",
    "SENSORS",
    "ActuatorFault",
    "Fault",
    "FrictionFault",
    "LeakageFault",
    "SensorFault",
]

SENSORS = ("position", "pressure")
ACTUATORS = ("valve", "supply")


def _finite(owner: str, name: str, value: object, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{owner}.{name} must be a real number ({unit}), got {value!r}")
    v = to_float(value)
    if not math.isfinite(v):
        raise ValueError(f"{owner}.{name} must be finite ({unit}), got {v}")
    return v


def _check_interval(owner: str, start: object, end: object) -> tuple[float, float | None]:
    s = _finite(owner, "start", start, "s")
    if s < 0.0:
        raise ValueError(f"{owner}.start must be >= 0 s, got {s}")
    if end is None:
        return s, None
    e = _finite(owner, "end", end, "s")
    if e <= s:
        raise ValueError(f"{owner}.end ({e} s) must be later than start ({s} s)")
    return s, e


class Fault:
    """Base of all faults: an activity interval ``[start, end)`` and a label."""

    start: float
    end: float | None

    @property
    def label(self) -> str:  # pragma: no cover - overridden
        raise NotImplementedError

    def active(self, t: np.ndarray | float) -> np.ndarray:
        """Boolean activity at time(s) ``t`` [s]: ``start <= t < end``."""
        tt = np.asarray(t, dtype=np.float64)
        on = tt >= self.start
        if self.end is not None:
            on &= tt < self.end
        return np.asarray(on)

    def event_times(self) -> tuple[float, ...]:
        """Times at which the fault changes the model non-smoothly, s."""
        return (self.start,) if self.end is None else (self.start, self.end)


@dataclass(frozen=True, eq=True)
class LeakageFault(Fault):
    """Internal leakage increase: adds ``magnitude`` to c_L.

    Parameters
    ----------
    start : float
        Onset, s.
    magnitude : float
        Added leakage coefficient, cm^3/s/bar (negative values model a sealing improvement,
        as long as the total c_L stays >= 0).
    end : float, optional
        Disappearance, s; None for a permanent fault.
    ramp : float
        Time over which the full magnitude is reached linearly, s (0: a step).
    """

    start: float
    magnitude: float
    end: float | None = None
    ramp: float = 0.0

    def __post_init__(self) -> None:
        s, e = _check_interval("LeakageFault", self.start, self.end)
        object.__setattr__(self, "start", s)
        object.__setattr__(self, "end", e)
        m = _finite("LeakageFault", "magnitude", self.magnitude, "cm^3/s/bar")
        object.__setattr__(self, "magnitude", m)
        r = _finite("LeakageFault", "ramp", self.ramp, "s")
        if r < 0.0:
            raise ValueError(f"LeakageFault.ramp must be >= 0 s, got {r}")
        object.__setattr__(self, "ramp", r)

    @property
    def label(self) -> str:
        return "leakage"

    def offset(self, t: np.ndarray | float) -> np.ndarray:
        """Added c_L at time(s) ``t``, cm^3/s/bar."""
        tt = np.asarray(t, dtype=np.float64)
        if self.ramp > 0.0:
            frac = np.clip((tt - self.start) / self.ramp, 0.0, 1.0)
        else:
            frac = np.ones_like(tt)
        return np.asarray(np.where(self.active(tt), self.magnitude * frac, 0.0))

    def event_times(self) -> tuple[float, ...]:
        times = list(super().event_times())
        if self.ramp > 0.0 and (self.end is None or self.start + self.ramp < self.end):
            times.append(self.start + self.ramp)
        return tuple(times)


@dataclass(frozen=True, eq=True)
class FrictionFault(Fault):
    """Friction change: multiplies the Coulomb force Fc, stiction Fs and viscous sigma2.

    Parameters
    ----------
    start, end : float
        Activity interval, s.
    coulomb, stiction, viscous : float
        Positive multipliers of Fc, Fs and sigma2 (1: unchanged). A faulty stiction below the
        faulty Coulomb force (an inverted Stribeck curve) is allowed: the LuGre model stays
        well defined because ``g(v) > 0`` for any positive Fc and Fs.
    """

    start: float
    end: float | None = None
    coulomb: float = 1.0
    stiction: float = 1.0
    viscous: float = 1.0

    def __post_init__(self) -> None:
        s, e = _check_interval("FrictionFault", self.start, self.end)
        object.__setattr__(self, "start", s)
        object.__setattr__(self, "end", e)
        for name in ("coulomb", "stiction", "viscous"):
            v = _finite("FrictionFault", name, getattr(self, name), "multiplier")
            if v <= 0.0 and name != "viscous":
                raise ValueError(f"FrictionFault.{name} must be > 0, got {v}")
            if v < 0.0:
                raise ValueError(f"FrictionFault.{name} must be >= 0, got {v}")
            object.__setattr__(self, name, v)

    @property
    def label(self) -> str:
        return "friction"


@dataclass(frozen=True, eq=True)
class SensorFault(Fault):
    """Measurement fault on the position (y1) or pressure (y2) sensor.

    The faulty measurement is ``y + bias + drift (t - start) + noise_scale * noise``.

    Parameters
    ----------
    sensor : {"position", "pressure"}
        Which sensor.
    start, end : float
        Activity interval, s.
    bias : float
        Offset, m (position) or bar (pressure).
    drift : float
        Offset rate, m/s or bar/s, from ``start``.
    noise_scale : float
        Multiplier (>= 0) of the sensor's noise standard deviation.
    """

    sensor: str
    start: float
    end: float | None = None
    bias: float = 0.0
    drift: float = 0.0
    noise_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.sensor not in SENSORS:
            raise ValueError(f"SensorFault.sensor must be one of {SENSORS}, got {self.sensor!r}")
        s, e = _check_interval("SensorFault", self.start, self.end)
        object.__setattr__(self, "start", s)
        object.__setattr__(self, "end", e)
        unit = "m" if self.sensor == "position" else "bar"
        object.__setattr__(self, "bias", _finite("SensorFault", "bias", self.bias, unit))
        object.__setattr__(self, "drift", _finite("SensorFault", "drift", self.drift, unit + "/s"))
        ns = _finite("SensorFault", "noise_scale", self.noise_scale, "multiplier")
        if ns < 0.0:
            raise ValueError(f"SensorFault.noise_scale must be >= 0, got {ns}")
        object.__setattr__(self, "noise_scale", ns)

    @property
    def label(self) -> str:
        return f"{self.sensor}_sensor"


@dataclass(frozen=True, eq=True)
class ActuatorFault(Fault):
    """Actuator fault: the applied input is ``gain * command + bias``.

    Parameters
    ----------
    actuator : {"valve", "supply"}
        Valve opening (a1, bias in m) or supply pressure (a2, bias in bar).
    start, end : float
        Activity interval, s.
    bias : float
        Offset, m or bar.
    gain : float
        Multiplier of the command (>= 0).
    """

    actuator: str
    start: float
    end: float | None = None
    bias: float = 0.0
    gain: float = 1.0

    def __post_init__(self) -> None:
        if self.actuator not in ACTUATORS:
            raise ValueError(
                f"ActuatorFault.actuator must be one of {ACTUATORS}, got {self.actuator!r}"
            )
        s, e = _check_interval("ActuatorFault", self.start, self.end)
        object.__setattr__(self, "start", s)
        object.__setattr__(self, "end", e)
        unit = "m" if self.actuator == "valve" else "bar"
        object.__setattr__(self, "bias", _finite("ActuatorFault", "bias", self.bias, unit))
        g = _finite("ActuatorFault", "gain", self.gain, "multiplier")
        if g < 0.0:
            raise ValueError(f"ActuatorFault.gain must be >= 0, got {g}")
        object.__setattr__(self, "gain", g)

    @property
    def label(self) -> str:
        return f"{self.actuator}_actuator"
