"""Combining the p-values of several tests of one null hypothesis into one verdict."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray


def _checked(pvalues: Sequence[float]) -> NDArray[np.float64]:
    p = np.asarray(pvalues, dtype=np.float64)
    if p.ndim != 1 or p.size == 0:
        raise ValueError(f"pvalues must be a non-empty sequence of p-values, got {pvalues!r}")
    if np.any(~np.isfinite(p)) or np.any(p < 0.0) or np.any(p > 1.0):
        raise ValueError(f"pvalues must be finite numbers in [0, 1], got {list(pvalues)!r}")
    return p


def simes_pvalue(pvalues: Sequence[float]) -> float:
    """Simes' combined p-value of several tests of the same null hypothesis.

    With the p-values sorted, ``p_(1) <= ... <= p_(k)``, the combined p-value is
    ``min_i k * p_(i) / i`` (clipped to 1). Rejecting when it is ``<= alpha`` has size
    exactly alpha for independent tests and for identical tests, and at most alpha when the
    p-values are positively regression dependent on a subset (PRDS; Sarkar 1998). That is
    the assumption the verdicts rely on: tests of the same samples that react to the same
    departures (measured under H0: Spearman 0.52-0.67 between Ljung-Box and the cumulative
    periodogram), checked by the size Monte Carlo of docs/validation.md. It is less
    conservative than Bonferroni's ``k * min p``, which needs no assumption.

    Parameters
    ----------
    pvalues : sequence of float
        The individual p-values, each in [0, 1].

    Returns
    -------
    float
        The combined p-value in [0, 1].
    """
    p = np.sort(_checked(pvalues))
    k = p.size
    return float(min(1.0, np.min(k * p / np.arange(1, k + 1))))


def bonferroni_pvalue(pvalues: Sequence[float]) -> float:
    """Bonferroni's combined p-value ``min(1, k * min p)`` of k tests of one hypothesis.

    Rejecting when it is ``<= alpha`` has size at most alpha whatever the dependence between
    the tests. Used to join the whiteness and the normality verdicts, each already a Simes
    combination, into the one verdict :attr:`validation.ResidualReport.is_white_gaussian`:
    each family is then judged at ``alpha / 2``.

    Parameters
    ----------
    pvalues : sequence of float
        The individual p-values, each in [0, 1].

    Returns
    -------
    float
        The combined p-value in [0, 1].
    """
    p = _checked(pvalues)
    return float(min(1.0, p.size * float(p.min())))
