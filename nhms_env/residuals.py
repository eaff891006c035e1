"""Residual generators of the paper, Sec. III, from measurements and inputs.

Which faults each residual responds to (structural analysis, docs/structural.md):

* :func:`leakage_residual` (Eq. 21/28, flow balance at rest): leakage, valve and supply
  actuator faults, the pressure sensor; the position sensor only through the rest
  assumption (it does not use y1). Zero-mean under H0 only when the plant's base leakage equals
  the ``params.cL`` used here; otherwise it carries a DC level, which the paper's GLRT treats as
  unknown (docs/MODEL.md#base-leakage).
* :func:`friction_residual` (Eq. 20, force balance at constant velocity): friction, the
  position and pressure sensors; not leakage nor actuators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ._sim_inputs import VALVE_LIMIT
from ._validate import real_array, real_number
from .params import NHMSParameters

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["Residual", "friction_residual", "leakage_residual"]


# Marks a Residual constructed without a time axis (it gets the sample index).
_NO_TIME = np.empty(0)


@dataclass(frozen=True)
class Residual:
    """A residual signal with its validity diagnostics and its time axis.

    Attributes
    ----------
    values : numpy.ndarray
        The residual, in ``unit``; defined (finite) for every sample.
    valid : numpy.ndarray of bool
        Samples where the residual's assumptions hold; use ``values[valid]`` for detection.
    validity_ratio : numpy.ndarray
        Per-sample diagnostic: for the leakage residual ``sigma / (p - y2)`` (docs/MODEL.md;
        the Euler approximation of Eq. 29 needs it << 1, ``inf`` where ``y2 >= p``); for the
        friction residual ``v_min / |v|`` (the constant-velocity assumption needs it < 1).
    unit : str
    name : str
    invalid_reason : numpy.ndarray of str
        "" for valid samples, else why the sample is flagged.
    t : numpy.ndarray
        Time of each sample, in ``t_unit``. The generators take ``t=`` (times, s) or ``dt=``
        (sample interval, s); without either (or when constructed without ``t``) it is the
        sample index 0, 1, ... and ``t_unit`` is ``"sample"``.
    t_unit : str
        ``"s"`` or ``"sample"``.
    """

    values: np.ndarray
    valid: np.ndarray
    validity_ratio: np.ndarray
    unit: str
    name: str
    invalid_reason: np.ndarray
    t: np.ndarray = field(default_factory=lambda: _NO_TIME)
    t_unit: str = "s"

    def __post_init__(self) -> None:
        if self.t is _NO_TIME:
            object.__setattr__(self, "t", np.arange(self.values.size, dtype=np.float64))
            object.__setattr__(self, "t_unit", "sample")

    @property
    def valid_fraction(self) -> float:
        return float(self.valid.mean()) if self.valid.size else 0.0

    def to_frame(self) -> pd.DataFrame:
        """Per-sample table indexed by the time axis (``t`` in s, or ``sample``)."""
        import pandas as pd

        index = pd.Index(self.t, name="t" if self.t_unit == "s" else "sample")
        return pd.DataFrame(
            {
                "value": self.values,
                "valid": self.valid,
                "validity_ratio": self.validity_ratio,
                "invalid_reason": self.invalid_reason,
            },
            index=index,
        )

    def summary(self) -> str:
        """One line: name, length, valid fraction, and mean and sd of the valid values."""
        v = self.values[self.valid]
        stats = (
            f"mean {v.mean():.6g}, sd {v.std():.6g} {self.unit}" if v.size else "no valid sample"
        )
        span = f"{self.t[-1] - self.t[0]:g} {self.t_unit}" if self.t.size else "empty"
        return (
            f"{self.name}: {self.values.size} samples over {span}, "
            f"{100 * self.valid_fraction:.1f}% valid; valid samples: {stats}"
        )

    def plot(self, t: np.ndarray | None = None, *, ax: Axes | None = None) -> Figure:
        """The residual against its time axis (or ``t``), invalid samples marked; draws on
        ``ax`` if given and returns the Figure."""
        x = self.t if t is None else np.asarray(t)
        unit = self.t_unit if t is None else "s"
        if ax is None:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(8, 3.5), layout="constrained")
            ax = fig.subplots()
        ax.plot(x, self.values, lw=0.5)
        bad = ~self.valid
        if bad.any():
            ax.plot(x[bad], self.values[bad], "r.", ms=2, label="invalid")
            ax.legend(loc="best")
        ax.set_xlabel("time [s]" if unit == "s" else "sample")
        ax.set_ylabel(f"{self.name} [{self.unit}]")
        return ax.get_figure()  # type: ignore[return-value]


def _time_axis(n: int, t: object, dt: object) -> tuple[np.ndarray | None, str]:
    """The residual's time axis from ``t`` (s) or ``dt`` (s); (None, "sample") without."""
    if t is not None:
        if dt is not None:
            raise ValueError("give t (sample times) or dt (sample interval), not both")
        tt = real_array("t", t, "s")
        if tt.shape != (n,) or not np.isfinite(tt).all() or np.any(np.diff(tt) <= 0):
            raise ValueError(f"t must be {n} finite, increasing times in s, got shape {tt.shape}")
        return tt, "s"
    if dt is not None:
        h = real_number("dt", dt, "s")
        if h <= 0:
            raise ValueError(f"dt must be a positive finite number of seconds, got {h}")
        if not math.isfinite(h * max(n - 1, 0)):
            raise ValueError(
                f"dt must give the {n}-sample time axis (n - 1) dt a finite end, got dt = {h} s "
                "(beyond the float range)"
            )
        return np.arange(n) * h, "s"
    return None, "sample"


def _as_array(name: str, value: object, n: int | None = None) -> np.ndarray:
    arr = real_array(name, value)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be 1-D (one value per sample), got shape {arr.shape}")
    if n is not None:
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        elif arr.size != n:
            raise ValueError(f"{name} must have {n} samples like y2, got {arr.size}")
    bad = ~np.isfinite(arr)
    if bad.any():
        k = int(np.argmax(np.atleast_1d(bad)))
        raise ValueError(f"{name} must be finite; sample {k} is {np.atleast_1d(arr)[k]}")
    return np.atleast_1d(arr)


def _residual(
    values: np.ndarray,
    ratio: np.ndarray,
    reason: np.ndarray,
    unit: str,
    name: str,
    taxis: np.ndarray | None,
    t_unit: str,
) -> Residual:
    """A :class:`Residual`, valid where ``reason`` (why a sample is invalid) is empty."""
    return Residual(
        values=np.asarray(values, dtype=np.float64),
        valid=np.asarray(reason == ""),
        validity_ratio=np.asarray(ratio),
        unit=unit,
        name=name,
        invalid_reason=reason.astype(str),
        t=_NO_TIME if taxis is None else taxis,
        t_unit=t_unit,
    )


def leakage_residual(
    y2: np.ndarray,
    u1: np.ndarray | float,
    u2: np.ndarray | float,
    params: NHMSParameters | None = None,
    *,
    linearized: bool = False,
    noise_std: float = 0.0963,
    operating_pressure: float | None = None,
    max_ratio: float = 0.3,
    t: np.ndarray | None = None,
    dt: float | None = None,
) -> Residual:
    """Leakage residual, Eq. (28) (or its linearisation Eq. 29), cm^3/s.

    ``r = Kq u1 sign(dp) sqrt(|dp|) - cL y2`` with ``dp = u2 - sign(u1) y2`` and
    ``Kq = 1e5 sqrt(10) Cd w / sqrt(rho)`` (Eq. 28 generalised to both valve directions).

    Parameters
    ----------
    y2 : array_like
        Measured load pressure, bar.
    u1 : array_like or float
        Valve opening, m.
    u2 : array_like or float
        Supply pressure, bar.
    params : NHMSParameters, optional
        Nominal model of the residual (its ``cL`` is the assumed nominal leakage).
    linearized : bool
        Eq. (29): first-order expansion of Eq. (28) in the pressure noise around
        ``operating_pressure`` (default: the median of ``y2``); the residual is then exactly
        linear in the measurement noise, as the paper's Gaussian analysis assumes.
    noise_std : float
        Pressure noise standard deviation used for the validity ratio, bar.
    operating_pressure : float, optional
        Linearisation point, bar.
    max_ratio : float
        Samples with ``noise_std / (u2 - |y2|) > max_ratio`` are flagged invalid (the Euler
        approximation behind the Gaussian residual model fails there); ``y2 >= p`` always is.
    t, dt : array_like or float, optional
        The time axis of the result: sample times, s, or the sample interval, s (one of
        them). Without either, ``Residual.t`` is the sample index (``t_unit == "sample"``).

    Returns
    -------
    Residual
        Values in cm^3/s; ``values`` stays finite where ``y2 >= p`` (reversed-flow formula),
        and those samples are flagged, never NaN.
    """
    prm = NHMSParameters() if params is None else params
    if not isinstance(prm, NHMSParameters):
        raise ValueError(f"params must be an NHMSParameters instance or None, got {params!r}")
    y = _as_array("y2", y2)
    n = y.size
    if n == 0:
        raise ValueError("y2 must hold at least one sample")
    x = _as_array("u1", u1, n)
    p = _as_array("u2", u2, n)
    taxis, t_unit = _time_axis(n, t, dt)
    if np.any(np.abs(x) > VALVE_LIMIT):
        k = int(np.argmax(np.abs(x) > VALVE_LIMIT))
        raise ValueError(
            f"u1 (valve opening) must lie in [-{VALVE_LIMIT:g}, {VALVE_LIMIT:g}] m (x_v is in "
            f"metres, not millimetres); sample {k} is {x[k]:g}"
        )
    if np.any(p < 0.0):
        k = int(np.argmax(p < 0.0))
        raise ValueError(f"u2 (supply pressure) must be >= 0 bar; sample {k} is {p[k]:g}")
    if not real_number("noise_std", noise_std, "bar") >= 0:
        raise ValueError(f"noise_std must be finite and >= 0 bar, got {noise_std}")
    if not real_number("max_ratio", max_ratio) > 0:
        raise ValueError(f"max_ratio must be a positive finite number, got {max_ratio}")
    kq = prm.flow_gain
    sgn = np.sign(x)
    dp = p - sgn * y
    if linearized:
        pbar = (
            float(np.median(y))
            if operating_pressure is None
            else real_number("operating_pressure", operating_pressure, "bar")
        )
        dpb = p - sgn * pbar
        root = np.sign(dpb) * np.sqrt(np.abs(dpb))
        with np.errstate(divide="ignore"):
            slope = np.where(np.abs(dpb) > 0, kq * np.abs(x) / (2.0 * np.sqrt(np.abs(dpb))), 0.0)
        values = kq * x * root - prm.cL * pbar - (slope + prm.cL) * (y - pbar)
    else:
        values = kq * x * np.sign(dp) * np.sqrt(np.abs(dp)) - prm.cL * y
    with np.errstate(divide="ignore"):
        ratio = np.where(dp > 0, noise_std / np.where(dp > 0, dp, 1.0), np.inf)
    reason = np.full(n, "", dtype=object)
    reason[ratio > max_ratio] = "noise_std/(p - y2) above max_ratio"
    reason[dp <= 0] = "y2 >= p (no forward orifice flow)"
    reason[x == 0] = "valve closed (residual carries no leakage information)"
    return _residual(values, ratio, reason, "cm^3/s", "leakage residual", taxis, t_unit)


def estimate_velocity(
    y1: np.ndarray, dt: float, *, window: float = 0.05, polyorder: int = 2
) -> np.ndarray:
    """Velocity from a noisy position by a Savitzky-Golay derivative filter, m/s.

    Parameters
    ----------
    y1 : array_like
        Measured position, m.
    dt : float
        Sample interval, s.
    window : float
        Filter window length, s (rounded to an odd number of samples >= polyorder + 2).
    polyorder : int
        Local polynomial order.
    """
    from scipy.signal import savgol_filter

    y = _as_array("y1", y1)
    if not (real_number("dt", dt, "s") > 0):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
    ratio = real_number("window", window, "s") / dt
    if not ratio > 0.0:
        raise ValueError(f"window must be a positive number of seconds, got {window}")
    if not ratio <= y.size:  # checked before round(), which overflows at window / dt = inf
        raise ValueError(
            f"y1 needs at least window / dt = {ratio:.4g} samples for a window = {window} s "
            f"velocity filter, got {y.size}"
        )
    m = max(round(ratio) | 1, polyorder + 2 + (polyorder % 2 == 0))
    if m % 2 == 0:
        m += 1
    if y.size < m:
        raise ValueError(f"y1 needs at least {m} samples for a window = {window} s velocity filter")
    return np.asarray(savgol_filter(y, m, polyorder, deriv=1, delta=dt, mode="interp"))


def friction_residual(
    y1: np.ndarray,
    y2: np.ndarray,
    *,
    dt: float = 1e-3,
    velocity: np.ndarray | None = None,
    params: NHMSParameters | None = None,
    v_min: float = 5e-3,
    window: float = 0.05,
    t: np.ndarray | None = None,
) -> Residual:
    """Friction residual, Eq. (20) with the corrected steady LuGre force, N.

    The steady force includes the σ0 that Eq. (18) drops (docs/MODEL.md#eq18-sigma0).

    ``r = A y2 / 10 - k y1 - d v - (Fc + (Fs - Fc) exp(-|v|/vs)) sign(v) - sigma2 v``.

    Parameters
    ----------
    y1 : array_like
        Measured position, m.
    y2 : array_like
        Measured load pressure, bar.
    dt : float
        Sample interval, s.
    velocity : array_like, optional
        Measured velocity, m/s (the test rig has a tachometer). Default: the Savitzky-Golay
        derivative of ``y1`` (:func:`estimate_velocity`, ``window`` seconds).
    params : NHMSParameters, optional
        Nominal model.
    v_min : float
        Samples with ``|v| < v_min`` m/s are flagged invalid: at rest the friction force is
        anywhere in [-Fs, Fs] (stiction), so Eq. (20) only holds in constant-velocity phases.
    window : float
        Velocity filter window, s.
    t : array_like, optional
        Sample times of the result's time axis, s; default ``k * dt``.
    """
    prm = NHMSParameters() if params is None else params
    if not isinstance(prm, NHMSParameters):
        raise ValueError(f"params must be an NHMSParameters instance or None, got {params!r}")
    a = _as_array("y1", y1)
    b = _as_array("y2", y2, a.size)
    taxis, t_unit = _time_axis(a.size, t, None) if t is not None else _time_axis(a.size, None, dt)
    if not (real_number("v_min", v_min, "m/s") > 0):
        raise ValueError(f"v_min must be a positive finite velocity in m/s, got {v_min}")
    v = (
        estimate_velocity(a, dt, window=window)
        if velocity is None
        else _as_array("velocity", velocity, a.size)
    )
    f_ss = (prm.Fc + (prm.Fs - prm.Fc) * np.exp(-np.abs(v) / prm.vs)) * np.sign(v) + prm.sigma2 * v
    values = prm.A * b / 10.0 - prm.k * a - prm.d * v - f_ss
    with np.errstate(divide="ignore"):
        ratio = v_min / np.abs(v)
    reason = np.where(np.abs(v) < v_min, "|v| < v_min (stiction: friction undetermined)", "")
    return _residual(values, ratio, reason, "N", "friction residual", taxis, t_unit)
