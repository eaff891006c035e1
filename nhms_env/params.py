"""Physical parameters of the NHMS (paper Table I), in the paper's hydraulic units."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

from ._validate import is_real, to_float

__all__ = ["EXPERIMENT_BASE_LEAKAGE", "PARAMETER_NAMES", "NHMSParameters"]

#: Nominal internal leakage of the test rig, cm^3/s/bar: 0.9 L/min at ~80 bar
#: (docs/MODEL.md#base-leakage).
EXPERIMENT_BASE_LEAKAGE = 0.19

_UNITS = {
    "M": "kg",
    "k": "N/m",
    "d": "N s/m",
    "A": "mm^2",
    "beta": "bar",
    "Vt": "cm^3",
    "rho": "kg/m^3",
    "w": "mm",
    "Cd": "-",
    "cL": "cm^3/s/bar",
    "sigma0": "N/m",
    "sigma1": "N s/m",
    "sigma2": "N s/m",
    "Fc": "N",
    "Fs": "N",
    "vs": "m/s",
}
# Fields that may be zero; every other field must be strictly positive.
_MAY_BE_ZERO = {"k", "d", "cL", "sigma1", "sigma2"}


@dataclass(frozen=True)
class NHMSParameters:
    """Parameters of the nonlinear hydraulic-mechanical system, paper Table I.

    Units are the paper's hydraulic units, chosen so that ``A * pL / 10`` is a force in N,
    ``A * ydot`` a flow in cm^3/s and ``4 * beta / Vt`` converts cm^3 to bar.

    Parameters
    ----------
    M : float
        Moving mass, kg.
    k : float
        Equivalent spring stiffness, N/m.
    d : float
        Viscous damping of the load, N s/m.
    A : float
        Effective piston area, mm^2.
    beta : float
        Bulk modulus of the oil, bar.
    Vt : float
        Effective cylinder volume, cm^3.
    rho : float
        Oil density, kg/m^3.
    w : float
        Orifice area gradient (opening width), mm.
    Cd : float
        Discharge coefficient, dimensionless.
    cL : float
        Internal leakage coefficient, cm^3/s/bar. Table I gives 0; a real plant has a base
        leakage (see :data:`EXPERIMENT_BASE_LEAKAGE` and :meth:`with_base_leakage`).
    sigma0, sigma1, sigma2 : float
        LuGre bristle stiffness (N/m), bristle damping (N s/m) and viscous friction (N s/m).
    Fc, Fs : float
        Coulomb and stiction friction forces, N (``Fs >= Fc``).
    vs : float
        Stribeck velocity, m/s.

    Raises
    ------
    ValueError
        If a value is not finite, negative, zero where it must be positive, or ``Fs < Fc``;
        the message names the field.
    """

    M: float = 41.0
    k: float = 11400.0
    d: float = 200.0
    A: float = 946.0
    beta: float = 12665.0
    Vt: float = 782.0
    rho: float = 900.0
    w: float = 7.0
    Cd: float = 0.65
    cL: float = 0.0
    sigma0: float = 5880.0
    sigma1: float = 108.0
    sigma2: float = 500.0
    Fc: float = 270.0
    Fs: float = 500.0
    vs: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not is_real(value):
                raise ValueError(
                    f"NHMSParameters.{f.name} must be a real number in {_UNITS[f.name]}, "
                    f"got {value!r}"
                )
            value = to_float(value)
            if not math.isfinite(value):
                raise ValueError(
                    f"NHMSParameters.{f.name} must be finite ({_UNITS[f.name]}), got {value}"
                )
            if f.name in _MAY_BE_ZERO:
                if value < 0.0:
                    raise ValueError(
                        f"NHMSParameters.{f.name} must be >= 0 {_UNITS[f.name]}, got {value}"
                    )
            elif value <= 0.0:
                raise ValueError(
                    f"NHMSParameters.{f.name} must be > 0 {_UNITS[f.name]}, got {value}"
                )
            object.__setattr__(self, f.name, value)
        if self.Fs < self.Fc:
            raise ValueError(
                f"NHMSParameters.Fs (stiction, {self.Fs} N) must be >= Fc "
                f"(Coulomb friction, {self.Fc} N)"
            )

    def replace(self, **changes: float) -> NHMSParameters:
        """Return a copy with some fields changed (validated like the constructor)."""
        unknown = set(changes) - set(PARAMETER_NAMES)
        if unknown:
            raise ValueError(
                f"unknown NHMSParameters field(s) {sorted(unknown)}; allowed: {PARAMETER_NAMES}"
            )
        return dataclasses.replace(self, **changes)

    @classmethod
    def with_base_leakage(
        cls, cL: float = EXPERIMENT_BASE_LEAKAGE, **changes: float
    ) -> NHMSParameters:
        """Table I with a real base leakage, cm^3/s/bar (default: the test rig's 0.19).

        With Table I's ``cL = 0`` and an open valve the load pressure settles at the supply
        pressure and the leakage residual is undefined (docs/MODEL.md#base-leakage); simulated
        scenarios use this preset for the plant.
        """
        return cls(cL=cL, **changes)

    def as_array(self) -> np.ndarray:
        """The parameters as a float64 vector in :data:`PARAMETER_NAMES` order."""
        return np.array([getattr(self, n) for n in PARAMETER_NAMES], dtype=np.float64)

    @property
    def flow_gain(self) -> float:
        """Orifice gain ``1e5 sqrt(10) Cd w / sqrt(rho)``, cm^3/s per m of x_v per sqrt(bar)."""
        return 1e5 * math.sqrt(10.0) * self.Cd * self.w / math.sqrt(self.rho)

    @property
    def pressure_gain(self) -> float:
        """``4 beta / Vt``: load-pressure rate per unit net flow, bar/cm^3."""
        return 4.0 * self.beta / self.Vt


PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(NHMSParameters))
