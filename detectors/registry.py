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
    "Registry",
    "detector_names",
    "make_detector",
    "register_detector",
    "resolve_detector",
    "unregister_detector",
]

#: Entry-point group in which installed packages publish detector factories.
ENTRY_POINT_GROUP = "nhms.detectors"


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


class Registry:
    """Names of factories for one kind of plug-in, resolved from a *spec* string.

    The one mechanism behind :func:`resolve_detector` and nhms_env's policy registry:
    registered names first, then ``prefix:REST`` for each of ``prefixes`` (a function of the
    whole spec returning the factory), then ``"package.module:Name"``, then the entry points
    of ``group``. ``kind`` ("detector", "policy") names the plug-in in every message.
    """

    _NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.-]*$")

    def __init__(
        self,
        kind: str,
        group: str,
        builtins: dict[str, Callable[..., Any]],
        *,
        prefixes: dict[str, Callable[[str], Callable[..., Any]]] | None = None,
        forms: str = "'package.module:Name'",
    ) -> None:
        self.kind, self.group, self.forms = kind, group, forms
        self.builtins = dict(builtins)
        self.prefixes = dict(prefixes or {})
        self._factories = dict(builtins)

    def register(self, name: str, factory: Callable[..., Any], *, replace: bool = False) -> None:
        """Register ``factory`` as ``name``; ValueError for a bad or taken name (unless
        ``replace``) or a factory that is not callable."""
        if not isinstance(name, str) or not self._NAME.match(name) or ":" in name:
            raise ValueError(
                "name must be a non-empty identifier-like string (letters, digits, _ . -), "
                f"got {name!r}"
            )
        if not callable(factory):
            raise ValueError(
                f"factory must be callable (a {self.kind} class or function), got {factory!r}"
            )
        if name in self._factories and not replace:
            raise ValueError(
                f"a {self.kind} named {name!r} is registered already; pass replace=True"
            )
        self._factories[name] = factory

    def unregister(self, name: str) -> None:
        """Remove a registered name (built-ins included); unknown names raise ValueError."""
        if name not in self._factories:
            raise ValueError(f"no {self.kind} named {name!r} is registered")
        del self._factories[name]

    def is_builtin(self, name: str) -> bool:
        """Whether ``name`` still names its built-in factory."""
        return name in self.builtins and self._factories.get(name) is self.builtins[name]

    def _entry_points(self) -> dict[str, metadata.EntryPoint]:
        return {ep.name: ep for ep in metadata.entry_points(group=self.group)}

    def names(self) -> tuple[str, ...]:
        """Registered names and installed entry-point names, sorted."""
        return tuple(sorted(set(self._factories) | set(self._entry_points())))

    def _from_module(self, spec: str) -> Callable[..., Any]:
        module, _, attr = spec.partition(":")
        if not module or not attr:
            raise ValueError(f"{self.kind} spec {spec!r} must be 'package.module:Name'")
        try:
            obj: Any = importlib.import_module(module)
        except Exception as exc:  # an import can fail in any way; report it in one line
            raise ValueError(
                f"{self.kind} spec {spec!r}: cannot import module {module!r} "
                f"({type(exc).__name__}: {exc})"
            ) from None
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise ValueError(f"{self.kind} spec {spec!r}: module {module!r} has no {attr!r}")
            obj = getattr(obj, part)
        if not callable(obj):
            raise ValueError(
                f"{self.kind} spec {spec!r} names a {type(obj).__name__}, not a factory"
            )
        return obj

    def _from_entry_point(self, spec: str, ep: metadata.EntryPoint) -> Callable[..., Any]:
        try:
            obj = ep.load()
        except Exception as exc:
            raise ValueError(
                f"{self.kind} {spec!r} (entry point {ep.value!r}) cannot be loaded "
                f"({type(exc).__name__}: {exc})"
            ) from None
        if not callable(obj):
            raise ValueError(f"entry point {spec!r} does not name a {self.kind} factory")
        return obj

    def resolve(self, spec: str) -> Callable[..., Any]:
        """The factory ``spec`` names; ValueError naming the spec and what is allowed."""
        if not isinstance(spec, str) or not spec.strip():
            raise ValueError(f"a {self.kind} spec must be a non-empty string, got {spec!r}")
        spec = spec.strip()
        if spec in self._factories:
            return self._factories[spec]
        for prefix, load in self.prefixes.items():
            if spec.startswith(prefix):
                return load(spec)
        if ":" in spec:
            return self._from_module(spec)
        eps = self._entry_points()
        if spec in eps:
            return self._from_entry_point(spec, eps[spec])
        raise ValueError(
            f"unknown {self.kind} {spec!r}; known: {', '.join(self.names())}, or {self.forms}"
        )


_DETECTORS = Registry("detector", ENTRY_POINT_GROUP, _BUILTINS)


def register_detector(name: str, factory: Callable[..., Any], *, replace: bool = False) -> None:
    """Register ``factory`` (a detector class or a callable returning a detector) as ``name``.

    Raises
    ------
    ValueError
        If ``name`` is not an identifier-like string, ``factory`` is not callable, or the
        name is taken and ``replace`` is False.
    """
    _DETECTORS.register(name, factory, replace=replace)


def unregister_detector(name: str) -> None:
    """Remove a registered name (built-ins included); unknown names raise ValueError."""
    _DETECTORS.unregister(name)


def detector_names() -> tuple[str, ...]:
    """Registered names and installed entry-point names, sorted."""
    return _DETECTORS.names()


def resolve_detector(spec: str) -> Callable[..., Any]:
    """The factory a spec names (see the module docstring).

    Raises
    ------
    ValueError
        If the spec is not a string, names nothing known, or cannot be imported; the message
        names the spec and what is allowed.
    """
    if isinstance(spec, str) and spec.strip() in _PEERS and _DETECTORS.is_builtin(spec.strip()):
        _require_peer(spec.strip())  # one line naming the extra when its package is absent
    return _DETECTORS.resolve(spec)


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
