"""What the conformance checks share: the error, the test signals, comparisons (private)."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from numpy.typing import NDArray


class DetectorCheckError(AssertionError):
    """A detector does not follow the protocol of :mod:`detectors.base`.

    Attributes
    ----------
    check : str or None
        Name of the failed check (None for an error listing several).
    failures : tuple of CheckResult
        Every failure, when raised by ``DetectorCheckReport.raise_if_failed``.
    """

    def __init__(self, message: str, *, check: str | None = None, failures: Any = ()) -> None:
        super().__init__(message)
        self.check = check
        self.failures = tuple(failures)


def fail(what: str) -> None:
    """Fail the running check with ``what`` (the runner adds detector and check names)."""
    raise DetectorCheckError(what)


class CheckData:
    """The test signals of one check: ``x`` (mean shift at 1/3, variance x3 at 2/3) and
    ``y`` (another draw, mean shift at 1/2), each ``n`` samples, from ``seed``.

    Fresh arrays per check, so no check can see another's changes.
    """

    def __init__(self, n: int, seed: int) -> None:
        rng = np.random.default_rng(seed)
        x = rng.standard_normal(n)
        x[n // 3 :] += 2.0
        x[2 * n // 3 :] *= 3.0
        y = rng.standard_normal(n) * 0.5
        y[n // 2 :] -= 2.5
        self.n = n
        self.x: NDArray = x
        self.y: NDArray = y

    @property
    def strong(self) -> NDArray:
        """A signal with a large change (mean +50, sd x30 after the first third)."""
        z = self.x.copy()
        z[self.n // 3 :] = 50.0 + 30.0 * self.y[self.n // 3 :]
        return z


def same(a: Any, b: Any) -> bool:
    """Equal shapes and values, bit for bit (NaN equal to NaN for float arrays)."""
    a = np.asarray(a)
    b = np.asarray(b)
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))


def fresh(detector: Any) -> Any:
    """A reset deep copy of ``detector``."""
    d = copy.deepcopy(detector)
    d.reset()
    return d


def first_difference(a: NDArray, b: NDArray) -> int:
    """Index of the first element where two equal-shaped 1-D arrays differ."""
    return int(np.flatnonzero(~((a == b) | (np.isnan(a) & np.isnan(b))))[0])


def values_equal(a: Any, b: Any) -> bool:
    """Parameter values equal: arrays elementwise, anything else by ``==``."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return same(a, b)
    try:
        return bool(a == b) or (a != a and b != b)
    except Exception:  # a value whose comparison raises is not equal
        return False


def params_equal(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Two ``get_params()`` results hold the same names and equal values."""
    return a.keys() == b.keys() and all(values_equal(a[k], b[k]) for k in a)
