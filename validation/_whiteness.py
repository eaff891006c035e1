"""Whiteness of a residual: Ljung-Box, autocorrelation bands, Welch PSD, cumulative periodogram."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import scipy.special
from numpy.typing import ArrayLike, NDArray
from statsmodels.tsa.stattools import acf as sm_acf
from statsmodels.tsa.stattools import q_stat

from ._arrays import as_columns
from ._combine import simes_pvalue
from ._input import check_alpha, check_duration, check_fs, resolve_lags
from ._periodogram import CumulativePeriodogramResult, periodogram_test
from ._psd import WelchPSD, welch_psd
from ._scale import Standardised, standardise

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Most autocorrelation lags shown and counted against the white-noise bands.
ACF_MAX_LAGS = 100

__all__ = ["WelchPSD", "WhitenessResult", "whiteness"]


@dataclass(frozen=True, eq=False)
class WhitenessResult:
    """Result of :func:`whiteness` for one residual.

    Attributes
    ----------
    name : str
        Residual name.
    n : int
        Number of samples tested.
    fs : float
        Sampling frequency in Hz.
    alpha : float
        Significance level of the verdict and of the autocorrelation bands.
    ljung_box : pandas.DataFrame
        Ljung-Box statistics, columns ``lb_stat``, ``lb_pvalue``, indexed by lag (samples);
        identical to ``statsmodels.stats.diagnostic.acorr_ljungbox`` on the same lags.
    ljung_box_lag : int
        The lag whose Ljung-Box p-value enters the verdict: the largest lag of the table.
    acf : ndarray
        Sample autocorrelation at lags 0 .. m (``acf[0] == 1``), biased (1/N) estimator.
    confint : ndarray
        Shape (m + 1, 2): the white-noise band ``[-z/sqrt(N), +z/sqrt(N)]`` at every lag,
        with ``z`` the standard normal ``1 - alpha/2`` quantile. These are the bands for
        the hypothesis that *every* lag is zero, not Bartlett's bands for an MA(k-1)
        process, which widen with the lag.
    band : float
        The band half-width ``z/sqrt(N)``.
    acf_fraction_outside : float
        Fraction of lags 1 .. m whose autocorrelation lies outside the band; about
        ``alpha`` for white noise. Descriptive, not part of the verdict.
    psd : WelchPSD
        Welch PSD and spectral flatness.
    cumulative_periodogram : CumulativePeriodogramResult
        Bartlett's cumulative-periodogram Kolmogorov-Smirnov test.
    pvalue : float
        Simes' combination of the Ljung-Box p-value at ``ljung_box_lag`` and the
        cumulative-periodogram p-value.
    is_white : bool
        ``pvalue > alpha``.
    """

    name: str
    n: int
    fs: float
    alpha: float
    ljung_box: pd.DataFrame
    ljung_box_lag: int
    acf: NDArray[np.float64]
    confint: NDArray[np.float64]
    band: float
    acf_fraction_outside: float
    psd: WelchPSD
    cumulative_periodogram: CumulativePeriodogramResult
    pvalue: float
    is_white: bool

    @property
    def acf_lags(self) -> NDArray[np.int64]:
        """Lags 0 .. m of :attr:`acf`, in samples."""
        return np.arange(self.acf.size, dtype=np.int64)

    @property
    def ljung_box_pvalue(self) -> float:
        """Ljung-Box p-value at :attr:`ljung_box_lag`."""
        return float(self.ljung_box["lb_pvalue"].loc[self.ljung_box_lag])

    @property
    def spectral_flatness(self) -> float:
        """Spectral flatness of the Welch PSD (see :class:`WelchPSD`)."""
        return self.psd.flatness

    def to_frame(self) -> pd.DataFrame:
        """Return the tests behind the verdict and their combination.

        Returns
        -------
        pandas.DataFrame
            Indexed by test, columns ``statistic``, ``pvalue``, ``reject``.
        """
        cp = self.cumulative_periodogram
        rows = {
            f"Ljung-Box (lag {self.ljung_box_lag})": (
                float(self.ljung_box["lb_stat"].loc[self.ljung_box_lag]),
                self.ljung_box_pvalue,
            ),
            "Cumulative periodogram (KS)": (cp.statistic, cp.pvalue),
            "Simes combination": (np.nan, self.pvalue),
        }
        frame = pd.DataFrame.from_dict(rows, orient="index", columns=["statistic", "pvalue"])
        frame.index.name = "test"
        frame["reject"] = frame["pvalue"] <= self.alpha
        return frame

    def summary(self) -> str:
        """Return a plain-text summary: verdict, the two tests, ACF and PSD descriptions."""
        from ._text import whiteness_lines

        return "\n".join(whiteness_lines(self))

    def plot(self, *, ax: Figure | Sequence[Axes] | NDArray[np.object_] | None = None) -> Figure:
        """Plot the PSD, the normalised ACF with its bands and the cumulative periodogram.

        Parameters
        ----------
        ax : None, matplotlib.figure.Figure or sequence of 3 Axes
            Where to draw the three panels: None makes a new figure; a Figure (for example a
            subfigure) gets three new axes in a row; three existing Axes are drawn on in the
            order PSD, ACF, cumulative periodogram. One Axes cannot hold three panels and is
            a ValueError.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ._plot import whiteness_figure

        return whiteness_figure(self, ax)


def _whiteness_1d(
    col: NDArray[np.float64],
    fs: float,
    lags: int | Sequence[int] | None,
    alpha: float,
    name: str,
    std: Standardised | None = None,
) -> WhitenessResult:
    std = standardise(col) if std is None else std
    z = std.z
    n = z.size
    lb_lags = resolve_lags(lags, n, name)
    max_lag = int(lb_lags[-1])
    n_acf = max(max_lag, min(ACF_MAX_LAGS, n // 5))
    # FFT autocorrelation: O(N log N) whatever the number of lags. acorr_ljungbox would
    # recompute it by one dot product per lag, O(N * lags).
    r = np.asarray(sm_acf(z, nlags=n_acf, fft=True), dtype=np.float64)
    q, q_p = q_stat(r[1 : max_lag + 1], n)
    lb_p = np.asarray(q_p)[lb_lags - 1]
    ljung_box = pd.DataFrame(
        {"lb_stat": np.asarray(q)[lb_lags - 1], "lb_pvalue": lb_p},
        index=pd.Index(lb_lags, name="lag"),
    )
    # scipy.stats.norm.ppf is ndtri (its _ppf) behind ~0.1 ms of argument handling
    band = float(scipy.special.ndtri(1.0 - alpha / 2.0)) / np.sqrt(n)
    cp = periodogram_test(z, fs, alpha)
    combined = simes_pvalue([float(lb_p[-1]), cp.pvalue])
    return WhitenessResult(
        name=name,
        n=n,
        fs=fs,
        alpha=alpha,
        ljung_box=ljung_box,
        ljung_box_lag=max_lag,
        acf=r,
        confint=np.tile(np.array([-band, band]), (n_acf + 1, 1)),
        band=float(band),
        acf_fraction_outside=float(np.mean(np.abs(r[1:]) > band)),
        psd=welch_psd(std, fs),
        cumulative_periodogram=cp,
        pvalue=combined,
        is_white=bool(combined > alpha),
    )


def whiteness(
    x: ArrayLike,
    fs: float = 1.0,
    *,
    lags: int | Sequence[int] | None = None,
    alpha: float = 0.05,
    nan_policy: str = "raise",
) -> WhitenessResult | tuple[WhitenessResult, ...]:
    """Test whether a residual is white noise.

    Parameters
    ----------
    x : array_like
        1-D series of at least 20 samples, or 2-D (samples, residuals) to test each column.
    fs : float
        Sampling frequency in Hz; sets the PSD's frequency axis and its units, (units of x)^2/Hz.
    lags : int or sequence of int, optional
        Ljung-Box lags in samples. An int h tests lags 1 .. h; a sequence tests exactly those
        lags. The verdict uses the largest. Default ``min(round(ln N), 20, N // 5)``; every
        lag must be at most ``N // 5``.
    alpha : float
        Significance level, 0 < alpha < 1.
    nan_policy : {"raise", "omit"}
        What to do with NaN or inf samples: ValueError, or drop them.

    Returns
    -------
    WhitenessResult or tuple of WhitenessResult
        One result for 1-D input, one per column for 2-D input.

    Raises
    ------
    ValueError
        Non-finite samples (with ``nan_policy="raise"``), fewer than 20 samples, a constant
        series, lags beyond ``N // 5``, a 2-D array with more columns than rows (transposed),
        or an invalid ``fs``, ``alpha`` or ``nan_policy``.

    Notes
    -----
    Lag choice: ``h = min(round(ln N), 20, N // 5)`` (Tsay's ln N rule, with statsmodels'
    ``N // 5`` bound for short records): 7 lags at N = 1000, 14 at N = 1e6. The chi-square
    approximation of the Ljung-Box statistic is oversized when h is large for N (measured:
    h = 20 rejects 6.7 % of white noise at N = 100-200 for a nominal 5 %), and power against
    correlation at the first lags is diluted as h grows; with ln N the measured size stays
    within about one percentage point of alpha from N = 20 on (docs/validation.md). Larger
    lags can be requested; they cost little since the ACF is computed by FFT.

    Verdict: Simes' combination of two complementary tests -- Ljung-Box at the largest lag
    (correlation at short lags) and the cumulative periodogram (any departure from a flat
    spectrum, including slow wander the first lags miss). The residual is white when the
    combined p-value exceeds ``alpha``. The size is at most ``alpha`` for positively
    dependent tests and measured close to it (docs/validation.md).

    DC level: the mean is subtracted from the whole record once and Welch runs with
    ``detrend=False``. scipy's default per-segment detrending would silently discard the DC
    level and any wander slower than ``fs / nperseg``; instead the DC level is reported as
    ``psd.dc_level`` (and as the mean with its confidence interval by :func:`normality`),
    and is deliberately not part of the whiteness verdict: the paper's GLRT treats the
    pre-fault DC level as unknown.
    """
    alpha = check_alpha(alpha)
    fs = check_fs(fs)
    columns, _, names, is_2d = as_columns(x, nan_policy)
    for col in columns:
        check_duration(col.size, fs)
    results = tuple(
        _whiteness_1d(col, fs, lags, alpha, label)
        for col, label in zip(columns, names, strict=True)
    )
    return results if is_2d else results[0]
