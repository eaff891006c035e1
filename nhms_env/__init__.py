"""nhms_env: the NHMS model, simulator, faults and residual generators.

Units are the paper's hydraulic units: positions m, velocities m/s, pressures bar, valve
opening m, leakage coefficient cm^3/s/bar, flows cm^3/s, forces N, time s.
"""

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
    register_envs,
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

register_envs()
