"""Conformance checks of the detector protocol: small named checks and their runner.

``detector_checks(detector)`` yields one :class:`DetectorCheck` per property of the
protocol (the stream checks in :mod:`detectors._check_stream`, the parameter, threshold
and restart checks in :mod:`detectors._check_params`), in the spirit of scikit-learn's
``check_estimator``; ``check_detector`` runs them, and
``detectors.testing.parametrize_with_checks`` turns them into one pytest test each.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from ._check_params import parameter_checks
from ._check_stream import stream_checks
from ._check_support import CheckData, DetectorCheckError
from ._checks import integer

_ON_FAIL = ("raise", "warn", None)


def require_instance(detector: Any, name: str = "detector") -> None:
    """ValueError naming ``name`` if ``detector`` is a class rather than an instance."""
    if isinstance(detector, type):
        raise ValueError(
            f"{name} must be a detector instance, got the class {detector.__name__}; "
            f"pass an instance such as {detector.__name__}()"
        )


@dataclass(frozen=True)
class DetectorCheck:
    """One named conformance check; call it with a detector (which it does not change).

    Attributes
    ----------
    name : str
        The check's name, e.g. ``"check_update_equals_run"``.
    description : str
        What it checks (one line).
    n_samples, seed : int
        Length and seed of the test signals.
    """

    name: str
    description: str
    func: Callable[[Any, CheckData], None]
    n_samples: int = 1500
    seed: int = 0

    def __call__(self, detector: Any) -> None:
        """Run the check on a deep copy of ``detector``.

        Raises
        ------
        DetectorCheckError
            Naming the detector and this check, if it fails (an unexpected exception
            raised by the detector is reported as a failure of the check, chained).
        ValueError
            If ``detector`` is a class instead of an instance.
        """
        require_instance(detector)
        label = f"{type(detector).__name__} failed {self.name}"
        data = CheckData(self.n_samples, self.seed)
        try:
            self.func(copy.deepcopy(detector), data)
        except DetectorCheckError as exc:
            raise DetectorCheckError(f"{label}: {exc}", check=self.name) from None
        except Exception as exc:
            raise DetectorCheckError(
                f"{label}: the detector raised {type(exc).__name__}: {exc}", check=self.name
            ) from exc

    def __repr__(self) -> str:
        return self.name


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one check: its name, whether it passed, and the failure message."""

    check: str
    passed: bool
    message: str = ""


@dataclass(frozen=True)
class DetectorCheckReport:
    """Outcomes of every conformance check run on one detector.

    Attributes
    ----------
    detector : str
        ``repr`` of the checked detector.
    results : tuple of CheckResult
        One per check, in the order they ran.
    """

    detector: str
    results: tuple[CheckResult, ...]

    @property
    def failures(self) -> tuple[CheckResult, ...]:
        """The checks that failed."""
        return tuple(r for r in self.results if not r.passed)

    @property
    def passed(self) -> bool:
        """True if every check passed."""
        return not self.failures

    def summary(self) -> str:
        """Checks passed, and each failure with its message."""
        n_ok = len(self.results) - len(self.failures)
        lines = [f"{self.detector}: {n_ok} of {len(self.results)} checks passed"]
        lines += [f"  FAILED {r.check}: {r.message}" for r in self.failures]
        return "\n".join(lines)

    def to_frame(self) -> Any:
        """Table with columns ``check``, ``passed`` and ``message``."""
        import pandas as pd

        return pd.DataFrame(
            {
                "check": [r.check for r in self.results],
                "passed": [r.passed for r in self.results],
                "message": [r.message for r in self.results],
            }
        )

    def raise_if_failed(self) -> None:
        """Raise one DetectorCheckError listing every failure (nothing if all passed)."""
        if self.failures:
            raise DetectorCheckError(self.summary(), failures=self.failures)


def detector_checks(
    detector: Any, *, n_samples: int = 1500, seed: int = 0
) -> Iterator[DetectorCheck]:
    """Yield the conformance checks that apply to ``detector``.

    Stream checks apply to every detector; the parameter checks to those with
    ``get_params``/``set_params`` (``clone`` if it has one); the threshold checks to those
    declaring ``threshold_param`` (the crossing check if ``threshold_crossing`` is True).

    Parameters
    ----------
    detector : object
        A detector instance (not a class).
    n_samples : int
        Length of the test signals (>= 20): a mean shift at 1/3 and a variance increase
        at 2/3 of it, so that typical detectors alarm.
    seed : int
        Seed (>= 0) of the test signals.

    Raises
    ------
    ValueError
        If ``detector`` is a class, or ``n_samples`` or ``seed`` is invalid.
    """
    require_instance(detector)
    n = integer(n_samples, "n_samples", minimum=20)
    s = integer(seed, "seed", minimum=0)
    for func in (*stream_checks(detector), *parameter_checks(detector)):
        doc = (func.__doc__ or "").strip().splitlines()
        yield DetectorCheck(func.__name__, doc[0] if doc else "", func, n, s)


def _run_all(detector: Any, checks: list[DetectorCheck], on_fail: Any) -> DetectorCheckReport:
    results = []
    for check in checks:
        try:
            check(detector)
        except DetectorCheckError as exc:
            message = str(exc).split(": ", 1)[-1]
            results.append(CheckResult(check.name, False, message))
            if on_fail == "raise":
                raise
            if on_fail == "warn":
                warnings.warn(str(exc), UserWarning, stacklevel=3)
        else:
            results.append(CheckResult(check.name, True))
    return DetectorCheckReport(repr(detector), tuple(results))


def check_detector(
    detector: Any,
    *,
    n_samples: int = 1500,
    seed: int = 0,
    generate_only: bool = False,
    on_fail: str | None = "raise",
) -> Any:
    """Run a detector through the protocol's conformance checks.

    Works on deep copies, so ``detector`` itself is not changed. The checks (see
    :func:`detector_checks` for which apply): the protocol members exist; ``run``
    returns float statistics and bool alarms shaped like the input, ``alarms`` are the
    alarm events (every alarm sample if ``restarts``, else the rising edges) and
    ``.alarm`` follows the last sample; ``run`` equals ``update`` sample by sample;
    chunked ``run`` equals one ``run``; ``reset`` restores the initial behaviour;
    identical copies give identical results; a 2-D batch equals its rows run
    separately; NaN/inf samples, empty and 3-D arrays raise ValueError and leave the
    state unchanged; the constructor only stores its parameters, ``get_params`` /
    ``set_params`` round-trip and ``clone`` gives an equal detector without state;
    ``threshold_param`` names a constructor parameter whose value ``inf`` never alarms;
    a ``threshold_crossing`` claim holds; a ``restarts`` claim holds (after each alarm
    the statistic continues as from a fresh detector).

    Parameters
    ----------
    detector : object
        A detector instance with ``update``, ``alarm``, ``reset`` and ``run``.
    n_samples : int
        Length of the test signals (>= 20).
    seed : int
        Seed of the test signals.
    generate_only : bool
        Return an iterator of ``(detector, check)`` pairs instead of running them (call
        ``check(detector)`` to run one), as scikit-learn's ``check_estimator`` does.
    on_fail : {"raise", "warn", None}
        ``"raise"``: stop at the first failing check and raise. ``"warn"``: run every
        check, warn for each failure, return the report. ``None``: run every check and
        return the report (``report.raise_if_failed()`` raises one error listing all).

    Returns
    -------
    DetectorCheckReport or iterator of (detector, DetectorCheck)
        The report (``.passed``, ``.failures``, ``summary()``, ``to_frame()``).

    Raises
    ------
    DetectorCheckError
        (an AssertionError) naming the check that failed (``on_fail="raise"``).
    ValueError
        If ``detector`` is a class rather than an instance, or an argument is invalid.
    """
    if on_fail not in _ON_FAIL:
        raise ValueError(f"on_fail must be one of {_ON_FAIL}, got {on_fail!r}")
    if not isinstance(generate_only, bool):
        raise ValueError(f"generate_only must be True or False, got {generate_only!r}")
    checks = list(detector_checks(detector, n_samples=n_samples, seed=seed))
    if generate_only:
        return iter([(detector, c) for c in checks])
    return _run_all(detector, checks, on_fail)
