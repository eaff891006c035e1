"""Experiments behind the ``nhms`` command line: the paper's reproduction, Monte Carlo
benchmarks of detectors, and users' own recordings. The CLI is a thin layer over these.

The public names are imported on first use (PEP 562), as in :mod:`nhms_env`, so that a
submodule the CLI needs before it parses its arguments (``_output``) does not load the
paper's analysis, scipy and pandas: ``nhms --help`` and a usage error stay fast.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING, Any

from .._lazy import lazy_attributes

if TYPE_CHECKING:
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

_WHERE = {
    "BENCHMARK_SCENARIOS": "scenarios",
    "COLUMNS": "recordings",
    "CaseResult": "paper",
    "MODES": "paper",
    "OutputExistsError": "_output",
    "PAPER": "scenarios",
    "PAPER_VALUES": "scenarios",
    "PIDHold": "paper",
    "PaperCase": "scenarios",
    "Recording": "recordings",
    "RecordingDetection": "recordings",
    "RecordingValidation": "recordings",
    "Reproduction": "reproduce",
    "Scenario": "scenarios",
    "analyse_residual": "paper",
    "benchmark_scenarios": "scenarios",
    "check_output_dir": "_output",
    "detect_recording": "recordings",
    "experiment_case": "paper",
    "output_dir": "_output",
    "paper_scenario": "scenarios",
    "parse_column_map": "recordings",
    "plant_parameters": "scenarios",
    "read_recording": "recordings",
    "reproduce": "reproduce",
    "simulated_case": "paper",
    "validate_recording": "recordings",
}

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


__getattr__, __dir__ = lazy_attributes(__name__, _WHERE, globals(), __all__)


class _Package(types.ModuleType):
    """Importing the submodule ``reproduce`` binds it on the package; the public name
    ``reproduce`` is the function, as with eager imports, so that binding is skipped."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and _WHERE.get(name) == name:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
