"""The sensors of the NHMS: white measurement noise and sensor faults on the true states."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._validate import real_number
from .faults import Fault, SensorFault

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
    White noise is drawn position first, then pressure, scaled by the active sensor faults'
    noise scale, added to the states ``y``, ``pL`` with the faults' bias and drift.

    Raises
    ------
    ValueError
        If a sensor fault's bias or drift makes a measurement overflow (not finite).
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
        (f, f.active(t), y1 if f.sensor == "position" else y2)
        for f in faults
        if isinstance(f, SensorFault)
    ]
    for f, on, row in sensor:
        row *= np.where(on, f.noise_scale, 1.0)
    y1 += y
    y2 += pL
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
        for f, on, row in sensor:
            row += np.where(on, f.bias + f.drift * (t - f.start), 0.0)
    if sensor:
        # the noise and the states are bounded; only a fault's bias or drift can overflow
        for f, _, row in sensor:
            if not np.isfinite(row).all():
                raise ValueError(
                    f"the {f.label} fault (bias {f.bias:g}, drift {f.drift:g}) makes the "
                    "measurement overflow; use a bias and drift of physical size"
                )
