"""Change detectors on plain numpy arrays (paper Sec. IV): the mean-and-variance GLRT
with known and unknown jump time, thresholds from a false-alarm probability, the
paper's recursive cumulative GLRT with adaptive threshold and reversion, the CUSUM
family and Roberts' EWMA, one detector protocol with a conformance check, and
detection metrics.

Never imports ``nhms_env``.

The public names are imported on first use (PEP 562), so ``import detectors`` loads neither
numba, pandas nor scipy; the kernel modules' users import ``_kernels`` (numba cache
coherence) before any kernel runs.

``__all__`` holds the names most work needs (about 35). The specialist ones live in their
documented submodules, where new code should import them from:

* ``detectors.adaptive``: ``HysteresisAlarm``, ``adaptive_cusum``;
* ``detectors.arl``: ``cusum_arl``, ``arl0_for_false_alarms_per_hour``,
  ``false_alarms_per_hour``;
* ``detectors.thresholds``: ``glrt_threshold``, ``GLRTThreshold``, ``pfa_for_threshold``;
* ``detectors.calibration``: ``calibrate_arl``; ``detectors.data_calibration``: ``ARNoise``;
* ``detectors.glrt``: ``GLRTScanResult``; ``detectors.metrics``: ``arl_estimate``;
* ``detectors.registry``: ``unregister_detector``;
* ``detectors.testing``: ``CheckResult``, ``DetectorCheck``, ``DetectorCheckReport``,
  ``detector_checks``.

``detectors.<name>`` still resolves each of them (earlier code keeps working); they are just
not part of ``from detectors import *``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._calibration_result import ThresholdCalibration
    from ._check import (
        DetectorCheckError,
        check_detector,
    )
    from ._result import DetectionResult
    from .adaptive import AdaptiveGLRT
    from .arl import (
        ARLEstimate,
        arl0_samples,
        arl0_seconds,
        arl_interval,
    )
    from .base import Detector, DetectorProtocol
    from .calibration import ARLCalibration, measure_arl0, threshold_for_arl
    from .calibration_check import CalibrationCheck, check_calibration
    from .cusum import CUSUM, EWMA, GLRCUSUM, VarianceCUSUM
    from .data_calibration import DataCalibration, calibrate_threshold
    from .glrt import glrt_scan, glrt_statistic
    from .metrics import DetectionMetrics, detection_metrics, run_lengths
    from .proportion import clopper_pearson
    from .registry import (
        detector_names,
        make_detector,
        register_detector,
        resolve_detector,
    )
    from .thresholds import threshold_for_pfa
    from .windowed import FixedThresholdGLRT, WindowedGLRT

_WHERE = {
    "ThresholdCalibration": "_calibration_result",
    "ARLCalibration": "calibration",
    "ARLEstimate": "arl",
    "ARNoise": "data_calibration",
    "AdaptiveGLRT": "adaptive",
    "CUSUM": "cusum",
    "CalibrationCheck": "calibration_check",
    "CheckResult": "_check",
    "DataCalibration": "data_calibration",
    "DetectionMetrics": "metrics",
    "DetectionResult": "_result",
    "Detector": "base",
    "DetectorCheck": "_check",
    "DetectorCheckError": "_check",
    "DetectorCheckReport": "_check",
    "DetectorProtocol": "base",
    "EWMA": "cusum",
    "FixedThresholdGLRT": "windowed",
    "GLRCUSUM": "cusum",
    "GLRTScanResult": "glrt",
    "GLRTThreshold": "thresholds",
    "HysteresisAlarm": "adaptive",
    "VarianceCUSUM": "cusum",
    "WindowedGLRT": "windowed",
    "adaptive_cusum": "adaptive",
    "arl0_for_false_alarms_per_hour": "arl",
    "arl0_samples": "arl",
    "arl0_seconds": "arl",
    "arl_estimate": "metrics",
    "arl_interval": "arl",
    "calibrate_arl": "calibration",
    "calibrate_threshold": "data_calibration",
    "check_calibration": "calibration_check",
    "check_detector": "_check",
    "clopper_pearson": "proportion",
    "cusum_arl": "arl",
    "detection_metrics": "metrics",
    "detector_checks": "_check",
    "detector_names": "registry",
    "false_alarms_per_hour": "arl",
    "glrt_scan": "glrt",
    "glrt_statistic": "glrt",
    "glrt_threshold": "thresholds",
    "make_detector": "registry",
    "measure_arl0": "calibration",
    "pfa_for_threshold": "thresholds",
    "register_detector": "registry",
    "resolve_detector": "registry",
    "run_lengths": "metrics",
    "threshold_for_arl": "calibration",
    "threshold_for_pfa": "thresholds",
    "unregister_detector": "registry",
}

__all__ = [
    "CUSUM",
    "EWMA",
    "GLRCUSUM",
    "ARLCalibration",
    "ARLEstimate",
    "AdaptiveGLRT",
    "CalibrationCheck",
    "DataCalibration",
    "DetectionMetrics",
    "DetectionResult",
    "Detector",
    "DetectorCheckError",
    "DetectorProtocol",
    "FixedThresholdGLRT",
    "ThresholdCalibration",
    "VarianceCUSUM",
    "WindowedGLRT",
    "arl0_samples",
    "arl0_seconds",
    "arl_interval",
    "calibrate_threshold",
    "check_calibration",
    "check_detector",
    "clopper_pearson",
    "detection_metrics",
    "detector_names",
    "glrt_scan",
    "glrt_statistic",
    "make_detector",
    "measure_arl0",
    "register_detector",
    "resolve_detector",
    "run_lengths",
    "threshold_for_arl",
    "threshold_for_pfa",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
