""":class:`ActiveConfig`: what a policy comparison runs, its env, its seeds and its tasks."""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..._validate import positive_integer, real_number, whole_number

__all__ = ["DEFAULT_NUISANCE", "MAX_EPISODES_PER_CLASS", "ActiveConfig"]

#: The isolator's nuisance prior in every run (relative sds), as in the active benchmark:
#: the diagnoser stays the same whatever the true plant is.
DEFAULT_NUISANCE: Mapping[str, float] = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1}
#: Upper bound of ``episodes_per_class`` (the stratified seed search scans 1e5 seeds).
MAX_EPISODES_PER_CLASS = 10_000
#: Seeds of master seed ``s`` start at ``s * SEED_STRIDE`` (disjoint episode sets per seed).
SEED_STRIDE = 10**6


def _plant(value: Any) -> tuple[tuple[tuple[str, float], ...], tuple[tuple[str, float], ...]]:
    """``plant_uncertainty`` as plain (std, offset) pairs (PlantUncertainty does not pickle)."""
    from ...uncertainty import PlantUncertainty

    if value is None:
        return (), ()
    if isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, tuple) for v in value):
        value = PlantUncertainty(std=dict(value[0]), offset=dict(value[1]))  # the stored form
    pu = value if isinstance(value, PlantUncertainty) else PlantUncertainty(std=value)
    return tuple(sorted(pu.std.items())), tuple(sorted(pu.offset.items()))


@dataclass(frozen=True)
class ActiveConfig:
    """A comparison of perturbation policies at equal energy on paired stratified episodes.

    Parameters
    ----------
    policies : sequence of str
        Policy specs (:func:`nhms_env.envs.make_policy`), each once.
    energy : float
        Energy budget, mean 0.5 ||a||^2 of the normalised action per step, > 0; every
        policy runs within it (the env's rule: an overspending action is scaled down to
        what is left, then zero).
    episodes_per_class : int
        Episodes of each of the sampler's hypotheses; every policy sees the same episodes.
    plant_uncertainty : PlantUncertainty, mapping, str or None
        The true plant per episode (``"cL=0.1,flow_gain=0.05,beta=0.1,pressure_std=0.2"``
        is the benchmark's full mismatch); None: the nominal plant.
    onset : (float, float)
        Fault onset range, s (uniform on the sample grid); it must end before the episode
        (1 s at the env's defaults).
    magnitude_scale : float
        Scale of the fault magnitudes (> 0): additive kinds scale their range, the
        multiplicative ones (friction, valve gain) their deviation from 1.
    seed : int
        Master seed (>= 0); the episodes are the stratified seeds from ``seed * 10**6``.
    chunk_size : int
        Episodes per task (results do not depend on it).
    isolator_nuisance : mapping
        The isolator's nuisance prior (default :data:`DEFAULT_NUISANCE`).
    """

    policies: Sequence[str]
    energy: float
    episodes_per_class: int = 30
    plant_uncertainty: Any = None
    onset: tuple[float, float] = (0.0, 0.5)
    magnitude_scale: float = 1.0
    seed: int = 0
    chunk_size: int = 64
    isolator_nuisance: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_NUISANCE))

    def __post_init__(self) -> None:
        pols = self.policies
        if isinstance(pols, str) or not isinstance(pols, Sequence) or not pols:
            raise ValueError(f"policies must be a non-empty sequence of specs, got {pols!r}")
        specs = tuple(str(p).strip() if isinstance(p, str) else p for p in pols)
        if not all(isinstance(p, str) and p for p in specs):
            raise ValueError(f"policies must be non-empty strings, got {pols!r}")
        twice = sorted({p for p in specs if specs.count(p) > 1})
        if twice:
            raise ValueError(f"policies must each be given once; repeated: {', '.join(twice)}")
        object.__setattr__(self, "policies", specs)
        e = real_number("energy", self.energy)
        if not (e > 0 and math.isfinite(e)):  # the env refuses a zero budget
            raise ValueError(f"energy must be a finite number > 0 (mean 0.5 ||a||^2), got {e!r}")
        object.__setattr__(self, "energy", e)
        n = positive_integer("episodes_per_class", self.episodes_per_class)
        if n > MAX_EPISODES_PER_CLASS:
            raise ValueError(f"episodes_per_class must be <= {MAX_EPISODES_PER_CLASS}, got {n}")
        object.__setattr__(self, "episodes_per_class", n)
        object.__setattr__(self, "chunk_size", positive_integer("chunk_size", self.chunk_size))
        s = whole_number("seed", self.seed, "an integer in [0, 2**32)", lambda v: 0 <= v < 2**32)
        object.__setattr__(self, "seed", s)
        scale = real_number("magnitude_scale", self.magnitude_scale)
        if not (scale > 0 and math.isfinite(scale)):
            raise ValueError(f"magnitude_scale must be a positive finite number, got {scale!r}")
        object.__setattr__(self, "magnitude_scale", scale)
        try:
            lo, hi = (real_number("onset", v, "s") for v in self.onset)
        except TypeError:
            raise ValueError(
                f"onset must be a range (low, high) in s, got {self.onset!r}"
            ) from None
        if not 0 <= lo <= hi:
            raise ValueError(f"onset must satisfy 0 <= low <= high (s), got {self.onset!r}")
        end = _episode_seconds()
        if hi >= end:
            raise ValueError(
                f"onset must end before the episode does ({end:g} s), got {self.onset!r}: "
                "a fault that starts later is never seen, yet its episode is scored"
            )
        object.__setattr__(self, "onset", (lo, hi))
        object.__setattr__(self, "plant_uncertainty", _plant(self.plant_uncertainty))
        nus = {
            str(k): real_number(f"isolator_nuisance[{k!r}]", v)
            for k, v in dict(self.isolator_nuisance).items()
        }
        object.__setattr__(self, "isolator_nuisance", nus)
        self.fault_sampler()  # a magnitude scale the faults cannot take fails here

    def fault_sampler(self) -> Any:
        """The episodes' :class:`~nhms_env.FaultSampler` (onset range, scaled magnitudes)."""
        from ...envs import FaultSampler

        try:
            return FaultSampler(onset=self.onset, magnitude_scale=self.magnitude_scale)
        except ValueError as exc:
            raise ValueError(f"magnitude_scale {self.magnitude_scale:g}: {exc}") from None

    def env_kwargs(self, *, normalize_obs: bool = False) -> dict[str, Any]:
        """Arguments of the active env for every episode of this comparison."""
        from ...envs import NHMSActiveDiagnosisEnv
        from ...uncertainty import PlantUncertainty

        std, off = self.plant_uncertainty
        pu = PlantUncertainty(std=dict(std), offset=dict(off)) if (std or off) else None
        kw: dict[str, Any] = {
            "fault_sampler": self.fault_sampler(),
            "plant_uncertainty": pu,
            "isolator_nuisance": dict(self.isolator_nuisance),
            "normalize_obs": normalize_obs,
        }
        if env_enforces_budget(NHMSActiveDiagnosisEnv):
            kw["energy_budget"] = self.energy
        return kw

    def episode_seeds(self) -> list[int]:
        """The paired stratified episode seeds (``episodes_per_class`` per hypothesis)."""
        from ...envs import stratified_seeds

        return stratified_seeds(
            self.fault_sampler(), self.episodes_per_class, self.seed * SEED_STRIDE
        )

    def describe(self) -> dict[str, Any]:
        """Every setting, as JSON-safe values (the README and the checkpoint's fingerprint)."""
        std, off = self.plant_uncertainty
        return {
            "policies": list(self.policies),
            "energy": repr(self.energy),
            "episodes_per_class": self.episodes_per_class,
            "plant_uncertainty": {k: repr(v) for k, v in std},
            "plant_offset": {k: repr(v) for k, v in off},
            "onset": [repr(v) for v in self.onset],
            "magnitude_scale": repr(self.magnitude_scale),
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "isolator_nuisance": {k: repr(v) for k, v in sorted(self.isolator_nuisance.items())},
        }


def _episode_seconds() -> float:
    """Length of the env's episodes at its defaults, s (``horizon`` steps of ``dt``)."""
    from ...envs import NHMSActiveDiagnosisEnv

    p = inspect.signature(NHMSActiveDiagnosisEnv).parameters
    return float(p["horizon"].default * p["dt"].default)


def env_enforces_budget(env_class: type) -> bool:
    """Whether the active env takes ``energy_budget`` itself (else the runner applies it)."""
    return "energy_budget" in inspect.signature(env_class).parameters


def tasks(cfg: ActiveConfig, n_episodes: int) -> list[tuple[int, int, int]]:
    """``(policy index, lo, hi)``: every policy over episodes ``lo:hi`` in chunks."""
    return [
        (j, lo, min(lo + cfg.chunk_size, n_episodes))
        for j in range(len(cfg.policies))
        for lo in range(0, n_episodes, cfg.chunk_size)
    ]
