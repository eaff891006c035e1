"""Bartlett's cumulative-periodogram test of whiteness (absent from scipy and statsmodels)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd
import scipy.fft
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from ._input import MIN_SAMPLES, check_alpha, check_fs


@dataclass(frozen=True, eq=False)
class CumulativePeriodogramResult:
    """Bartlett's cumulative-periodogram Kolmogorov-Smirnov test.

    Attributes
    ----------
    statistic : float
        Kolmogorov-Smirnov distance between the normalised cumulative periodogram and the
        straight line of a flat spectrum (dimensionless, in [0, 1]).
    pvalue : float
        Its p-value (scipy's one-sample KS distribution with ``n_frequencies - 1`` points).
    n_frequencies : int
        Number m of Fourier frequencies used, ``k = 1 .. m`` with ``m = (N - 1) // 2``.
    alpha : float
        Significance level the critical value belongs to.
    frequencies : ndarray
        The Fourier frequencies ``k * fs / N`` in Hz, k = 1 .. m.
    cumulative : ndarray
        Normalised cumulative periodogram ``C_j = sum_{k<=j} I_k / sum_{k<=m} I_k``.
    """

    statistic: float
    pvalue: float
    n_frequencies: int
    alpha: float
    frequencies: NDArray[np.float64]
    cumulative: NDArray[np.float64]

    @cached_property
    def critical_value(self) -> float:
        """Critical value of the statistic at :attr:`alpha`.

        The half-width of the acceptance band around the straight line. Computed on first
        use: inverting the exact Kolmogorov-Smirnov distribution costs milliseconds.
        """
        return float(scipy.stats.kstwo.ppf(1.0 - self.alpha, self.n_frequencies - 1))

    def to_frame(self) -> pd.DataFrame:
        """Return the cumulative periodogram as a DataFrame indexed by frequency in Hz."""
        return pd.DataFrame(
            {"cumulative": self.cumulative},
            index=pd.Index(self.frequencies, name="frequency_hz"),
        )


def cumulative_periodogram_test(
    x: ArrayLike, fs: float = 1.0, *, alpha: float = 0.05
) -> CumulativePeriodogramResult:
    """Bartlett's cumulative-periodogram test of the hypothesis that ``x`` is white noise.

    The periodogram ``I_k = |X_k|^2`` is taken at the Fourier frequencies ``k = 1 .. m``,
    ``m = (N - 1) // 2`` (the 0 Hz and Nyquist bins are left out: their distribution
    differs). For Gaussian white noise the ``I_k`` are independent and identically
    exponential, so the partial sums ``C_1, ..., C_{m-1}`` of the normalised cumulative
    periodogram are distributed as the order statistics of ``m - 1`` independent uniforms
    on [0, 1] (Bartlett 1955; Durbin 1969). The test is then the one-sample
    Kolmogorov-Smirnov test of those values against the uniform distribution, and its size
    is exact for Gaussian white noise (asymptotic for other white noise).

    Parameters
    ----------
    x : array_like
        1-D series of finite samples, at least 20.
    fs : float
        Sampling frequency in Hz (only scales ``frequencies``).
    alpha : float
        Significance level of the reported critical value.

    Returns
    -------
    CumulativePeriodogramResult
    """
    alpha = check_alpha(alpha)
    fs = check_fs(fs)
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(
            f"x must be 1-D for the cumulative periodogram test, got shape {arr.shape}"
        )
    n = arr.size
    if n < MIN_SAMPLES:
        raise ValueError(
            f"x has {n} samples; the cumulative periodogram test needs at least {MIN_SAMPLES}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(
            "x contains NaN or inf; the cumulative periodogram test needs finite samples"
        )
    # Removing the mean does not change I_k for k >= 1 in exact arithmetic, but it keeps the
    # rounding error of a large DC level out of the other bins (shift invariance).
    spectrum = scipy.fft.rfft(arr - arr.mean())
    m = (n - 1) // 2
    periodogram = spectrum.real[1 : m + 1] ** 2 + spectrum.imag[1 : m + 1] ** 2
    total = float(periodogram.sum())
    if not total > 0.0:
        raise ValueError("x has no power outside 0 Hz; the cumulative periodogram is undefined")
    cumulative = np.cumsum(periodogram) / total
    points = cumulative[:-1]
    ks = scipy.stats.kstest(points, "uniform")
    frequencies = np.arange(1, m + 1, dtype=np.float64) * (fs / n)
    return CumulativePeriodogramResult(
        statistic=float(ks.statistic),
        pvalue=float(ks.pvalue),
        n_frequencies=m,
        alpha=alpha,
        frequencies=frequencies,
        cumulative=cumulative,
    )
