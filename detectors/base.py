"""The detector protocol and a base class implementing it.

Every detector in this package (and any third-party one that wants to pass
:func:`detectors.check_detector`) offers:

``update(x) -> float``
    Feed one sample; return the decision statistic after it.
``alarm``
    The current alarm state (bool).
``reset()``
    Return to the state before the first sample.
``run(x) -> DetectionResult``
    Feed a whole 1-D array (continuing from the current state, exactly as
    calling ``update`` sample by sample would), or a 2-D (runs, samples) array
    whose rows are independent runs, each started from the current state
    (the detector's own state is then left unchanged).

The streaming state is created lazily on the first sample or by ``reset()``.

Parameters follow scikit-learn's estimator rules: a constructor only stores its
arguments, unchanged, under their own names (no validation, no computation), so that
``get_params``, ``set_params`` and ``clone`` round-trip exactly. A detector validates
its parameters when it creates its streaming state (``init_state``, called by
``reset()`` and before the first sample), once per state; an invalid parameter then
raises a ``ValueError`` naming it at ``reset()``, ``update`` or ``run``. ``set_params``
drops the state, so new values apply from the next sample; assigning an attribute
directly takes effect at the next ``reset()``.
"""

from __future__ import annotations

import abc
import copy
import inspect
import warnings
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_sample, as_signal
from ._result import DetectionResult

__all__ = ["Detector", "DetectorProtocol"]


@runtime_checkable
class DetectorProtocol(Protocol):
    """What any detector offers, for duck typing (no need to subclass :class:`Detector`)."""

    @property
    def alarm(self) -> bool:
        """The alarm state after the last sample."""
        ...

    def update(self, x: float) -> float:
        """Feed one sample; return the statistic after it."""
        ...

    def reset(self) -> Any:
        """Forget all samples."""
        ...

    def run(self, x: ArrayLike) -> Any:
        """Feed an array; return an object with ``statistic``, ``alarm`` and ``alarms``."""
        ...


_LEGACY_HOOKS = {"_new_state": "init_state", "_process": "process", "_step": "process_sample"}


class Detector(abc.ABC):
    """Base class of the detector protocol: subclass it and implement two hooks.

    ``init_state() -> state``
        Validate the parameters (``ValueError`` naming a bad one) and return a fresh
        streaming state (any object; arrays are mutated in place by ``process``). Keep
        what the hooks need (validated parameters, precomputed constants) in the state:
        it is created once per stream, so nothing is re-validated per sample or chunk.
    ``process(x, state) -> (statistic, alarm)``
        Run a validated, C-contiguous 1-D float64 chunk ``x`` through the detector from
        ``state``, mutating ``state`` in place, and return the statistic (float array) and
        alarm (bool array) after each sample.
    ``process_sample(v, state) -> (float, bool)`` (optional)
        A faster single-sample path for ``update``; it must compute exactly what
        ``process`` computes for a one-sample chunk (the default calls ``process``).

    The base class provides ``update``, ``alarm``, ``reset``, ``run`` (input validation,
    2-D batches), ``get_params``/``set_params``/``clone`` and ``repr``. The constructor
    must only store its arguments under their own names (see the module docstring);
    :func:`detectors.check_detector` checks all of this. A minimal detector::

        class Shewhart(Detector):
            threshold_param = "h"

            def __init__(self, h=3.0):
                self.h = h

            def init_state(self):
                return None

            def process(self, x, state):
                return np.abs(x), np.abs(x) > self.h
    """

    _state: Any = None
    _alarm_now: bool = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # Subclasses written against the earlier private hook names keep working.
        for old, new in _LEGACY_HOOKS.items():
            if old in vars(cls) and new not in vars(cls):
                warnings.warn(
                    f"{cls.__name__}.{old} is deprecated: implement {new} instead",
                    DeprecationWarning,
                    stacklevel=2,
                )
                setattr(cls, new, vars(cls)[old])

    # -- hooks ------------------------------------------------------------------------
    @abc.abstractmethod
    def init_state(self) -> Any:
        """A fresh streaming state."""

    @abc.abstractmethod
    def process(self, x: NDArray, state: Any) -> tuple[NDArray, NDArray]:
        """Statistic and alarm after each sample of the chunk ``x``, advancing ``state``."""

    def process_sample(self, v: float, state: Any) -> tuple[float, bool]:
        """Statistic and alarm after one sample ``v`` (override for speed)."""
        stat, alarm = self.process(np.array([v]), state)
        return float(stat[0]), bool(alarm[0])

    #: Name of the constructor parameter that is the alarm threshold (the value that
    #: :func:`detectors.threshold_for_arl` and the benchmarks calibrate), or None.
    threshold_param: ClassVar[str | None] = None
    #: True if, from a fresh state up to its first alarm, the statistic does not depend on
    #: the threshold parameter and the first alarm is the first sample whose statistic
    #: exceeds it. Calibration and benchmarks then read every threshold's first alarm from
    #: one pass with the threshold set to ``inf`` (which every built-in accepts: never alarm).
    threshold_crossing: ClassVar[bool] = False
    #: True if the statistic restarts after every alarm, so that each alarm sample is a new
    #: alarm event (``DetectionResult.alarms`` lists every one); False if the alarm is a level
    #: that stays on while the statistic is high (events are its rising edges).
    restarts: ClassVar[bool] = False

    # -- parameters (scikit-learn's estimator convention) ------------------------------
    @classmethod
    def _param_names(cls) -> list[str]:
        if cls.__init__ is object.__init__:
            return []  # no constructor of its own: no parameters
        sig = inspect.signature(cls.__init__)
        names = []
        for p in list(sig.parameters.values())[1:]:
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                raise TypeError(
                    f"{cls.__name__}.__init__ must list its parameters explicitly "
                    "(no *args or **kwargs), as get_params reads them from its signature"
                )
            names.append(p.name)
        return names

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters, as stored, by name (the ``__init__`` signature)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def _check_names(self, changes: dict[str, Any]) -> None:
        names = self._param_names()
        bad = sorted(set(changes) - set(names))
        if bad:
            raise ValueError(
                f"{type(self).__name__} has no parameter(s) {bad}; its parameters are {names}"
            )

    def set_params(self, **changes: Any) -> Detector:
        """Change constructor parameters; return ``self``.

        The streaming state is dropped (the next sample starts from a fresh state, which
        validates the new parameters), since it may have been built for the old ones.

        Raises
        ------
        ValueError
            For a name that is not a constructor parameter.
        """
        self._check_names(changes)
        for k, v in changes.items():
            setattr(self, k, v)
        self._state = None
        self._alarm_now = False
        return self

    def clone(self, **changes: Any) -> Detector:
        """A new detector with deep copies of the parameters (``changes`` applied), no state.

        Raises
        ------
        ValueError
            For a name in ``changes`` that is not a constructor parameter.
        """
        self._check_names(changes)
        params = self.get_params()
        params.update(changes)
        return type(self)(**copy.deepcopy(params))

    # -- the protocol -----------------------------------------------------------------

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def reset(self) -> Detector:
        """Forget all samples (a fresh state from ``init_state``); return ``self``.

        Raises
        ------
        ValueError
            If a parameter is invalid (``init_state`` validates them).
        """
        self._state = self.init_state()
        self._alarm_now = False
        return self

    @property
    def alarm(self) -> bool:
        """The alarm state after the last sample (False before any sample)."""
        return bool(self._alarm_now)

    def update(self, x: float) -> float:
        """Feed one sample and return the decision statistic after it.

        Raises
        ------
        ValueError
            If ``x`` is not one finite real number, or (at the first sample) a parameter
            is invalid.
        """
        v = as_sample(x)
        if self._state is None:
            self.reset()
        stat, alarm = self.process_sample(v, self._state)
        self._alarm_now = alarm
        return stat

    def run(self, x: ArrayLike) -> DetectionResult:
        """Feed an array of samples.

        Parameters
        ----------
        x : array_like
            1-D stream (continues from the current state) or 2-D (runs, samples)
            batch whose rows are run independently from the current state.

        Returns
        -------
        DetectionResult
            ``statistic`` and ``alarm`` shaped like ``x``.

        Raises
        ------
        ValueError
            For data that are not finite real numbers (NaN, inf, complex, text), an
            empty array or more than 2 dimensions, or (before the first sample) an
            invalid parameter. The input is validated before any sample is processed,
            so a bad array leaves the detector unchanged.
        """
        arr = as_signal(x)
        if self._state is None:
            self.reset()
        init = self._alarm_now
        if arr.ndim == 1:
            stat, alarm = self.process(arr, self._state)
            self._alarm_now = bool(alarm[-1])
            return DetectionResult(stat, alarm, init, restarts=self.restarts)
        stat = np.empty(arr.shape)
        alarm = np.empty(arr.shape, dtype=bool)
        for i in range(arr.shape[0]):
            s, a = self.process(arr[i], copy.deepcopy(self._state))
            stat[i] = s
            alarm[i] = a
        return DetectionResult(stat, alarm, np.full(arr.shape[0], init), restarts=self.restarts)
