"""Fault kinds of the NHMS simulator, declared as data.

A fault kind is a subclass of :class:`Fault` that declares what it changes and how::

    class BulkModulusFault(Fault):
        target = "beta"  # a field of NHMSParameters, "valve", "supply", "y1" or "y2"
        mode = "scale"  # "add" adds the magnitude, "scale" multiplies by it

It then takes ``(start, magnitude, end=None, ramp=0.0)`` and simulates everywhere a fault does
(``simulate``, ``simulate_batch``, the envs' fault schedules, benchmark scenarios); see
docs/faults.md. Each fault is active on ``[start, end)`` (``end=None``: until the end of the
run) and reaches its full size linearly over ``ramp`` seconds. Overlapping faults compose:
on one target, the scales multiply the nominal value and the additions are added to that.

The built-in kinds are declared the same way; those with more than one effect (friction's
three multipliers, a sensor's bias, drift and noise, an actuator's gain and bias) list them
in :meth:`Fault.effects`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._fault_base import (
    INPUTS,
    MEASUREMENTS,
    MODES,
    TARGETS,
    Effect,
    Fault,
    FaultKind,
    finite,
    non_negative,
    set_interval,
)

__all__ = [
    "ACTUATORS",
    "BUILTIN_FAULTS",
    "INPUTS",
    "MAX_LEAKAGE",
    "MEASUREMENTS",
    "MODES",
    "SENSORS",
    "TARGETS",
    "ActuatorFault",
    "Effect",
    "Fault",
    "FaultKind",
    "FrictionFault",
    "LeakageFault",
    "SensorFault",
]

SENSORS = ("position", "pressure")
ACTUATORS = ("valve", "supply")
#: Largest leakage magnitude, cm^3/s/bar: at 1 bar a flow of 1000 L/s, far beyond any
#: cylinder; it keeps the model's products finite (1e308 overflowed the integrator).
MAX_LEAKAGE = 1e6


@dataclass(frozen=True, eq=True)
class LeakageFault(Fault):
    """Internal leakage increase: adds ``magnitude`` to c_L.

    Parameters
    ----------
    start : float
        Onset, s.
    magnitude : float
        Added leakage coefficient, cm^3/s/bar, in [-1e6, 1e6] (negative values model a
        sealing improvement, as long as the total c_L stays >= 0).
    end : float, optional
        Disappearance, s; None for a permanent fault.
    ramp : float
        Time over which the full magnitude is reached linearly, s (0: a step).
    """

    target = "cL"
    mode = "add"
    unit = "cm^3/s/bar"
    magnitudes = (0.02, 0.08)
    limits = (-MAX_LEAKAGE, MAX_LEAKAGE)

    start: float
    magnitude: float
    end: float | None = None
    ramp: float = 0.0

    def __post_init__(self) -> None:
        Fault.__init__(self, self.start, self.magnitude, self.end, self.ramp)

    def offset(self, t: np.ndarray | float) -> np.ndarray:
        """Added c_L at time(s) ``t``, cm^3/s/bar."""
        tt = np.asarray(t, dtype=np.float64)
        if self.ramp > 0.0:
            frac = np.clip((tt - self.start) / self.ramp, 0.0, 1.0)
        else:
            frac = np.ones_like(tt)
        return np.asarray(np.where(self.active(tt), self.magnitude * frac, 0.0))


@dataclass(frozen=True, eq=True)
class FrictionFault(Fault):
    """Friction change: multiplies the Coulomb force Fc, stiction Fs and viscous sigma2.

    Declared as one magnitude on three targets (``FrictionFault.from_magnitude(start, m)``
    multiplies all three by ``m``); the constructor takes one multiplier each.

    Parameters
    ----------
    start, end : float
        Activity interval, s.
    coulomb, stiction, viscous : float
        Positive multipliers of Fc, Fs and sigma2 (1: unchanged). A faulty stiction below the
        faulty Coulomb force (an inverted Stribeck curve) is allowed: the LuGre model stays
        well defined because ``g(v) > 0`` for any positive Fc and Fs.
    """

    target = ("Fc", "Fs", "sigma2")
    mode = "scale"
    magnitudes = (2.0, 4.0)

    start: float
    end: float | None = None
    coulomb: float = 1.0
    stiction: float = 1.0
    viscous: float = 1.0

    def __post_init__(self) -> None:
        set_interval(self, "FrictionFault", self.start, self.end)
        for name in ("coulomb", "stiction", "viscous"):
            v = finite("FrictionFault", name, getattr(self, name), "")
            if v <= 0.0 and name != "viscous":
                raise ValueError(f"FrictionFault.{name} must be > 0, got {v}")
            if v < 0.0:
                raise ValueError(f"FrictionFault.{name} must be >= 0, got {v}")
            object.__setattr__(self, name, v)

    def effects(self) -> tuple[Effect, ...]:
        return (
            Effect("Fc", "scale", self.coulomb),
            Effect("Fs", "scale", self.stiction),
            Effect("sigma2", "scale", self.viscous),
        )

    @classmethod
    def from_magnitude(cls, start: float, magnitude: float) -> Fault:
        return cls(start, coulomb=magnitude, stiction=magnitude, viscous=magnitude)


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

    target = MEASUREMENTS
    mode = "add"

    sensor: str
    start: float
    end: float | None = None
    bias: float = 0.0
    drift: float = 0.0
    noise_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.sensor not in SENSORS:
            raise ValueError(f"SensorFault.sensor must be one of {SENSORS}, got {self.sensor!r}")
        set_interval(self, "SensorFault", self.start, self.end)
        unit = "m" if self.sensor == "position" else "bar"
        object.__setattr__(self, "bias", finite("SensorFault", "bias", self.bias, unit))
        object.__setattr__(self, "drift", finite("SensorFault", "drift", self.drift, unit + "/s"))
        ns = non_negative("SensorFault", "noise_scale", self.noise_scale)
        object.__setattr__(self, "noise_scale", ns)

    @property
    def label(self) -> str:
        return f"{self.sensor}_sensor"

    def effects(self) -> tuple[Effect, ...]:
        y = "y1" if self.sensor == "position" else "y2"
        return (Effect(y, "add", self.bias, rate=self.drift), Effect(y, "noise", self.noise_scale))

    @classmethod
    def kinds(cls) -> tuple[FaultKind, ...]:
        return (
            FaultKind(
                "position_sensor", "add", (1e-3, 3e-3), True, _sensor_bias("position"), ("y1",)
            ),
            FaultKind(
                "pressure_sensor", "add", (0.5, 1.5), True, _sensor_bias("pressure"), ("y2",)
            ),
        )


def _sensor_bias(sensor: str) -> Callable[[float, float], Fault]:
    # a partial of a module-level function, not a lambda: envs holding a sampler must pickle
    return functools.partial(_sensor_bias_fault, sensor)


def _sensor_bias_fault(sensor: str, start: float, magnitude: float) -> Fault:
    return SensorFault(sensor, start, bias=magnitude)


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

    target = INPUTS
    mode = "scale"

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
        set_interval(self, "ActuatorFault", self.start, self.end)
        unit = "m" if self.actuator == "valve" else "bar"
        object.__setattr__(self, "bias", finite("ActuatorFault", "bias", self.bias, unit))
        object.__setattr__(self, "gain", non_negative("ActuatorFault", "gain", self.gain))

    @property
    def label(self) -> str:
        return f"{self.actuator}_actuator"

    def effects(self) -> tuple[Effect, ...]:
        return (
            Effect(self.actuator, "scale", self.gain),
            Effect(self.actuator, "add", self.bias),
        )

    @classmethod
    def kinds(cls) -> tuple[FaultKind, ...]:
        return (
            FaultKind(
                "valve_actuator",
                "scale",
                (0.7, 0.9),
                False,
                functools.partial(_actuator_fault, "valve", "gain"),
                ("valve",),
            ),
            FaultKind(
                "supply_actuator",
                "add",
                (-7.0, -2.0),
                False,
                functools.partial(_actuator_fault, "supply", "bias"),
                ("supply",),
            ),
        )


def _actuator_fault(actuator: str, field: str, start: float, magnitude: float) -> Fault:
    return ActuatorFault(actuator, start, **{field: magnitude})


#: The built-in kinds in report order; ``FAULT_KINDS`` and ``structural.FAULTS`` are their
#: names. The leakage, valve and supply ranges move the operating point's load pressure by
#: about the same 1.5-5.5 bar, so that the size of the static shift alone cannot tell them
#: apart (as passively it cannot in practice).
BUILTIN_FAULTS: tuple[FaultKind, ...] = tuple(
    k for cls in (LeakageFault, FrictionFault, SensorFault, ActuatorFault) for k in cls.kinds()
)
