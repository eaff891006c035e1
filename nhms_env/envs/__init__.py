"""Gymnasium environments of the NHMS: the plant, active diagnosis, their native vector envs.

``register_envs()`` (run when Gymnasium is imported, arranged by ``import nhms_env``)
registers ``nhms_env/NHMS-v0`` and ``nhms_env/NHMSActiveDiagnosis-v0``, each with a native
vector entry point, with string entry points, so nothing heavy is imported until an env is
made. The diagnoser (:class:`FaultIsolator`, batched :class:`BatchFaultIsolator`), the
batched evaluation (:func:`run_episodes`), the stop-rule and belief calibration
(:func:`choose_stop_rule`, :func:`fit_belief_map`, :func:`reliability`), the policies,
their registry (:func:`make_policy`) and the input design are re-exported here; the SB3
adapter lives in :mod:`nhms_env.envs.sb3` (optional extra ``nhms[rl]``).
"""

from __future__ import annotations

from .._registration import ENV_IDS, register_envs  # noqa: F401  (ENV_IDS: importable here)
from ._pid import PIDConfig
from .active_diagnosis import NHMSActiveDiagnosisEnv
from .active_vector import NHMSActiveDiagnosisVectorEnv
from .adaptive import AdaptiveDesignPolicy
from .batch_isolator import DEFAULT_NUISANCE, BatchFaultIsolator
from .belief_calibration import BeliefCalibration as BeliefCalibration  # earlier name
from .belief_calibration import BeliefMap, Reliability, fit_belief_map, reliability
from .belief_calibration import calibrate_belief as calibrate_belief  # earlier name
from .design import (
    CEMEnergyResult,
    DesignResult,
    design_input,
    optimise_cem_energy,
    sinusoid_at,
)
from .evaluation import EpisodeBatch, PolicyError, run_episodes
from .fault_sampler import DEFAULT_MAGNITUDES, FAULT_KINDS, HYPOTHESES, FaultSampler, make_fault
from .isolation_stop import DecisionTrace, StopRule, choose_stop_rule, record_decisions
from .isolation_stop import IsolationCalibration as IsolationCalibration  # earlier name
from .isolation_stop import calibrate_isolation as calibrate_isolation  # earlier name
from .isolator import FaultIsolator
from .nhms import NHMSEnv
from .policies import (
    CEMResult,
    GaussianPolicy,
    PassivePolicy,
    Policy,
    PRBSPolicy,
    SinusoidPolicy,
    optimise_cem,
    run_episode,
    stratified_seeds,
    training_seeds,
)
from .policy_registry import (
    POLICY_ENTRY_POINT_GROUP,
    make_policy,
    policy_names,
    register_policy,
    resolve_policy,
    unregister_policy,
)
from .pulsed import PulsedPRBSPolicy, pulsed_at
from .vector import NHMSVectorEnv

__all__ = [
    "DEFAULT_MAGNITUDES",
    "DEFAULT_NUISANCE",
    "FAULT_KINDS",
    "HYPOTHESES",
    "POLICY_ENTRY_POINT_GROUP",
    "AdaptiveDesignPolicy",
    "BatchFaultIsolator",
    "BeliefMap",
    "CEMEnergyResult",
    "CEMResult",
    "DecisionTrace",
    "DesignResult",
    "EpisodeBatch",
    "FaultIsolator",
    "FaultSampler",
    "GaussianPolicy",
    "NHMSActiveDiagnosisEnv",
    "NHMSActiveDiagnosisVectorEnv",
    "NHMSEnv",
    "NHMSVectorEnv",
    "PIDConfig",
    "PRBSPolicy",
    "PassivePolicy",
    "Policy",
    "PolicyError",
    "PulsedPRBSPolicy",
    "Reliability",
    "SinusoidPolicy",
    "StopRule",
    "choose_stop_rule",
    "design_input",
    "fit_belief_map",
    "make_fault",
    "make_policy",
    "optimise_cem",
    "optimise_cem_energy",
    "policy_names",
    "pulsed_at",
    "record_decisions",
    "register_envs",
    "register_policy",
    "reliability",
    "resolve_policy",
    "run_episode",
    "run_episodes",
    "sinusoid_at",
    "stratified_seeds",
    "training_seeds",
    "unregister_policy",
]
