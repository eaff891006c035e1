"""Batched discrete PID position loop (paper Sec. VI, Fig. 10: a PID holds the position)."""

from __future__ import annotations

from dataclasses import dataclass

from .._validate import is_real, positive_number, real_number

__all__ = ["PIDConfig"]


@dataclass(frozen=True)
class PIDConfig:
    """Gains of the position loop ``u1 = x_v0 + sat(kp e + ki int(e) + kd D) + perturbation``.

    ``e = y_ref - y1`` is the measured position error (m); the derivative acts on the measured
    position (no derivative kick) through a first-order filter of time constant ``tau_d``.

    Parameters
    ----------
    kp : float
        Proportional gain, m of valve opening per m of position error.
    ki : float
        Integral gain, m / (m s).
    kd : float
        Derivative gain, m s / m.
    limit : float
        Saturation of the PID correction, m (|correction| <= limit); the integrator stops
        integrating while saturated (conditional anti-windup).
    tau_d : float
        Derivative filter time constant, s.
    setpoint : float, optional
        Position reference y_ref, m. Default: the rest position of the nominal plant at the
        operating point.

    Notes
    -----
    The defaults give a stable loop for Table I with the base leakage at x_v0 = 1e-4 m,
    p = 80 bar (static loop gain ~0.2, integral crossover ~5 rad/s, below the 17 rad/s
    mass-spring mode).
    """

    kp: float = 1e-3
    ki: float = 2e-2
    kd: float = 0.0
    limit: float = 4e-5
    tau_d: float = 0.01
    setpoint: float | None = None

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "limit", "tau_d"):
            zero = name in ("kp", "ki", "kd")  # a gain may be off; the limit and filter may not
            v = positive_number(f"PIDConfig.{name}", getattr(self, name), zero=zero)
            object.__setattr__(self, name, v)
        if self.setpoint is not None:
            sp = self.setpoint
            if not is_real(sp):
                raise ValueError(f"PIDConfig.setpoint must be a real number or None, got {sp!r}")
            object.__setattr__(self, "setpoint", real_number("PIDConfig.setpoint", sp, "m"))
