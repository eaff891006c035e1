"""Bartlett's cumulative-periodogram test of whiteness (absent from scipy and statsmodels)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import scipy.fft
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from ._arrays import as_columns, as_real_array
from ._input import check_alpha, check_fs
from ._scale import standardise

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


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

    def summary(self) -> str:
        """Return a one-line description of the test."""
        verdict = "rejects" if self.pvalue <= self.alpha else "does not reject"
        return (
            f"Cumulative periodogram (Bartlett, KS over {self.n_frequencies} Fourier "
            f"frequencies): D = {self.statistic:.5g}, p = {self.pvalue:.3g}; {verdict} "
            f"white noise at alpha = {self.alpha:g}"
        )

    def plot(self, *, ax: Axes | None = None) -> Figure:
        """Plot the cumulative periodogram with its Kolmogorov-Smirnov band.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on; a new figure is made when None.

        Returns
        -------
        matplotlib.figure.Figure
            The figure holding the axes.
        """
        from ._plot import draw_cumulative, single_axes

        fig, target = single_axes(ax, 6.0, 4.0)
        draw_cumulative(target, self)
        return fig


def _ks_uniform(c: NDArray[np.float64]) -> tuple[float, float]:
    """``scipy.stats.kstest(c, "uniform")`` (two-sided, exact) for sorted ``c`` in [0, 1].

    The same operations as scipy's ``ks_1samp`` (for sorted values in [0, 1] the uniform CDF
    is the identity), so the same floats, without its ~0.6 ms of axis and NaN handling; the
    p-value is scipy's exact Kolmogorov distribution, ``kstwo.sf``.
    """
    n = c.size
    d_plus = float(np.max(np.arange(1.0, n + 1) / n - c))
    d_minus = float(np.max(c - np.arange(0.0, n) / n))
    d = d_plus if d_plus > d_minus else d_minus
    return d, float(np.clip(scipy.stats.kstwo.sf(d, n), 0.0, 1.0))


def periodogram_test(
    z: NDArray[np.float64], fs: float, alpha: float
) -> CumulativePeriodogramResult:
    """The test on a standardised series (see :func:`cumulative_periodogram_test`)."""
    n = z.size
    spectrum = scipy.fft.rfft(z)
    m = (n - 1) // 2
    periodogram = spectrum.real[1 : m + 1] ** 2 + spectrum.imag[1 : m + 1] ** 2
    total = float(periodogram.sum())
    if not total > 0.0:
        # Only an alternating series (all its power at the Nyquist frequency) gets here.
        raise ValueError(
            "x has no power at the Fourier frequencies between 0 Hz and Nyquist; the "
            "cumulative periodogram is undefined"
        )
    cumulative = np.cumsum(periodogram) / total
    statistic, pvalue = _ks_uniform(cumulative[:-1])
    return CumulativePeriodogramResult(
        statistic=statistic,
        pvalue=pvalue,
        n_frequencies=m,
        alpha=alpha,
        frequencies=np.arange(1, m + 1, dtype=np.float64) * (fs / n),
        cumulative=cumulative,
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
    is exact for Gaussian white noise (asymptotic for other white noise). The series is
    standardised first, so any finite scale and offset give the same result.

    Parameters
    ----------
    x : array_like
        1-D series of finite real samples, at least 20, not constant.
    fs : float
        Sampling frequency in Hz (only scales ``frequencies``).
    alpha : float
        Significance level of the reported critical value.

    Returns
    -------
    CumulativePeriodogramResult

    Raises
    ------
    ValueError
        Text, booleans or complex numbers in ``x``, non-finite samples, fewer than 20
        samples, a constant series, or an invalid ``fs`` or ``alpha``.
    """
    alpha = check_alpha(alpha)
    fs = check_fs(fs)
    arr = as_real_array(x, "x")
    if arr.ndim != 1:
        raise ValueError(
            f"x must be 1-D for the cumulative periodogram test, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(
            "x contains NaN or inf; the cumulative periodogram test needs finite samples"
        )
    columns, _, _, _ = as_columns(arr)
    return periodogram_test(standardise(columns[0]).z, fs, alpha)
