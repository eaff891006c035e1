"""Average run lengths of the tabular CUSUM by the Markov-chain method of Brook & Evans (1972)."""

from __future__ import annotations

import numpy as np
from scipy import linalg, stats

from ._checks import finite, integer, positive

__all__ = ["cusum_arl"]


def _one_sided_arl(k: float, h: float, drift: float, m: int) -> float:
    # States: 0 is S in [0, w/2) (the reflecting barrier at 0), state i >= 1 is
    # S in [(i - 1/2) w, (i + 1/2) w) with mid-point i w; above h absorbs.
    # w is chosen so that the last state's upper edge is exactly h.
    w = 2.0 * h / (2 * m - 1)
    centres = np.arange(m) * w
    upper = (np.arange(m) + 0.5) * w
    # increment z - k with z ~ N(drift, 1): from centre c_i the new S is c_i + z - k
    loc = centres[:, None] - k + drift
    cdf = stats.norm.cdf(upper[None, :] - loc)
    r = np.empty((m, m))
    r[:, 0] = cdf[:, 0]
    r[:, 1:] = np.diff(cdf, axis=1)
    arl = linalg.solve(np.eye(m) - r, np.ones(m))
    return float(arl[0])


def cusum_arl(
    k: float = 0.5,
    h: float = 4.0,
    shift: float = 0.0,
    *,
    two_sided: bool = True,
    n_states: int = 400,
) -> float:
    """Average run length of Page's tabular CUSUM (zero start), Brook-Evans Markov chain.

    Parameters
    ----------
    k, h : float
        Reference value and decision interval in sigma units (as :class:`CUSUM`).
    shift : float
        Mean shift in sigma units (0 gives ARL0).
    two_sided : bool
        Two-sided scheme: combined from the two one-sided ARLs as
        ``1/ARL = 1/ARL+ + 1/ARL-`` (Siegmund 1985; the standard approximation
        used for the published two-sided tables, e.g. Montgomery's
        "Introduction to Statistical Quality Control", Table 9.3).
    n_states : int
        Number of transient states of the chain (discretisation of [0, h)).

    Returns
    -------
    float
        Expected number of samples up to and including the alarm.
    """
    kk = positive(k, "k", allow_zero=True)
    hh = positive(h, "h")
    d = finite(shift, "shift")
    m = integer(n_states, "n_states", minimum=10)
    up = _one_sided_arl(kk, hh, d, m)
    if not two_sided:
        return up
    down = _one_sided_arl(kk, hh, -d, m)
    return 1.0 / (1.0 / up + 1.0 / down)
