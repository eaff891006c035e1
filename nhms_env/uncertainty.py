"""Plant-model mismatch: the true plant drawn around the nominal model, seeded.

A real cylinder is never known exactly. :class:`PlantUncertainty` describes how far the true
plant may be from the nominal :class:`~nhms_env.NHMSParameters` and
:class:`~nhms_env.SensorNoise` that a diagnoser assumes: every uncertain quantity is the
nominal value times a factor

.. math:: f = (1 + o)\\,\\exp(s Z - s^2/2),\\qquad s = \\sqrt{\\ln(1 + r^2)},\\quad Z \\sim N(0, 1),

a log-normal factor with mean ``1 + o`` and relative standard deviation ``r`` (so a factor is
always positive: a drawn leakage, bulk modulus or noise level can never be negative), where
``r`` is the given relative standard deviation and ``o`` an optional fixed relative offset (a
deterministic mismatch such as "c_L 5 % high").

Names: any :data:`~nhms_env.PARAMETER_NAMES` field, ``"flow_gain"`` (the orifice flow gain
``Cd w``, applied to ``Cd``), ``"pressure_std"`` and ``"position_std"`` (the sensor noise
levels). One standard normal is drawn per name of :data:`UNCERTAIN_NAMES`, in that fixed order,
whatever is uncertain, so the draw of ``cL`` for a given seed is the same whether or not
``beta`` is uncertain too (paired comparisons across mismatch settings).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ._validate import number
from .params import PARAMETER_NAMES, NHMSParameters

__all__ = ["UNCERTAIN_NAMES", "PlantDraw", "PlantUncertainty", "plant_seed"]

#: The quantities a :class:`PlantUncertainty` can perturb, in the order they are drawn.
UNCERTAIN_NAMES: tuple[str, ...] = (*PARAMETER_NAMES, "flow_gain", "pressure_std", "position_std")
_NOISE_NAMES = ("pressure_std", "position_std")
# A spawn key entry that numpy's SeedSequence.spawn() never produces in practice (it counts
# children from 0), so the plant's stream is independent of the run's noise stream.
_PLANT_KEY = 0x504C414E


def _mapping(value: Any, what: str) -> dict[str, float]:
    if value is None:
        return {}
    if isinstance(value, str):
        out: dict[str, float] = {}
        for item in value.split(","):
            item = item.strip()
            if not item:
                continue
            name, sep, num = item.partition("=")
            if not sep:
                raise ValueError(
                    f"{what} must be NAME=VALUE pairs separated by commas "
                    f"(e.g. cL=0.1,flow_gain=0.05), got {item!r}"
                )
            try:
                out[name.strip()] = float(num)
            except ValueError:
                raise ValueError(f"{what}: {name.strip()}={num!r} is not a number") from None
        return out
    if not isinstance(value, Mapping):
        raise ValueError(f"{what} must be a mapping NAME -> value, got {type(value).__name__}")
    out = {}
    for k, v in value.items():
        if not isinstance(k, str):
            raise ValueError(f"{what}: names must be strings, got {k!r}")
        out[k] = number(f"{what}[{k!r}]", v, "a real number", lambda x: True)
    return out


def _check_names(values: Mapping[str, float], what: str) -> None:
    bad = sorted(set(values) - set(UNCERTAIN_NAMES))
    if bad:
        raise ValueError(f"{what}: unknown name(s) {bad}; allowed: {list(UNCERTAIN_NAMES)}")
    if "flow_gain" in values and "Cd" in values:
        raise ValueError(f"{what}: give flow_gain or Cd, not both (flow_gain scales Cd)")


@dataclass(frozen=True)
class PlantDraw:
    """One drawn plant.

    Attributes
    ----------
    params : NHMSParameters
        The true plant's parameters.
    pressure_std, position_std : float
        The true sensor noise levels, bar and m.
    factors : mapping str -> float
        The factor applied to each uncertain name (1.0 for the others is omitted).
    """

    params: NHMSParameters
    pressure_std: float
    position_std: float
    factors: Mapping[str, float]

    def __reduce__(self) -> tuple[Any, ...]:
        # a read-only view of the factors cannot be pickled: rebuild it from a plain dict
        args = (self.params, self.pressure_std, self.position_std, dict(self.factors))
        return (_plant_draw, args)

    def as_dict(self) -> dict[str, float]:
        """The drawn values of every uncertain name (for ``info`` and result tables)."""
        out: dict[str, float] = {}
        for name in self.factors:
            if name == "flow_gain":
                out[name] = self.params.Cd * self.params.w
            elif name in _NOISE_NAMES:
                out[name] = getattr(self, name)
            else:
                out[name] = getattr(self.params, name)
        return out


@dataclass(frozen=True)
class PlantUncertainty:
    """Relative uncertainty of the true plant around the nominal model.

    Parameters
    ----------
    std : mapping str -> float, or str
        Relative standard deviation per name (>= 0), e.g. ``{"cL": 0.1, "beta": 0.1}`` or
        ``"cL=0.1,beta=0.1"``. Names as in the module docstring.
    offset : mapping str -> float, or str
        Fixed relative offset per name (> -1), e.g. ``{"cL": 0.05}`` for a plant leaking 5 %
        more than the model; default none.

    Raises
    ------
    ValueError
        For an unknown name, a negative or non-finite standard deviation, or an offset that
        is not finite and > -1; the message names the entry.
    """

    std: Mapping[str, float] = field(default_factory=dict)
    offset: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        std = _mapping(self.std, "plant_uncertainty")
        off = _mapping(self.offset, "plant offset")
        _check_names(std, "plant_uncertainty")
        _check_names(off, "plant offset")
        for k, v in std.items():
            if not (math.isfinite(v) and 0.0 <= v <= 10.0):
                raise ValueError(
                    f"plant_uncertainty[{k!r}] must be a relative standard deviation in "
                    f"[0, 10], got {v}"
                )
        for k, v in off.items():
            if not (math.isfinite(v) and -1.0 < v <= 10.0):
                raise ValueError(f"plant offset[{k!r}] must be in (-1, 10], got {v}")
        object.__setattr__(self, "std", MappingProxyType(std))
        object.__setattr__(self, "offset", MappingProxyType(off))

    def __reduce__(self) -> tuple[Any, ...]:
        # the read-only views cannot be pickled; rebuild from plain dicts (pickle, deepcopy,
        # gym.make's copy of the env spec, subprocess vector envs)
        return (PlantUncertainty, (dict(self.std), dict(self.offset)))

    @classmethod
    def parse(cls, value: Any) -> PlantUncertainty:
        """A :class:`PlantUncertainty` from None, a mapping of standard deviations, a
        ``"NAME=VALUE,..."`` string, or an instance (returned as is)."""
        if isinstance(value, PlantUncertainty):
            return value
        return cls(std=_mapping(value, "plant_uncertainty"))

    @property
    def is_exact(self) -> bool:
        """True when the true plant is the nominal model (nothing uncertain or offset)."""
        return not any(self.std.values()) and not any(self.offset.values())

    def factors(self, rng: np.random.Generator) -> dict[str, float]:
        """Draw the multiplicative factor of every uncertain or offset name."""
        z = rng.standard_normal(len(UNCERTAIN_NAMES))
        out: dict[str, float] = {}
        for name, zi in zip(UNCERTAIN_NAMES, z, strict=True):
            r = self.std.get(name, 0.0)
            o = self.offset.get(name, 0.0)
            if r == 0.0 and o == 0.0:
                continue
            s2 = math.log1p(r * r)
            out[name] = (1.0 + o) * math.exp(math.sqrt(s2) * float(zi) - 0.5 * s2)
        return out

    def draw(
        self,
        rng: np.random.Generator,
        params: NHMSParameters,
        pressure_std: float,
        position_std: float,
    ) -> PlantDraw:
        """Draw one true plant around ``params`` and the nominal noise levels.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the draw (see :func:`plant_seed` for a per-run stream).
        params : NHMSParameters
            The nominal model.
        pressure_std, position_std : float
            Nominal sensor noise standard deviations, bar and m.

        Returns
        -------
        PlantDraw

        Raises
        ------
        ValueError
            If a drawn plant is not a valid :class:`NHMSParameters` (e.g. stiction drawn below
            Coulomb friction); the message names the draw.
        """
        f = self.factors(rng)
        changes = {
            ("Cd" if k == "flow_gain" else k): getattr(params, "Cd" if k == "flow_gain" else k) * v
            for k, v in f.items()
            if k not in _NOISE_NAMES
        }
        try:
            true = params.replace(**changes) if changes else params
        except ValueError as exc:
            raise ValueError(f"a drawn plant is not valid ({exc}); factors {f}") from None
        return PlantDraw(
            true,
            pressure_std * f.get("pressure_std", 1.0),
            position_std * f.get("position_std", 1.0),
            MappingProxyType(f),
        )


def _plant_draw(
    params: NHMSParameters, pressure_std: float, position_std: float, factors: dict[str, float]
) -> PlantDraw:
    """Unpickle a :class:`PlantDraw` (its factors as a read-only view again)."""
    return PlantDraw(params, pressure_std, position_std, MappingProxyType(factors))


def plant_seed(seed: np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of a run's plant draw, independent of the run's own (noise) stream.

    A run seeded by ``seed`` draws its noise from ``seed`` itself; its plant comes from this
    child, so the same run sees the same noise with or without plant uncertainty.
    """
    if not isinstance(seed, np.random.SeedSequence):
        raise ValueError(f"seed must be a numpy.random.SeedSequence, got {type(seed).__name__}")
    return np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, _PLANT_KEY))
