"""Exact (Clopper-Pearson) confidence bounds of a binomial proportion.

The bounds are quantiles of beta distributions: for ``k`` successes in ``n`` trials and a
tail probability ``a``, the lower bound is the ``a`` quantile of ``Beta(k, n - k + 1)`` and
the upper bound the ``1 - a`` quantile of ``Beta(k + 1, n - k)`` (the identity between the
binomial tail and the regularised incomplete beta function), with the lower bound 0 at
``k = 0`` and the upper bound 1 at ``k = n``. A quantile has no solver that can fail to
converge and keeps its relative accuracy for bounds near 0, where a root finder with an
absolute tolerance does not.
"""

from __future__ import annotations

from typing import Any, Literal

from ._checks import confidence_level, integer

__all__ = ["clopper_pearson"]

_SIDES = ("two-sided", "upper", "lower")


def clopper_pearson(
    k: int,
    n: int,
    confidence: float = 0.95,
    *,
    side: Literal["two-sided", "upper", "lower"] = "two-sided",
) -> tuple[float, float]:
    """Exact (Clopper-Pearson) confidence interval of a binomial proportion ``k / n``.

    Parameters
    ----------
    k : int
        Successes (dimensionless count), ``0 <= k <= n``.
    n : int
        Trials (dimensionless count), ``n >= 1``.
    confidence : float, default 0.95
        Coverage of the interval, in (0, 1).
    side : {"two-sided", "upper", "lower"}, default "two-sided"
        ``"two-sided"``: both bounds, each tail ``(1 - confidence) / 2``. ``"upper"``: only an
        upper bound at level ``confidence`` (the interval is ``(0, upper)``). ``"lower"``: only
        a lower bound at level ``confidence`` (the interval is ``(lower, 1)``).

    Returns
    -------
    tuple of float
        ``(low, high)``, with ``0 <= low <= k / n <= high <= 1``; the same interval as
        ``scipy.stats.binomtest(k, n).proportion_ci(confidence, method="exact")`` (with
        ``alternative="less"`` for ``side="upper"`` and ``"greater"`` for ``side="lower"``).

    Raises
    ------
    ValueError
        If ``k`` or ``n`` is not an integer, ``n < 1``, ``k`` is outside ``[0, n]``,
        ``confidence`` is not a number in (0, 1) or ``side`` is not one of the three.

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 10)
    >>> lo, round(hi, 4)
    (0.0, 0.3085)
    """
    kk, nn, c = _check(k, n, confidence, side)
    from scipy.stats import beta

    two = side == "two-sided"
    q_low, q_high = (0.5 * (1.0 - c), 0.5 * (1.0 + c)) if two else (1.0 - c, c)
    low = 0.0 if kk == 0 or side == "upper" else float(beta.ppf(q_low, kk, nn - kk + 1))
    high = 1.0 if kk == nn or side == "lower" else float(beta.ppf(q_high, kk + 1, nn - kk))
    return low, high


def _check(k: Any, n: Any, confidence: Any, side: Any) -> tuple[int, int, float]:
    nn = integer(n, "n", minimum=1)
    kk = integer(k, "k", minimum=0)
    if kk > nn:
        raise ValueError(f"k must be an integer in [0, n] = [0, {nn}], got {kk}")
    c = confidence_level(confidence)
    if side not in _SIDES:
        raise ValueError(f"side must be one of {', '.join(map(repr, _SIDES))}, got {side!r}")
    return kk, nn, c
