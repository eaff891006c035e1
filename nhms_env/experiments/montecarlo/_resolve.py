"""Turn a detector spec into a factory and what the benchmark needs to know about it.

Everything goes through the detector registry and the public detector contract:
``threshold_param`` (which constructor parameter is the threshold), ``threshold_crossing``
(one pass at threshold ``inf`` gives every threshold's first alarm), ``restarts`` (the alarm
is an event rather than a level) and ``get_params`` (which parameters it takes).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from ._specs import DetectorSpec, describe

__all__ = ["Resolved", "probe", "resolve", "resolve_all"]


@dataclass(frozen=True)
class Resolved:
    """A spec's factory and the contract attributes of the detector it builds."""

    factory: Callable[..., Any]
    threshold_param: str
    threshold_crossing: bool
    restarts: bool
    in_control: str
    example: Any

    def reverts_of(self, spec: DetectorSpec) -> bool:
        """Whether ``spec``'s reversion is measured (default: its alarm is a level)."""
        return (not self.restarts) if spec.reverts is None else bool(spec.reverts)

    def build(self, spec: DetectorSpec, threshold: float, mu: float, sigma: float) -> Any:
        """A fresh detector of ``spec`` at ``threshold`` (and the run's mu0/sigma if taken)."""
        params = dict(spec.params)
        params[self.threshold_param] = threshold
        if self.in_control == "params":
            params["mu0"] = mu
            params["sigma"] = sigma
        try:
            return self.factory(**params)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"detector {spec.name!r} rejects {self.threshold_param}={threshold!r}"
                f"{' with mu0/sigma' if self.in_control == 'params' else ''}: {exc}"
            ) from None


def _factory(detector: str | Callable[..., Any]) -> Callable[..., Any]:
    from detectors import resolve_detector

    return resolve_detector(detector) if isinstance(detector, str) else detector


def _param_names(example: Any, factory: Callable[..., Any]) -> set[str]:
    get = getattr(example, "get_params", None)
    if callable(get):
        try:
            return set(get())
        except Exception:  # a duck-typed get_params may do anything; fall back to the signature
            pass
    try:
        return set(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        return set()


@dataclass(frozen=True)
class _Probe:
    factory: Callable[..., Any]
    example: Any
    threshold_param: str


def probe(
    detector: str | Callable[..., Any],
    params: Mapping[str, Any],
    threshold: float | None = None,
) -> _Probe:
    """Build the detector once and read its contract attributes.

    It is built with its default threshold, or with ``threshold`` when the factory declares
    its ``threshold_param`` (a detector class whose threshold has no default).

    Raises
    ------
    ValueError
        If the spec names nothing, the factory rejects ``params``, the result is not a
        detector, or it names no threshold parameter.
    """
    from detectors import DetectorProtocol

    factory = _factory(detector)
    what = describe(detector)
    declared = getattr(factory, "threshold_param", None)
    if threshold is not None and isinstance(declared, str) and declared:
        params = {**params, declared: threshold}
    try:
        example = factory(**params)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"detector {what!r} cannot be built from {dict(params)}: {exc}") from None
    if isinstance(example, type) or not isinstance(example, DetectorProtocol):
        raise ValueError(
            f"detector {what!r} built a {type(example).__name__}, which lacks the detector "
            "protocol (update, alarm, reset, run)"
        )
    tp = getattr(example, "threshold_param", None)
    if not isinstance(tp, str) or not tp:
        raise ValueError(
            f"detector {what!r} names no threshold parameter: the benchmark sweeps a "
            "threshold, so set the class attribute threshold_param to its name"
        )
    return _Probe(factory, example, tp)


def resolve(spec: DetectorSpec) -> Resolved:
    """Everything the chunk runner needs to build and score ``spec``'s detector.

    Raises
    ------
    ValueError
        As :func:`probe`; also if a detector claiming ``threshold_crossing`` rejects an
        infinite threshold, or ``in_control="params"`` is asked of a detector that has no
        ``mu0`` and ``sigma`` parameters.
    """
    p = probe(spec.detector, spec.params, spec.nominal)
    crossing = bool(getattr(p.example, "threshold_crossing", False))
    restarts = bool(getattr(p.example, "restarts", False))
    names = _param_names(p.example, p.factory)
    mode = spec.in_control
    if mode == "auto":
        if spec.input is not None:
            mode = "raw"
        else:
            mode = "params" if {"mu0", "sigma"} <= names else "standardise"
    if mode == "params" and not {"mu0", "sigma"} <= names:
        raise ValueError(
            f"detector {spec.name!r}: in_control='params' needs mu0 and sigma parameters"
        )
    if spec.input is not None:
        inp = resolve(spec.input)
        if not (inp.threshold_crossing or spec.input.threshold_free):
            raise ValueError(
                f"detector {spec.name!r}: its input {spec.input.name!r} has no "
                "threshold-independent statistic (threshold_crossing or threshold_free)"
            )
    res = Resolved(
        p.factory,
        p.threshold_param,
        crossing,
        restarts,
        mode,
        p.example,
    )
    if crossing and not spec.threshold_free:
        res.build(spec, math.inf, 0.0, 1.0)
    return res


def resolve_all(specs: tuple[DetectorSpec, ...]) -> dict[Any, Resolved]:
    """:func:`resolve` for ``specs`` and every spec they read their input from, by identity."""
    out: dict[Any, Resolved] = {}
    todo = list(specs)
    while todo:
        spec = todo.pop()
        if spec.identity() not in out:
            out[spec.identity()] = resolve(spec)
        if spec.input is not None:
            todo.append(spec.input)
    return out
