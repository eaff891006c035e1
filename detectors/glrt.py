"""GLRT for a change of mean and variance in white Gaussian noise (paper Eqs. 36 and 40).

For a jump at index ``n0`` (segments ``x[:n0]`` and ``x[n0:]``) with unknown
levels and variances, twice the log generalised likelihood ratio is

.. math:: 2\\ln L_G = n_0 \\ln(\\hat\\sigma_0^2/\\hat\\sigma_1^2)
          + (N-n_0)\\ln(\\hat\\sigma_0^2/\\hat\\sigma_2^2)

with maximum-likelihood (divide-by-n) variances of the whole record and of
the two segments (Eq. 36). With an unknown jump time the test maximises it
over a candidate range (Eq. 40).

Variance floor: a segment variance is floored at ``var_floor`` times the
whole-record variance (default ``1e-12``), so an exactly constant segment
contributes ``n ln(1e12) ~ 27.6 n`` instead of an infinity; a constant record
gives 0. The floor is relative, so the statistic stays invariant under
``x -> a*x + b``.

Scale. The statistic depends only on ratios of variances, and the kernels multiply the
record by powers of two chosen from the data (exact in binary floating point), so any
finite record that is not constant gives the same answer at any scale, 1e-300 to 1e300:
bit for bit under a power-of-two ``a``, to rounding under any other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _glrt_kernels as _k
from . import _kernels  # noqa: F401  (_kernels salts numba's cache stamps before any kernel runs)
from ._checks import as_signal, integer, positive

__all__ = ["GLRTScanResult", "glrt_scan", "glrt_statistic"]

DEFAULT_VAR_FLOOR = 1e-12


def _candidate_range(n: int, n0_min: Any, n0_max: Any, name_n: str = "len(x)") -> tuple[int, int]:
    lo = integer(n0_min, "n0_min")
    hi = n - 2 if n0_max is None else integer(n0_max, "n0_max")
    if n < 4:
        raise ValueError(f"{name_n} must be at least 4 (two samples per segment), got {n}")
    if not 2 <= lo <= hi <= n - 2:
        raise ValueError(
            f"the candidate range must satisfy 2 <= n0_min <= n0_max <= {name_n} - 2 = {n - 2} "
            f"(at least two samples per segment), got n0_min={lo}, n0_max={hi}"
        )
    return lo, hi


@dataclass(frozen=True)
class GLRTScanResult:
    """Eq. (36) over a range of candidate jump indices.

    Attributes
    ----------
    candidates : ndarray of int
        Candidate jump indices n0 (first sample of the second segment).
    statistic : ndarray of float
        2 ln L_G for each candidate (dimensionless).
    n_samples : int
        Length N of the analysed record.
    """

    candidates: NDArray
    statistic: NDArray
    n_samples: int

    @property
    def best(self) -> int:
        """The maximising jump index (the MLE of n0 within the range)."""
        return int(self.candidates[int(np.argmax(self.statistic))])

    @property
    def max(self) -> float:
        """Eq. (40): the statistic maximised over the candidates."""
        return float(np.max(self.statistic))

    def summary(self) -> str:
        """Record length, candidate range, the maximum (Eq. 40) and where it is."""
        return (
            f"GLRTScanResult: N = {self.n_samples} samples, candidates n0 = "
            f"{int(self.candidates[0])} .. {int(self.candidates[-1])}; max 2 ln L_G = "
            f"{self.max:.6g} at n0 = {self.best}"
        )

    def to_frame(self) -> Any:
        """Table with columns ``n0`` and ``statistic``."""
        import pandas as pd

        return pd.DataFrame({"n0": self.candidates, "statistic": self.statistic})

    def plot(self, *, dt: float | None = None, t0: float = 0.0, ax: Any = None) -> Any:
        """Statistic against the candidate jump (cf. the paper's Fig. 7).

        Parameters
        ----------
        dt : float, optional
            Sampling interval [s]; with it the x axis is time ``t0 + n0*dt`` [s].
        t0 : float
            Time of sample 0 [s].
        ax : matplotlib Axes, optional

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ._plot import figure_and_axes

        fig, ax = figure_and_axes(ax, (7, 3.5))
        xs = self.candidates if dt is None else t0 + self.candidates * dt
        ax.plot(xs, self.statistic, lw=0.9)
        i = int(np.argmax(self.statistic))
        ax.plot(
            [xs[i]], [self.statistic[i]], "o", color="tab:red", label=f"max {self.statistic[i]:.2f}"
        )
        ax.set_xlabel("assumed jump time [s]" if dt is not None else "assumed jump index n0")
        ax.set_ylabel("2 ln L_G")
        ax.legend()
        return fig


def glrt_scan(
    x: ArrayLike,
    n0_min: int = 2,
    n0_max: int | None = None,
    *,
    var_floor: float = DEFAULT_VAR_FLOOR,
) -> GLRTScanResult:
    """Eq. (36) for every candidate jump index in ``[n0_min, n0_max]``, in O(N).

    Parameters
    ----------
    x : array_like, shape (N,)
        The record (any unit; the statistic is dimensionless).
    n0_min, n0_max : int
        Candidate range, inclusive; ``2 <= n0_min <= n0_max <= N - 2`` so that
        each segment has at least two samples. ``n0_max`` defaults to ``N - 2``.
    var_floor : float
        Relative variance floor (see the module docstring).

    Returns
    -------
    GLRTScanResult
        ``.candidates``, ``.statistic``, ``.best`` and ``.max`` (Eq. 40).

    Notes
    -----
    Forward and backward Youngs-Cramer recursions (no raw sums of x and x**2),
    so a DC level far above the noise does not cancel digits.
    """
    arr = as_signal(x, allow_2d=False)
    lo, hi = _candidate_range(arr.shape[0], n0_min, n0_max)
    vf = positive(var_floor, "var_floor")
    stat = _k.scan_kernel(arr, lo, hi, vf)
    return GLRTScanResult(np.arange(lo, hi + 1), stat, int(arr.shape[0]))


def glrt_statistic(x: ArrayLike, n0: int, *, var_floor: float = DEFAULT_VAR_FLOOR) -> float:
    """Eq. (36): 2 ln L_G for a known jump index ``n0`` (segments x[:n0], x[n0:]).

    Parameters
    ----------
    x : array_like, shape (N,)
    n0 : int
        Jump index, ``2 <= n0 <= N - 2``.
    var_floor : float
        Relative variance floor (see the module docstring).

    Returns
    -------
    float
        Under H0 (no change) and for long segments, approximately chi-square
        with 2 degrees of freedom; see :func:`detectors.threshold_for_pfa`.
    """
    arr = as_signal(x, allow_2d=False)
    n = arr.shape[0]
    if n < 4:
        raise ValueError(f"len(x) must be at least 4 (two samples per segment), got {n}")
    k = integer(n0, "n0")
    if not 2 <= k <= n - 2:
        raise ValueError(f"n0 must satisfy 2 <= n0 <= len(x) - 2 = {n - 2}, got {k}")
    return float(_k.scan_kernel(arr, k, k, positive(var_floor, "var_floor"))[0])
