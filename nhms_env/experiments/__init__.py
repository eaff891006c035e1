"""Experiments behind the ``nhms`` command line: the paper's reproduction, Monte Carlo
benchmarks of detectors, and users' own recordings. The CLI is a thin layer over these."""

from ._output import OutputExistsError, check_output_dir, output_dir
from .paper import MODES, CaseResult, PIDHold, analyse_residual, experiment_case, simulated_case
from .recordings import (
    COLUMNS,
    Recording,
    RecordingDetection,
    RecordingValidation,
    detect_recording,
    parse_column_map,
    read_recording,
    validate_recording,
)
from .reproduce import Reproduction, reproduce
from .scenarios import (
    BENCHMARK_SCENARIOS,
    PAPER,
    PAPER_VALUES,
    PaperCase,
    Scenario,
    benchmark_scenarios,
    paper_scenario,
    plant_parameters,
)

__all__ = [
    "BENCHMARK_SCENARIOS",
    "COLUMNS",
    "MODES",
    "PAPER",
    "PAPER_VALUES",
    "CaseResult",
    "OutputExistsError",
    "PIDHold",
    "PaperCase",
    "Recording",
    "RecordingDetection",
    "RecordingValidation",
    "Reproduction",
    "Scenario",
    "analyse_residual",
    "benchmark_scenarios",
    "check_output_dir",
    "detect_recording",
    "experiment_case",
    "output_dir",
    "paper_scenario",
    "parse_column_map",
    "plant_parameters",
    "read_recording",
    "reproduce",
    "simulated_case",
    "validate_recording",
]
