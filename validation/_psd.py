"""Welch estimate of a residual's power spectral density and its spectral flatness."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import scipy.signal
from numpy.typing import NDArray

from ._scale import Standardised

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Welch segment length (samples): scipy's default, so that a 1 kHz record of a few seconds
#: still averages tens of segments and the PSD estimate is smooth enough to judge flatness.
WELCH_NPERSEG = 256

__all__ = ["WELCH_NPERSEG", "WelchPSD", "welch_psd"]


@dataclass(frozen=True, eq=False)
class WelchPSD:
    """Welch estimate of the one-sided power spectral density of a residual.

    Attributes
    ----------
    frequencies : ndarray
        Frequencies in Hz, 0 .. fs/2.
    power : ndarray
        One-sided PSD in (units of x)^2/Hz. Entries beyond the float64 range (samples larger
        than about 1e154 in magnitude) are inf; :attr:`relative_power` is always finite.
    flatness : float
        Spectral flatness (Wiener entropy): geometric over arithmetic mean of ``power``,
        leaving out the 0 Hz and Nyquist bins. 1 for a perfectly flat spectrum, near 0 for a
        peaked one. Descriptive: the Welch estimate's own scatter keeps it a little below 1
        for white noise, and it does not enter the verdict.
    nperseg : int
        Segment length in samples (Hann window, 50 % overlap).
    dc_level : float
        Mean of the record, in units of x, subtracted once from the whole record before the
        PSD (see Notes of :func:`validation.whiteness`).
    variance : float
        Variance of the record (1/N), in (units of x)^2 (inf beyond the float64 range).
    fs : float
        Sampling frequency in Hz.
    relative_power : ndarray
        The PSD divided by the white-noise level ``2 * variance / fs`` (dimensionless; 1
        everywhere for an ideal white spectrum).
    """

    frequencies: NDArray[np.float64]
    power: NDArray[np.float64]
    flatness: float
    nperseg: int
    dc_level: float
    variance: float
    fs: float
    relative_power: NDArray[np.float64]

    @property
    def white_level(self) -> float:
        """One-sided PSD ``2 * variance / fs`` of white noise with the record's variance."""
        return 2.0 * self.variance / self.fs

    def to_frame(self) -> pd.DataFrame:
        """Return the PSD as a DataFrame indexed by frequency in Hz.

        Columns ``power`` ((units of x)^2/Hz) and ``relative_power`` (dimensionless).
        """
        return pd.DataFrame(
            {"power": self.power, "relative_power": self.relative_power},
            index=pd.Index(self.frequencies, name="frequency_hz"),
        )

    def summary(self) -> str:
        """Return a one-line description of the PSD."""
        return (
            f"Welch PSD ({self.nperseg}-sample Hann segments, fs = {self.fs:g} Hz): "
            f"flatness {self.flatness:.3f}, white level {self.white_level:.4g} units^2/Hz, "
            f"DC level {self.dc_level:.4g}"
        )

    def plot(self, *, ax: Axes | None = None) -> Figure:
        """Plot the PSD with the white-noise level.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on; a new figure is made when None.

        Returns
        -------
        matplotlib.figure.Figure
            The figure holding the axes.
        """
        from ._plot import draw_psd, single_axes

        fig, target = single_axes(ax, 6.0, 4.0)
        draw_psd(target, self)
        return fig


def welch_psd(std: Standardised, fs: float) -> WelchPSD:
    """Welch PSD of a standardised series, scaled back to the series' units."""
    z = std.z
    nperseg = min(WELCH_NPERSEG, z.size)
    # detrend=False on the globally demeaned record: scipy's default per-segment "constant"
    # detrending would also remove every segment's own mean, i.e. hide slow wander below
    # fs/nperseg; the DC level itself is reported separately (dc_level, and the mean's CI).
    # Welch at fs = 1 (frequency in cycles per sample), then scaled to Hz: scipy's density
    # scaling 1 / (fs sum(w^2)) overflows to 0 near fs = 1e308, and the relative power (the
    # PSD over the white level 2 / fs of z) does not depend on fs at all.
    cycles, power_1 = scipy.signal.welch(
        z, fs=1.0, window="hann", nperseg=nperseg, detrend=False, scaling="density"
    )
    freqs = cycles * fs
    interior = power_1[1:-1] if nperseg % 2 == 0 else power_1[1:]
    with np.errstate(divide="ignore"):
        log_mean = float(np.mean(np.log(interior)))
    arith = float(np.mean(interior))
    flatness = float(np.exp(log_mean) / arith) if arith > 0.0 else 0.0
    with np.errstate(over="ignore", under="ignore"):
        power = np.ldexp(power_1 / fs * std.sd_u**2, 2 * std.exponent)
    return WelchPSD(
        frequencies=freqs,
        power=power,
        flatness=flatness,
        nperseg=nperseg,
        dc_level=std.mean,
        variance=std.to_units(std.sd_u**2, 2),
        fs=fs,
        # z's white level at fs = 1 is 2 (its PSD in units^2/Hz over 2 / fs at any fs)
        relative_power=power_1 / 2.0,
    )
