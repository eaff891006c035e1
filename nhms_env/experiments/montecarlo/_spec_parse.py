"""Benchmark specs built from what a user names: a registry detector, or ``--detectors`` text.

:func:`detector_spec` turns any detector the registry can build into a :class:`DetectorSpec`
(its nominal threshold from the detector's default, its grid around it), checked by building
it once (:mod:`._resolve`); :func:`parse_detectors` reads ``"NAME[@THRESHOLD],..."``, the
benchmark's own detectors first (:func:`benchmark_detectors`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..._validate import is_real
from ..scenarios import PAPER
from ._resolve import probe, resolve
from ._specs import (
    DETECTOR_ALIASES,
    GRID_FACTORS,
    DetectorSpec,
    benchmark_detectors,
    describe,
    real_value,
)

__all__ = ["default_threshold", "detector_spec", "parse_detectors", "parse_names"]


def default_threshold(spec: str | Callable[..., Any], params: Mapping[str, Any]) -> float:
    """The default value of a detector's threshold parameter (for its nominal threshold)."""
    p = probe(spec, params)
    value = getattr(p.example, p.threshold_param, None)
    if not is_real(value):
        value = None
    if value is None or not math.isfinite(value) or value <= 0:
        raise ValueError(
            f"detector {describe(spec)!r} has no positive finite default threshold "
            f"({p.threshold_param}={value!r}); give one as '{describe(spec)}@VALUE'"
        )
    return float(value)


def detector_spec(
    detector: str | Callable[..., Any],
    *,
    nominal: float | None = None,
    grid: Sequence[float] | None = None,
    params: Mapping[str, Any] | None = None,
    name: str | None = None,
    **options: Any,
) -> DetectorSpec:
    """A benchmark spec for any detector the registry can build (a third-party one too).

    Parameters
    ----------
    detector : str or callable
        Registry spec (``"package.module:Name"``, a registered or entry-point name) or factory.
    nominal : float, optional
        Nominal threshold; default: the detector's default threshold.
    grid : sequence of float, optional
        Thresholds of the sweep; default: 41 values from ``nominal / 10`` to ``10 * nominal``,
        geometrically spaced (the nominal one in the middle).
    params : mapping, optional
        Other constructor parameters.
    name : str, optional
        Name in the tables (default: the spec).
    **options
        ``reverts``, ``in_control``, ``input``, ``transform``, ``threshold_free`` of
        :class:`DetectorSpec`.
    """
    params = dict(params or {})
    if nominal is None:
        nominal = default_threshold(detector, params)
    else:
        probe(detector, params, real_value(nominal, "nominal"))
    nominal = real_value(nominal, "nominal")
    if grid is None:
        if nominal <= 0:
            raise ValueError(
                f"nominal threshold {nominal} is not positive: give the grid explicitly"
            )
        lo, hi, n = GRID_FACTORS
        grid = tuple(nominal * np.geomspace(lo, hi, n))
    spec = DetectorSpec(
        name if name is not None else describe(detector),
        detector,
        nominal,
        tuple(grid),
        params,
        **options,
    )
    resolve(spec)
    return spec


def _split(text: str | Sequence[str], what: str) -> list[str]:
    names = text.split(",") if isinstance(text, str) else list(text)
    out = []
    for n in names:
        if not isinstance(n, str) or not n.strip():
            raise ValueError(f"--{what}: empty name in {text!r}")
        out.append(n.strip())
    seen = set()
    for n in out:
        if n in seen:
            raise ValueError(f"--{what}: {n!r} is listed twice; list each one once")
        seen.add(n)
    return out


def parse_detectors(
    text: str | Sequence[str], *, window: int = PAPER.window
) -> tuple[DetectorSpec, ...]:
    """Specs from ``"NAME[@THRESHOLD],..."``.

    ``NAME`` is one of the benchmark's own detectors (:func:`benchmark_detectors`: tuned grids;
    the former names of :data:`DETECTOR_ALIASES` are accepted and become the registry's in
    the tables) or any detector spec of the registry (``package.module:Class``, a registered
    name, an entry point), whose grid is derived from its nominal threshold
    (:func:`detector_spec`). ``@THRESHOLD`` sets the nominal threshold (default: the
    built-in's, or the detector's default). Each detector may appear once.
    """
    own = {d.name: d for d in benchmark_detectors(window)}
    specs = []
    for token in _split(text, "detectors"):
        base, at, thr = token.rpartition("@") if "@" in token else (token, "", "")
        base = base.strip()
        if base in DETECTOR_ALIASES:
            base = DETECTOR_ALIASES[base]
            token = base + at + thr
        nominal = None
        if at:
            try:
                nominal = float(thr)
            except ValueError:
                raise ValueError(
                    f"--detectors: {token!r}: the threshold after '@' must be a number"
                ) from None
            if not math.isfinite(nominal):
                raise ValueError(f"--detectors: {token!r}: the threshold must be finite")
        try:
            if base in own:
                spec = own[base] if nominal is None else own[base].with_nominal(nominal)
                specs.append(replace(spec, name=token))
            else:
                specs.append(detector_spec(base, nominal=nominal, name=token))
        except ValueError as exc:
            raise ValueError(f"--detectors: {_hint(str(exc), own)}") from None
    return tuple(specs)


def _hint(msg: str, own: Mapping[str, DetectorSpec]) -> str:
    if msg.startswith("unknown detector"):
        return f"{msg}; the benchmark's own: {', '.join(own)}"
    if "cannot import module" in msg:
        return f"{msg}; is its directory on PYTHONPATH?"
    return msg


def parse_names(text: str | Sequence[str], what: str) -> list[str]:
    """Comma-separated (or listed) names, each once."""
    return _split(text, what)
