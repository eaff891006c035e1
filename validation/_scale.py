"""Standardising a series before any test, so that no test can overflow or underflow.

Every test here is invariant under ``a * x + b``; computing them on the raw samples is not:
the autocorrelation squares the samples (``1e300 * x`` overflows to inf) and the periodogram
of ``1e-300 * x`` underflows to 0. The series is first scaled by an exact power of two that
brings its largest magnitude into [0.5, 1) -- no rounding, so a record scaled by a power of
two gives bit-identical results -- then centred and divided by its standard deviation.
Quantities with units (mean, standard deviation, PSD) are scaled back with the same power of
two and are exact to rounding wherever float64 can represent them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Standardised", "standardise"]


@dataclass(frozen=True, eq=False)
class Standardised:
    """A series as ``mean + sd * z`` with ``z`` of mean 0 and (1/N) variance 1.

    Attributes
    ----------
    z : ndarray
        The standardised samples (dimensionless).
    exponent : int
        The power of two of the scaling: ``x = 2**exponent * u`` with ``max|u|`` in [0.5, 1).
    mean_u, sd_u : float
        Mean and (1/N) standard deviation of ``u``.
    """

    z: NDArray[np.float64]
    exponent: int
    mean_u: float
    sd_u: float

    def to_units(self, value: float, power: int = 1) -> float:
        """Return ``value * 2**(power * exponent)``: a quantity of ``u`` in the input's units.

        ``power`` is 1 for a mean or a standard deviation, 2 for a variance or a PSD. A value
        beyond the float64 range becomes inf (a variance of 1e300-sized samples), never NaN.
        """
        with np.errstate(over="ignore", under="ignore"):
            return float(np.ldexp(value, power * self.exponent))

    @property
    def mean(self) -> float:
        """Mean of the series, in its units."""
        return self.to_units(self.mean_u)

    @property
    def sd(self) -> float:
        """Standard deviation (1/N) of the series, in its units."""
        return self.to_units(self.sd_u)

    def sd_ddof1(self) -> float:
        """Sample standard deviation (1/(N-1)), in the series' units."""
        n = self.z.size
        return self.to_units(self.sd_u * float(np.sqrt(n / (n - 1.0))))


def standardise(x: NDArray[np.float64]) -> Standardised:
    """Standardise a finite, non-constant 1-D series without overflow or underflow."""
    peak = float(np.max(np.abs(x)))
    _, exponent = np.frexp(peak)
    u = np.ldexp(x, -int(exponent))
    mean_u = float(u.mean())
    centred = u - mean_u
    sd_u = float(np.sqrt(np.mean(centred * centred)))
    if not sd_u > 0.0:
        # A series constant to rounding after centring (checked by the callers for exact
        # constants): nothing to test.
        raise ValueError(
            "the series is constant to rounding; whiteness and normality are undefined"
        )
    return Standardised(z=centred / sd_u, exponent=int(exponent), mean_u=mean_u, sd_u=sd_u)
