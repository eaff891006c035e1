"""The detectors of the Monte Carlo benchmark: what to build, over which thresholds.

A :class:`DetectorSpec` names a detector through the detector registry
(:func:`detectors.make_detector`: a registered name, ``"package.module:Name"`` or an entry
point of the group ``nhms.detectors``), or gives its factory directly, together with the
threshold grid of the ROC sweep and the nominal threshold of the summary tables. The
threshold is the constructor parameter the detector names in its ``threshold_param``.

How each run's in-control mean ``mu`` and standard deviation ``sigma`` (estimated on the
run's training segment) reach a detector is the spec's ``in_control``:

``"params"``
    passed as the constructor parameters ``mu0`` and ``sigma`` (the CUSUM family, EWMA);
``"standardise"``
    the detector sees ``(x - mu) / sigma`` (a detector that standardises itself is not
    affected, apart from rounding);
``"raw"``
    the detector sees the residual as it is (the GLRTs, which are scale invariant);
``"auto"`` (default)
    ``"params"`` if the detector's parameters include ``mu0`` and ``sigma``, else
    ``"standardise"``.

A spec may run on the statistic stream of another spec (``input``, optionally through a
``transform``) instead of the residual: the paper's adaptive GLRT is the hysteresis alarm on
Eq. (41) of the fixed-threshold GLRT's Eq. (40) statistic, so both share one windowed-GLRT
pass per run.

Specs of other registry detectors and of ``--detectors`` text are built in ``_spec_parse``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..._validate import number
from ..scenarios import PAPER

__all__ = [
    "DETECTORS",
    "DETECTOR_ALIASES",
    "GRID_FACTORS",
    "DetectorSpec",
    "benchmark_detectors",
    "describe",
    "real_value",
]

IN_CONTROL = ("auto", "params", "standardise", "raw")

#: A third-party detector's grid spans its nominal threshold times these factors.
GRID_FACTORS = (0.1, 10.0, 41)


def real_value(v: Any, what: str) -> float:
    """``v`` as a finite float, or a ValueError naming ``what``."""
    return number(what, v, "a finite real number")


@dataclass(frozen=True)
class DetectorSpec:
    """A detector of the benchmark: how to build it, its threshold grid and nominal threshold.

    Parameters
    ----------
    name : str
        Name in the tables.
    detector : str or callable
        Registry spec (see :func:`detectors.resolve_detector`) or the factory itself (a
        detector class, or a function returning a detector).
    nominal : float
        Nominal threshold: the value of the detector's ``threshold_param`` used for the
        summary table, the per-run table and the reversion times.
    grid : sequence of float
        Thresholds of the ROC sweep (sorted; the nominal threshold is added if missing).
    params : mapping
        Other constructor parameters.
    reverts : bool, optional
        Measure the reversion time (the alarm switching off after the fault ends) at the
        nominal threshold. Default: when the detector does not restart (``restarts`` False,
        its alarm is a level).
    in_control : {"auto", "params", "standardise", "raw"}
        How the run's in-control mean and sigma reach the detector (module docstring).
    input : DetectorSpec, optional
        Run on this spec's statistic stream (threshold-independent, warm-up included)
        instead of the residual.
    transform : callable, optional
        Applied to the ``input`` stream first (a picklable function of a 1-D array).
    threshold_free : bool
        The statistic never depends on the threshold (true of the windowed GLRT and the
        hysteresis alarm): one pass at the nominal threshold then gives both the statistic
        for the whole grid and the nominal alarm level.
    """

    name: str
    detector: str | Callable[..., Any]
    nominal: float
    grid: tuple[float, ...]
    params: Mapping[str, Any] = field(default_factory=dict)
    reverts: bool | None = None
    in_control: str = "auto"
    input: DetectorSpec | None = None
    transform: Callable[[np.ndarray], Any] | None = None
    threshold_free: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip() or "," in self.name:
            raise ValueError(f"name must be a non-empty string without commas, got {self.name!r}")
        det = self.detector
        if not (isinstance(det, str) and det.strip()) and not callable(det):
            raise ValueError(f"detector must be a registry spec or a detector factory, got {det!r}")
        nominal = real_value(self.nominal, f"detector {self.name!r}: nominal")
        if isinstance(self.grid, str) or not isinstance(self.grid, Sequence | np.ndarray):
            raise ValueError(f"detector {self.name!r}: grid must be a sequence of thresholds")
        grid = {real_value(v, f"detector {self.name!r}: grid value") for v in self.grid}
        grid.add(nominal)
        object.__setattr__(self, "nominal", nominal)
        object.__setattr__(self, "grid", tuple(sorted(grid)))
        if not isinstance(self.params, Mapping) or not all(isinstance(k, str) for k in self.params):
            raise ValueError(f"detector {self.name!r}: params must map names to values")
        object.__setattr__(self, "params", dict(self.params))
        if self.reverts not in (None, True, False):
            raise ValueError(f"detector {self.name!r}: reverts must be None, True or False")
        if self.in_control not in IN_CONTROL:
            raise ValueError(
                f"detector {self.name!r}: in_control must be one of {IN_CONTROL}, "
                f"got {self.in_control!r}"
            )
        if self.input is not None and not isinstance(self.input, DetectorSpec):
            raise ValueError(f"detector {self.name!r}: input must be a DetectorSpec or None")
        if self.input is not None and self.in_control in ("params", "standardise"):
            raise ValueError(
                f"detector {self.name!r}: in_control={self.in_control!r} applies to the "
                "residual, but this detector runs on another detector's statistic"
            )
        if self.transform is not None and (self.input is None or not callable(self.transform)):
            raise ValueError(f"detector {self.name!r}: transform must be a callable of input")

    @property
    def thresholds(self) -> np.ndarray:
        """The grid as an array."""
        return np.asarray(self.grid, dtype=float)

    @property
    def nominal_index(self) -> int:
        """Position of the nominal threshold in the grid."""
        return self.grid.index(self.nominal)

    def with_nominal(self, nominal: float) -> DetectorSpec:
        """The same detector at another nominal threshold (added to the grid)."""
        return replace(self, nominal=nominal)

    def identity(self) -> tuple[Any, ...]:
        """What determines the detector's statistic (name, grid and nominal do not)."""
        return (
            self.detector,
            tuple(sorted((k, repr(v)) for k, v in self.params.items())),
            self.in_control,
            None if self.input is None else self.input.identity(),
            self.transform,
        )

    def describe(self) -> str:
        """A text that names everything that determines this detector's results."""
        inp = "" if self.input is None else f", input={self.input.describe()}"
        tr = "" if self.transform is None else f", transform={describe(self.transform)}"
        return (
            f"{self.name}={describe(self.detector)}({self.params}, nominal={self.nominal!r}, "
            f"grid={self.grid}, reverts={self.reverts}, in_control={self.in_control}, "
            f"threshold_free={self.threshold_free}{inp}{tr})"
        )


def describe(obj: Any) -> str:
    """A process-independent text for a factory or transform (no memory addresses)."""
    if isinstance(obj, str):
        return obj
    if isinstance(obj, functools.partial):
        return f"partial({describe(obj.func)}, {obj.args!r}, {sorted(obj.keywords.items())!r})"
    mod = getattr(obj, "__module__", None)
    qual = getattr(obj, "__qualname__", None)
    return f"{mod}:{qual}" if mod and qual else repr(obj)


def _geom(a: float, b: float, n: int = 40) -> tuple[float, ...]:
    return tuple(float(v) for v in np.geomspace(a, b, n))


#: The benchmark's former names of its two GLRTs, still accepted (``--detectors`` and
#: :func:`parse_detectors`); the tables name them by the registry's names.
DETECTOR_ALIASES = {"glrt_fixed": "fixed_threshold_glrt", "glrt_adaptive": "adaptive_glrt"}


def benchmark_detectors(window: int = PAPER.window) -> tuple[DetectorSpec, ...]:
    """The benchmark's own detectors, with grids tuned to the NHMS leakage residual.

    Each is named as the detector registry names the detector it computes
    (:data:`DETECTOR_ALIASES` lists the benchmark's former names).

    Parameters
    ----------
    window : int
        Eq. (40) window of the two GLRTs, samples.
    """
    from detectors.adaptive import adaptive_cusum

    glrt = DetectorSpec(
        "fixed_threshold_glrt",
        "windowed_glrt",
        PAPER.fixed_threshold,
        _geom(5.0, 2000.0),
        params={"window": window},
        in_control="raw",
        threshold_free=True,
    )
    eq41 = functools.partial(adaptive_cusum, delta=PAPER.delta, h=PAPER.h, gamma0=PAPER.gamma0)
    return (
        glrt,
        DetectorSpec(
            "adaptive_glrt",
            "hysteresis",
            PAPER.h1,
            tuple(float(v) for v in np.linspace(1.0, 89.0, 45)),
            in_control="raw",
            input=glrt,
            transform=eq41,
            threshold_free=True,
        ),
        DetectorSpec("cusum", "cusum", 15.0, _geom(2.0, 200.0), params={"k": 0.5}),
        DetectorSpec("glr_cusum", "glr_cusum", 20.0, _geom(2.0, 500.0), params={"window": 200}),
        DetectorSpec("ewma", "ewma", 5.0, _geom(2.0, 40.0), params={"lam": 0.05}),
        DetectorSpec(
            "variance_cusum",
            "variance_cusum",
            15.0,
            _geom(2.0, 200.0),
            params={"ratio": 1.5, "two_sided": True},
        ),
    )


DETECTORS: tuple[DetectorSpec, ...] = benchmark_detectors()
