"""The defaults of the NHMS envs' arguments, written once.

The env signatures read theirs from these instances (``dt: float = NHMS_DEFAULTS.dt``),
:func:`~nhms_env.envs.active_diagnosis.build_active` fills every argument it is not given
from :data:`ACTIVE_DEFAULTS` (so the native vector env, which takes ``**kwargs``, gets the
same), and ``tests/nhms_env/envs/test_env_defaults.py`` holds every signature to them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..params import NHMSParameters
    from ..simulator import SensorNoise
    from ._pid import PIDConfig
    from .fault_sampler import FaultSampler

__all__ = [
    "ACTIVE_DEFAULTS",
    "NHMS_DEFAULTS",
    "PLANT_DEFAULTS",
    "VECTOR_DEFAULTS",
    "ActiveDefaults",
    "NHMSDefaults",
    "PlantDefaults",
]


@dataclass(frozen=True)
class PlantDefaults:
    """The nominal model and operating point every env (and :func:`design_input`) takes.

    ``params`` None: Table I with the test rig's base leakage; ``noise`` None:
    ``SensorNoise()``; ``pid`` None: open loop.
    """

    params: NHMSParameters | None = None
    dt: float = 1e-3  # s
    valve: float = 1e-4  # m
    supply: float = 80.0  # bar
    valve_range: float = 5e-5  # m
    supply_range: float = 10.0  # bar
    noise: SensorNoise | None = None
    pid: PIDConfig | bool | None = None
    plant_uncertainty: Any = None
    normalize_obs: bool = False
    num_threads: int | None = 1

    def as_dict(self) -> dict[str, Any]:
        """Every field by name (the objects themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class NHMSDefaults(PlantDefaults):
    """NHMS-v0's own arguments (``horizon`` in steps, None: never truncated)."""

    energy_weight: float = 1.0
    reward: str = "regulation"
    regulation_weight: float = 1.0
    horizon: int | None = 2000


@dataclass(frozen=True)
class ActiveDefaults(PlantDefaults):
    """NHMSActiveDiagnosis-v0's own arguments (see its docstring for their meaning)."""

    fault_sampler: FaultSampler | None = None  # None: FaultSampler()
    horizon: int = 1000  # steps
    info_weight: float = 1.0
    energy_weight: float = 0.005
    energy_budget: float | None = None
    correct_reward: float = 10.0
    temperature: float = 1.0
    confidence: float = 0.95
    min_dwell: int = 20  # samples
    prior: Mapping[str, float] | None = None
    isolator_magnitudes: Mapping[str, tuple[float, float]] | None = None
    isolator_nuisance: Mapping[str, float] | None = None
    onset_prior: float | None = None
    shaping_gamma: float | None = None


PLANT_DEFAULTS = PlantDefaults()
NHMS_DEFAULTS = NHMSDefaults()
#: The vector env keeps numba's thread count (None): it steps many plants at once.
VECTOR_DEFAULTS = replace(NHMS_DEFAULTS, num_threads=None)
ACTIVE_DEFAULTS = ActiveDefaults()
