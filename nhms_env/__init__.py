"""nhms_env: the NHMS model, simulator, faults and residual generators.

Units are the paper's hydraulic units: positions m, velocities m/s, pressures bar, valve
opening m, leakage coefficient cm^3/s/bar, flows cm^3/s, forces N, time s.

The public names are imported on first use (PEP 562), so ``import nhms_env`` loads neither
numba, pandas, scipy nor Gymnasium; the envs are registered with Gymnasium the moment
Gymnasium is imported (``nhms_env._registration``), so ``gym.make("nhms_env/NHMS-v0")``
works after ``import nhms_env`` alone.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._lazy import lazy_attributes
from ._registration import register_envs, register_when_gymnasium_loads

if TYPE_CHECKING:
    from .envs import (
        CEMResult,
        FaultIsolator,
        FaultSampler,
        NHMSActiveDiagnosisEnv,
        NHMSEnv,
        NHMSVectorEnv,
        PassivePolicy,
        PIDConfig,
        PRBSPolicy,
        SinusoidPolicy,
        optimise_cem,
        run_episode,
    )
    from .faults import ActuatorFault, Fault, FrictionFault, LeakageFault, SensorFault
    from .model import friction_steady, rhs, steady_state, valve_flow
    from .params import EXPERIMENT_BASE_LEAKAGE, PARAMETER_NAMES, NHMSParameters
    from .residuals import Residual, estimate_velocity, friction_residual, leakage_residual
    from .simulator import (
        BatchTrajectory,
        SensorNoise,
        SimulationError,
        Trajectory,
        simulate,
        simulate_batch,
        simulate_reference,
    )
    from .stepper import NHMSStepper
    from .structural import (
        CAUSALITIES,
        FAULT_LOCATIONS,
        FAULTS,
        KINDS,
        StructuralReport,
        structural_analysis,
        structural_model,
    )
    from .uncertainty import UNCERTAIN_NAMES, PlantDraw, PlantUncertainty, plant_seed

_WHERE = {
    "ActuatorFault": "faults",
    "BatchTrajectory": "simulator",
    "CAUSALITIES": "structural",
    "CEMResult": "envs",
    "EXPERIMENT_BASE_LEAKAGE": "params",
    "FAULTS": "structural",
    "FAULT_LOCATIONS": "structural",
    "Fault": "faults",
    "FaultIsolator": "envs",
    "FaultSampler": "envs",
    "FrictionFault": "faults",
    "KINDS": "structural",
    "LeakageFault": "faults",
    "NHMSActiveDiagnosisEnv": "envs",
    "NHMSEnv": "envs",
    "NHMSParameters": "params",
    "NHMSStepper": "stepper",
    "NHMSVectorEnv": "envs",
    "PARAMETER_NAMES": "params",
    "PIDConfig": "envs",
    "PRBSPolicy": "envs",
    "PassivePolicy": "envs",
    "PlantDraw": "uncertainty",
    "PlantUncertainty": "uncertainty",
    "Residual": "residuals",
    "SensorFault": "faults",
    "SensorNoise": "simulator",
    "SimulationError": "simulator",
    "SinusoidPolicy": "envs",
    "StructuralReport": "structural",
    "Trajectory": "simulator",
    "UNCERTAIN_NAMES": "uncertainty",
    "estimate_velocity": "residuals",
    "friction_residual": "residuals",
    "friction_steady": "model",
    "leakage_residual": "residuals",
    "optimise_cem": "envs",
    "plant_seed": "uncertainty",
    "rhs": "model",
    "run_episode": "envs",
    "simulate": "simulator",
    "simulate_batch": "simulator",
    "simulate_reference": "simulator",
    "steady_state": "model",
    "structural_analysis": "structural",
    "structural_model": "structural",
    "valve_flow": "model",
}

__all__ = [
    "CAUSALITIES",
    "EXPERIMENT_BASE_LEAKAGE",
    "FAULTS",
    "FAULT_LOCATIONS",
    "KINDS",
    "PARAMETER_NAMES",
    "UNCERTAIN_NAMES",
    "ActuatorFault",
    "BatchTrajectory",
    "CEMResult",
    "Fault",
    "FaultIsolator",
    "FaultSampler",
    "FrictionFault",
    "LeakageFault",
    "NHMSActiveDiagnosisEnv",
    "NHMSEnv",
    "NHMSParameters",
    "NHMSStepper",
    "NHMSVectorEnv",
    "PIDConfig",
    "PRBSPolicy",
    "PassivePolicy",
    "PlantDraw",
    "PlantUncertainty",
    "Residual",
    "SensorFault",
    "SensorNoise",
    "SimulationError",
    "SinusoidPolicy",
    "StructuralReport",
    "Trajectory",
    "estimate_velocity",
    "friction_residual",
    "friction_steady",
    "leakage_residual",
    "optimise_cem",
    "plant_seed",
    "register_envs",
    "rhs",
    "run_episode",
    "simulate",
    "simulate_batch",
    "simulate_reference",
    "steady_state",
    "structural_analysis",
    "structural_model",
    "valve_flow",
]


__getattr__, __dir__ = lazy_attributes(__name__, _WHERE, globals(), __all__)


register_when_gymnasium_loads()
