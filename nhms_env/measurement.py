"""The sensors of the NHMS: white measurement noise and sensor faults on the true states."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._validate import real_number
from .faults import MEASUREMENTS, Effect, Fault

__all__ = ["MAX_POSITION_STD", "MAX_PRESSURE_STD", "SensorNoise"]

#: Largest accepted position noise sd, m: beyond any cylinder's stroke.
MAX_POSITION_STD = 10.0
#: Largest accepted pressure noise sd, bar: ten times the largest accepted supply pressure.
#: Bounded so that noise times a standard normal can never overflow to inf.
MAX_PRESSURE_STD = 1e4


@dataclass(frozen=True)
class SensorNoise:
    """White Gaussian measurement noise.

    Parameters
    ----------
    position_std : float
        Standard deviation of the position noise w1n, m, in [0, 10]. Default 1e-5 m
        (10 micrometres), a typical LVDT noise floor; the paper does not report it.
    pressure_std : float
        Standard deviation of the load-pressure noise w2n, bar, in [0, 1e4]. Default
        0.0963 bar (Sec. V).

    Raises
    ------
    ValueError
        For a value that is not a real number (numpy integers and floats are accepted), not
        finite, negative or above its bound; the message names the field.
    """

    position_std: float = 1e-5
    pressure_std: float = 0.0963

    def __post_init__(self) -> None:
        for name, unit, hi in (
            ("position_std", "m", MAX_POSITION_STD),
            ("pressure_std", "bar", MAX_PRESSURE_STD),
        ):
            v = real_number(f"SensorNoise.{name}", getattr(self, name), unit)
            if not 0.0 <= v <= hi:
                raise ValueError(f"SensorNoise.{name} must be in [0, {hi:g}] {unit}, got {v}")
            object.__setattr__(self, name, v)


def measure(
    t: np.ndarray,
    faults: Sequence[Fault],
    y: np.ndarray,
    pL: np.ndarray,
    stds: tuple[float, float] | None,
    rng: np.random.Generator,
    y1: np.ndarray,
    y2: np.ndarray,
) -> None:
    """Write the measurements of one run into ``y1`` [m], ``y2`` [bar] (in place, so a batch
    fills its rows).

    ``stds`` are the (position [m], pressure [bar]) noise sds, None for noise-free sensors.
    White noise is drawn position first, then pressure, scaled by the active faults' noise
    effects, added to the states ``y``, ``pL`` (times any sensor gain) with the faults'
    additions (a sensor fault's bias and drift) on ``y1`` and ``y2``.

    Raises
    ------
    ValueError
        If a fault's addition (a sensor bias or drift) makes a measurement overflow (not finite).
    """
    for out, std in (
        (y1, None if stds is None else stds[0]),
        (y2, None if stds is None else stds[1]),
    ):
        if std is None:
            out[:] = 0.0
        else:
            rng.standard_normal(out=out)
            out *= std
    sensor = [
        (f, e, f.active(t), y1 if e.target == "y1" else y2)
        for f in faults
        for e in f.effects()
        if e.target in MEASUREMENTS
    ]
    for f, e, on, row in sensor:
        if e.mode == "noise":
            row *= np.where(on, _profile(e, f.start, t), 1.0)
    for y_true, row, target in ((y, y1, "y1"), (pL, y2, "y2")):
        gains = [(f, e, on) for f, e, on, _ in sensor if e.mode == "scale" and e.target == target]
        if gains:  # a sensor gain fault: the sensor reads gain * state
            g = np.ones_like(t)
            for f, e, on in gains:
                g *= np.where(on, _profile(e, f.start, t), 1.0)
            row += g * y_true
        else:
            row += y_true
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
        for f, e, on, row in sensor:
            if e.mode == "add":
                row += np.where(on, _profile(e, f.start, t), 0.0)
    if sensor:
        # the noise and the states are bounded; only a fault's additions can overflow
        for f, e, _, row in sensor:
            if not np.isfinite(row).all():
                raise ValueError(
                    f"the {f.label} fault ({e.mode} {e.magnitude:g} to {e.target}, rate "
                    f"{e.rate:g}/s) makes the measurement overflow; use values of physical size"
                )


def _profile(e: Effect, start: float, t: np.ndarray) -> np.ndarray:
    """An effect's added value (add) or factor (scale, noise) at the times ``t`` [s]."""
    if e.ramp > 0.0:
        frac = np.clip((t - start) / e.ramp, 0.0, 1.0)
        size = e.magnitude * frac if e.mode == "add" else 1.0 + (e.magnitude - 1.0) * frac
    else:
        size = np.full_like(t, e.magnitude)
    if e.rate != 0.0 or e.mode == "add":
        return np.asarray(size + e.rate * (t - start))
    return np.asarray(size)
