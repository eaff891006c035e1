"""A registry of detector factories: one way for every tool to name and build a detector.

The Monte Carlo benchmark, the calibration helpers and the command line build detectors from
a *spec* string, resolved in this order:

1. a name registered with :func:`register_detector` (the built-ins are registered on import);
2. ``"package.module:Name"``: ``Name`` is imported from the module and called with the
   parameters (a :class:`~detectors.Detector` subclass, or any factory returning a detector);
3. a name published by an installed distribution in the entry-point group ``nhms.detectors``
   (``[project.entry-points."nhms.detectors"] mydet = "mypkg.detectors:MyDetector"``).

Whatever the factory returns must follow the detector protocol
(:class:`~detectors.DetectorProtocol`); :func:`detectors.check_detector` checks it in depth.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from importlib import metadata
from typing import Any

from .adaptive import AdaptiveGLRT, HysteresisAlarm
from .base import DetectorProtocol
from .cusum import CUSUM, EWMA, GLRCUSUM, VarianceCUSUM
from .peers import FOCuS, RiverADWIN, RiverPageHinkley
from .peers import require as _require_peer
from .windowed import FixedThresholdGLRT, WindowedGLRT

__all__ = [
    "ENTRY_POINT_GROUP",
    "detector_names",
    "make_detector",
    "register_detector",
    "resolve_detector",
    "unregister_detector",
]

#: Entry-point group in which installed packages publish detector factories.
ENTRY_POINT_GROUP = "nhms.detectors"

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")


def _glr_cusum_exact(**params: Any) -> GLRCUSUM:
    """:class:`~detectors.GLRCUSUM` over every change time since the restart (``window=None``)."""
    return GLRCUSUM(**{"window": None, **params})


_glr_cusum_exact.threshold_param = "h"  # type: ignore[attr-defined]  # read by the benchmark
_BUILTINS: dict[str, Callable[..., Any]] = {
    "cusum": CUSUM,
    "ewma": EWMA,
    "glr_cusum": GLRCUSUM,  # window=None: the exact GLR over every change time
    "glr_cusum_exact": _glr_cusum_exact,
    "variance_cusum": VarianceCUSUM,
    "windowed_glrt": WindowedGLRT,
    "fixed_threshold_glrt": FixedThresholdGLRT,
    "adaptive_glrt": AdaptiveGLRT,
    "hysteresis": HysteresisAlarm,
    # the field's detectors (optional extra nhms[peers]; detectors.peers)
    "river_page_hinkley": RiverPageHinkley,
    "river_adwin": RiverADWIN,
    "focus": FOCuS,
}
_PEERS = ("river_page_hinkley", "river_adwin", "focus")
_REGISTRY: dict[str, Callable[..., Any]] = dict(_BUILTINS)


def register_detector(name: str, factory: Callable[..., Any], *, replace: bool = False) -> None:
    """Register ``factory`` (a detector class or a callable returning a detector) as ``name``.

    Raises
    ------
    ValueError
        If ``name`` is not an identifier-like string, ``factory`` is not callable, or the
        name is taken and ``replace`` is False.
    """
    if not isinstance(name, str) or not _NAME.match(name) or ":" in name:
        raise ValueError(
            "name must be a non-empty identifier-like string (letters, digits, _ . -), "
            f"got {name!r}"
        )
    if not callable(factory):
        raise ValueError(
            f"factory must be callable (a detector class or function), got {factory!r}"
        )
    if name in _REGISTRY and not replace:
        raise ValueError(f"a detector named {name!r} is registered already; pass replace=True")
    _REGISTRY[name] = factory


def unregister_detector(name: str) -> None:
    """Remove a registered name (built-ins included); unknown names raise ValueError."""
    if name not in _REGISTRY:
        raise ValueError(f"no detector named {name!r} is registered")
    del _REGISTRY[name]


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def detector_names() -> tuple[str, ...]:
    """Registered names and installed entry-point names, sorted."""
    return tuple(sorted(set(_REGISTRY) | set(_entry_points())))


def _from_module(spec: str) -> Callable[..., Any]:
    module, _, attr = spec.partition(":")
    if not module or not attr:
        raise ValueError(f"detector spec {spec!r} must be 'package.module:Name'")
    try:
        obj: Any = importlib.import_module(module)
    except Exception as exc:  # an import can fail in any way; report it in one line
        raise ValueError(
            f"detector spec {spec!r}: cannot import module {module!r} ({type(exc).__name__}: {exc})"
        ) from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"detector spec {spec!r}: module {module!r} has no {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"detector spec {spec!r} names {type(obj).__name__}, not a factory")
    return obj


def _from_entry_point(spec: str, ep: metadata.EntryPoint) -> Callable[..., Any]:
    try:
        obj = ep.load()
    except Exception as exc:
        raise ValueError(
            f"detector {spec!r} (entry point {ep.value!r}) cannot be loaded "
            f"({type(exc).__name__}: {exc})"
        ) from None
    if not callable(obj):
        raise ValueError(f"entry point {spec!r} does not name a detector factory")
    return obj


def resolve_detector(spec: str) -> Callable[..., Any]:
    """The factory a spec names (see the module docstring).

    Raises
    ------
    ValueError
        If the spec is not a string, names nothing known, or cannot be imported; the message
        names the spec and what is allowed.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"a detector spec must be a non-empty string, got {spec!r}")
    spec = spec.strip()
    if spec in _REGISTRY:
        if spec in _PEERS and _REGISTRY[spec] is _BUILTINS[spec]:
            _require_peer(spec)  # one line naming the extra when its package is absent
        return _REGISTRY[spec]
    if ":" in spec:
        return _from_module(spec)
    eps = _entry_points()
    if spec in eps:
        return _from_entry_point(spec, eps[spec])
    raise ValueError(
        f"unknown detector {spec!r}; known: {', '.join(detector_names())}, or 'package.module:Name'"
    )


def make_detector(spec: str, **params: Any) -> Any:
    """Build the detector a spec names, with constructor parameters ``params``.

    Raises
    ------
    ValueError
        If the spec cannot be resolved, the factory rejects the parameters, or what it
        returns does not follow the detector protocol.
    """
    factory = resolve_detector(spec)
    try:
        det = factory(**params)
    except TypeError as exc:
        raise ValueError(f"detector {spec!r} does not accept parameters {params}: {exc}") from None
    if isinstance(det, type) or not isinstance(det, DetectorProtocol):
        raise ValueError(
            f"detector {spec!r} built a {type(det).__name__}, which lacks the detector protocol "
            "(update, alarm, reset, run)"
        )
    return det
