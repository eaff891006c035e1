"""Combining the p-values of several tests of one null hypothesis into one verdict."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def simes_pvalue(pvalues: Sequence[float]) -> float:
    """Simes' combined p-value of several tests of the same null hypothesis.

    With the p-values sorted, ``p_(1) <= ... <= p_(k)``, the combined p-value is
    ``min_i k * p_(i) / i`` (clipped to 1). Rejecting when it is ``<= alpha`` has size
    exactly alpha for independent tests and for identical tests, and at most alpha for
    positively dependent tests (Sarkar, 1998), which is what the validation tests are: they
    all look at the same samples. It is less conservative than Bonferroni's ``k * min p``.

    Parameters
    ----------
    pvalues : sequence of float
        The individual p-values, each in [0, 1].

    Returns
    -------
    float
        The combined p-value in [0, 1].
    """
    p = np.sort(np.asarray(pvalues, dtype=np.float64))
    if p.size == 0:
        raise ValueError("pvalues must contain at least one p-value")
    if np.any(~np.isfinite(p)) or np.any(p < 0.0) or np.any(p > 1.0):
        raise ValueError(f"pvalues must be finite numbers in [0, 1], got {list(pvalues)!r}")
    k = p.size
    return float(min(1.0, np.min(k * p / np.arange(1, k + 1))))
