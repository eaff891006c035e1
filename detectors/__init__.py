"""Change detectors on plain numpy arrays (paper Sec. IV): the mean-and-variance GLRT
with known and unknown jump time, thresholds from a false-alarm probability, the
paper's recursive cumulative GLRT with adaptive threshold and reversion, the CUSUM
family and Roberts' EWMA, one detector protocol with a conformance check, and
detection metrics.

Never imports ``nhms_env``.
"""

from ._check import DetectorCheckError, check_detector
from ._result import DetectionResult
from .adaptive import AdaptiveGLRT, HysteresisAlarm, adaptive_cusum
from .arl import cusum_arl
from .base import Detector
from .cusum import CUSUM, EWMA, GLRCUSUM, VarianceCUSUM
from .glrt import GLRTScanResult, glrt_scan, glrt_statistic
from .metrics import DetectionMetrics, arl_estimate, detection_metrics, run_lengths
from .thresholds import pfa_for_threshold, threshold_for_pfa
from .windowed import FixedThresholdGLRT, WindowedGLRT

__all__ = [
    "CUSUM",
    "EWMA",
    "GLRCUSUM",
    "AdaptiveGLRT",
    "DetectionMetrics",
    "DetectionResult",
    "Detector",
    "DetectorCheckError",
    "FixedThresholdGLRT",
    "GLRTScanResult",
    "HysteresisAlarm",
    "VarianceCUSUM",
    "WindowedGLRT",
    "adaptive_cusum",
    "arl_estimate",
    "check_detector",
    "cusum_arl",
    "detection_metrics",
    "glrt_scan",
    "glrt_statistic",
    "pfa_for_threshold",
    "run_lengths",
    "threshold_for_pfa",
]
