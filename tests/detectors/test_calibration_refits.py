"""calibrate_threshold's bootstrap refits for a detector with a long warm-up (issue 20).

A windowed GLRT cannot alarm before its window is full, so its tail-fit blocks are four
warm-ups long. The refits used to split a twentieth of ``max_samples`` into 100 runs, each
shorter than a block below about 2e7 samples at a 1201-sample window, and every refit failed
with "too short for a tail fit". A 201-sample window shows the same at a budget 100 times
smaller.
"""

from __future__ import annotations

import math

import numpy as np

from detectors import AdaptiveGLRT, calibrate_threshold


def test_refits_work_when_a_twentieth_of_the_budget_is_shorter_than_a_block() -> None:
    x = np.random.default_rng(1).standard_normal(3000)
    det = AdaptiveGLRT(50.0, 1e12, 30.0, 10.0, window=201, mode="growing")
    # a twentieth of 1e6 is 5e4 samples: 100 runs of 500, below the 202-sample warm-up plus
    # one 1024-sample block that a run needs before any block maximum counts
    cal = calibrate_threshold(det, x, arl0=2e5, seed=3, max_samples=1e6, n_boot=2)
    assert cal.calibration.method == "tail-fit"
    assert cal.calibration.block_length >= 4 * 201
    assert cal.bootstrap_arl0.size == 2
    assert np.all(np.isfinite(cal.bootstrap_arl0)) and np.all(cal.bootstrap_arl0 > 0)
    # the interval is the calibration's estimate shifted and widened by the refits'
    assert math.isfinite(cal.arl0_low) and math.isfinite(cal.arl0_high)
    assert cal.arl0_low < cal.arl0_high
    assert cal.arl0_low < cal.calibration.arl0_high and cal.calibration.arl0_low < cal.arl0_high
