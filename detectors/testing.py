"""Tools to test detectors: the conformance checks, a pytest helper, hypothesis strategies.

``check_detector`` runs any detector through the protocol's named checks;
``parametrize_with_checks`` makes one pytest test of each (detector, check) pair::

    from detectors.testing import parametrize_with_checks

    @parametrize_with_checks([MyDetector(), MyDetector(h=2.0)])
    def test_my_detector_conforms(detector, check):
        check(detector)

The strategies draw Gaussian signals with and without changes of mean and/or
variance at known change points, for property-based tests of your own
detectors::

    from hypothesis import given
    from detectors.testing import signals

    @given(signals(changes="mean"))
    def test_my_detector(sig):
        ...  # sig.x, sig.change_points, sig.means, sig.stds

``hypothesis`` is a runtime dependency of nhms (this module is public API);
``parametrize_with_checks`` also needs ``pytest``, imported when it is called.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from hypothesis import strategies as st
from numpy.typing import NDArray

from ._check import (
    CheckResult,
    DetectorCheck,
    DetectorCheckError,
    DetectorCheckReport,
    check_detector,
    detector_checks,
    require_instance,
)

__all__ = [
    "ChangeSignal",
    "CheckResult",
    "DetectorCheck",
    "DetectorCheckError",
    "DetectorCheckReport",
    "check_detector",
    "detector_checks",
    "parametrize_with_checks",
    "signals",
]


def parametrize_with_checks(
    detectors: Iterable[Any], *, n_samples: int = 1500, seed: int = 0
) -> Any:
    """A ``pytest.mark.parametrize`` over every (detector, check) pair, one test id each.

    The decorated test takes the arguments ``detector`` and ``check`` and calls
    ``check(detector)``; ids read ``"<repr of the detector>-<check name>"``.

    Parameters
    ----------
    detectors : iterable of detector instances
    n_samples, seed : int
        Length and seed of the checks' test signals (see :func:`detector_checks`).

    Raises
    ------
    ValueError
        If ``detectors`` is empty or holds a class instead of an instance.
    """
    import pytest

    dets = list(detectors)
    if not dets:
        raise ValueError("detectors must hold at least one detector instance, got none")
    pairs = []
    ids = []
    for i, det in enumerate(dets):
        require_instance(det, f"detectors[{i}]")
        for check in detector_checks(det, n_samples=n_samples, seed=seed):
            pairs.append((det, check))
            ids.append(f"{det!r}-{check.name}")
    return pytest.mark.parametrize(("detector", "check"), pairs, ids=ids)


_KINDS = ("none", "mean", "variance", "both")


@dataclass(frozen=True)
class ChangeSignal:
    """A drawn signal: ``x`` with segments of constant mean and standard deviation.

    Attributes
    ----------
    x : ndarray
    change_points : tuple of int
        Indices of the first sample of each new segment (empty for no change).
    means, stds : tuple of float
        Per segment (one more than change points).
    kind : str
        "none", "mean", "variance" or "both".
    """

    x: NDArray
    change_points: tuple[int, ...]
    means: tuple[float, ...]
    stds: tuple[float, ...]
    kind: str


@st.composite
def _signals(
    draw: Any,
    min_size: int,
    max_size: int,
    changes: Any,
    max_changes: int,
    min_segment: int,
    level: float,
    min_jump: float,
    max_jump: float,
) -> ChangeSignal:
    kinds = (changes,) if isinstance(changes, str) else tuple(changes)
    kind = draw(st.sampled_from(kinds))
    n = draw(st.integers(min_size, max_size))
    most = max(1, min(max_changes, n // min_segment - 1))
    n_ch = 0 if kind == "none" else draw(st.integers(1, most))
    cps: list[int] = []
    if n_ch:
        lo = min_segment
        for j in range(n_ch):
            hi = n - min_segment * (n_ch - j)
            if hi < lo:
                break
            c = draw(st.integers(lo, hi))
            cps.append(c)
            lo = c + min_segment
    base_mean = draw(st.floats(-level, level, allow_nan=False))
    base_std = draw(st.floats(0.1, 10.0))
    means = [base_mean]
    stds = [base_std]
    for _ in cps:
        m, s = means[-1], stds[-1]
        if kind in ("mean", "both"):
            jump = draw(st.floats(min_jump, max_jump)) * draw(st.sampled_from((-1.0, 1.0)))
            m = m + jump * s
        if kind in ("variance", "both"):
            s = s * draw(st.sampled_from((0.25, 0.5, 2.0, 4.0)))
        means.append(m)
        stds.append(s)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    edges = [0, *cps, n]
    for i in range(len(edges) - 1):
        x[edges[i] : edges[i + 1]] = means[i] + stds[i] * x[edges[i] : edges[i + 1]]
    return ChangeSignal(x, tuple(cps), tuple(means), tuple(stds), kind)


def signals(
    *,
    min_size: int = 50,
    max_size: int = 2000,
    changes: str | tuple[str, ...] = _KINDS,
    max_changes: int = 2,
    min_segment: int = 10,
    level: float = 1e3,
    min_jump: float = 0.5,
    max_jump: float = 10.0,
) -> Any:
    """Hypothesis strategy for :class:`ChangeSignal` values.

    Parameters
    ----------
    min_size, max_size : int
        Signal length range.
    changes : str or tuple of str
        Kinds to draw from: "none", "mean", "variance", "both".
    max_changes : int
        Maximum number of change points.
    min_segment : int
        Minimum samples per segment.
    level : float
        Base DC level drawn from [-level, level].
    min_jump, max_jump : float
        Range of the size of a mean jump, in units of the segment's standard deviation
        (0 <= min_jump <= max_jump, finite).
    """
    kinds = (changes,) if isinstance(changes, str) else tuple(changes)
    for k in kinds:
        if k not in _KINDS:
            raise ValueError(f"changes must be among {_KINDS}, got {k!r}")
    if not 1 <= min_size <= max_size:
        raise ValueError(f"need 1 <= min_size <= max_size, got {min_size}, {max_size}")
    if min_segment < 1:
        raise ValueError(f"min_segment must be >= 1, got {min_segment}")
    if not (0.0 <= min_jump <= max_jump < float("inf")):
        raise ValueError(
            f"need finite 0 <= min_jump <= max_jump, got min_jump={min_jump!r}, "
            f"max_jump={max_jump!r}"
        )
    return _signals(min_size, max_size, kinds, max_changes, min_segment, level, min_jump, max_jump)
