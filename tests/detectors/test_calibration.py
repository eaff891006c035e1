"""threshold_for_arl / calibrate_arl / measure_arl0: exact where theory allows, simulated with
honest intervals elsewhere, the same on Dask as locally."""

import math
from typing import Any, cast

import numpy as np
import pytest
from scipy import stats

import detectors as d
from detectors import (
    CUSUM,
    EWMA,
    GLRCUSUM,
    AdaptiveGLRT,
    Detector,
    VarianceCUSUM,
    WindowedGLRT,
    calibrate_arl,
    cusum_arl,
    measure_arl0,
    threshold_for_arl,
)

Z999 = stats.norm.isf(0.0005)


def _log_se(lo, hi, conf=0.95):
    return (math.log(hi) - math.log(lo)) / (2 * stats.norm.isf(0.5 * (1 - conf)))


def _consistent(cal, got, z=Z999):
    """The realised ARL agrees with the target within both stated uncertainties."""
    se = math.hypot(_log_se(cal.arl0_low, cal.arl0_high), _log_se(got.ci_low, got.ci_high))
    return abs(math.log(got.arl) - math.log(cal.arl0_target)) <= z * se


def test_cusum_two_sided_465_gives_h_5():
    h = threshold_for_arl(CUSUM(k=0.5), 465)
    assert abs(h - 5.0) < 0.01
    cal = calibrate_arl(CUSUM(k=0.5), 465)
    assert cal.method == "markov-chain" and cal.threshold == h
    assert cal.apply(CUSUM(k=0.5)).h == h
    assert "markov-chain" in cal.summary() and cal.to_frame().shape[0] == 1


def test_cusum_chain_matches_published_one_sided_value():
    # one-sided k = 0.5, h = 5: 930.89 (integral-equation value; 400 states give 930.85)
    assert cusum_arl(0.5, 5.0, two_sided=False) == pytest.approx(930.89, abs=0.01)


def test_cusum_arl_large_h_is_an_answer_not_an_error():
    # an answer, not a numpy.linalg.LinAlgError
    assert math.isinf(cusum_arl(0.5, 1e6))
    assert cusum_arl(0.5, 1e6, 2.0) == pytest.approx((1e6 + 1.166) / 1.5, rel=1e-5)
    # the chain and Siegmund's approximation meet where both hold
    assert cusum_arl(0.5, 60.0, 1.5) == pytest.approx((60 + 1.166) / 1.0 - 0.5, rel=2e-3)


def test_cusum_with_standardisation_uses_it():
    # x ~ N(0, 1) fed to a CUSUM expecting mu0 = 0.2: z has mean -0.2 (shifted chain)
    det = CUSUM(k=0.5, mu0=0.2, sigma=1.0)
    h = threshold_for_arl(det, 500)
    assert cusum_arl(0.5, h, -0.2) == pytest.approx(500, rel=1e-6)


@pytest.mark.slow
def test_two_sided_combination_within_simulation_interval():
    # 1/ARL = 1/ARL+ + 1/ARL- is an approximation when h > 2k: measured within 0.2%
    det = CUSUM(k=0.5, h=5.0)
    rng = np.random.default_rng(465)
    alarms: list[int] = []
    offset = 0
    while len(alarms) < 100_000:
        x = rng.standard_normal(5_000_000)
        alarms.extend((np.asarray(det.run(x).alarms) + offset).tolist())
        offset += x.size
    rl = np.diff(np.concatenate(([-1], np.asarray(alarms[:100_000]))))
    mean, se = rl.mean(), rl.std() / math.sqrt(rl.size)
    assert abs(cusum_arl(0.5, 5.0) - mean) <= stats.norm.isf(0.005) * se + 0.002 * mean


def test_ewma_direct_calibration_holds_on_independent_runs():
    cal = calibrate_arl(EWMA(), 400, seed=1)
    assert cal.method == "direct"
    assert (
        cal.arl0_low < 400 < cal.arl0_high
        and cal.threshold_low < cal.threshold < cal.threshold_high
    )
    got = measure_arl0(cal.apply(EWMA()), seed=2, method="direct", n_runs=1500, max_samples=3e6)
    assert _consistent(cal, got)
    assert threshold_for_arl(EWMA(), 400, seed=1) == cal.threshold
    assert threshold_for_arl(EWMA(), 400, seed=2) != cal.threshold


@pytest.mark.slow
@pytest.mark.parametrize(
    ("det", "arl0"),
    [
        (EWMA(), 2e4),
        (GLRCUSUM(window=50), 2e4),
        (VarianceCUSUM(), 2e4),
        (WindowedGLRT(window=20), 1e4),
    ],
    ids=["ewma", "glr_cusum", "variance_cusum", "windowed_glrt"],
)
def test_tail_fit_extrapolation_against_direct_simulation(det, arl0):
    # the tail fit sees 75 ARL0s of threshold-free runs in 200 runs of about 0.4 ARL0 each
    # and extrapolates beyond them; direct simulation at the calibrated threshold
    # (independent seeds, 4 ARL0 per run) must agree within both stated intervals
    cal = calibrate_arl(det, arl0, seed=5, method="tail-fit", max_samples=75 * arl0)
    assert cal.method == "tail-fit" and cal.block_length > 0 and cal.run_length < arl0
    got = measure_arl0(
        cal.apply(det), seed=6, method="direct", n_runs=300, run_length=int(4 * arl0),
        max_samples=300 * 4.1 * arl0,
    )  # fmt: skip
    assert got.n_alarms > 250
    assert _consistent(cal, got), (cal.summary(), got.summary())


def test_auto_switches_to_the_tail_fit_for_long_arl0():
    cal = calibrate_arl(EWMA(), 1e5, seed=1, max_samples=2e6)
    assert cal.method == "tail-fit" and cal.samples <= 2e6
    assert cal.arl0_low < cal.arl0 < cal.arl0_high
    assert cal.plot().axes


def test_measure_arl0_tail_fit_and_never_alarming():
    got = measure_arl0(EWMA(L=4.0), seed=3, max_samples=2e6)
    assert got.method in ("tail-fit", "exponential-censored", "geometric")
    assert got.ci_low < got.arl < got.ci_high
    assert math.isinf(measure_arl0(WindowedGLRT(window=50)).arl)
    exact = measure_arl0(CUSUM(h=5.0))
    assert exact.method == "markov-chain" and exact.arl == pytest.approx(cusum_arl(0.5, 5.0))


class Shewhart(Detector):
    """A third-party detector without threshold_crossing: |x| > h."""

    threshold_param = "h"

    def __init__(self, h=3.0):
        self.h = h

    def init_state(self):
        return None

    def process(self, x, state):
        return np.abs(x), np.abs(x) > self.h


class DuckShewhart:
    """A duck-typed detector (no base class) that declares threshold_crossing."""

    threshold_param = "h"
    threshold_crossing = True

    def __init__(self, h=3.0):
        self.h = h
        self.alarm = False

    def clone(self, **changes):
        return DuckShewhart(changes.get("h", self.h))

    def reset(self):
        self.alarm = False
        return self

    def update(self, x):
        self.alarm = abs(x) > self.h
        return abs(x)

    def run(self, x):
        x = np.asarray(x, dtype=float)
        return d.DetectionResult(np.abs(x), np.abs(x) > self.h)


def _shewhart_arl(h):
    return 1.0 / (2.0 * stats.norm.sf(h))


def test_third_party_detector_by_search():
    cal = calibrate_arl(Shewhart(), 200, seed=4)
    assert cal.method == "search"
    # exact ARL of the threshold found is consistent with 200 within the run sampling error
    se = _log_se(cal.arl0_low, cal.arl0_high)
    assert abs(math.log(_shewhart_arl(cal.threshold)) - math.log(200)) <= Z999 * se


def test_duck_typed_detector_direct():
    cal = calibrate_arl(DuckShewhart(), 300, seed=4)
    assert cal.method == "direct"
    se = _log_se(cal.arl0_low, cal.arl0_high)
    assert abs(math.log(_shewhart_arl(cal.threshold)) - math.log(300)) <= Z999 * se
    assert cal.threshold_low < cal.threshold < cal.threshold_high


def test_adaptive_glrt_bound_h_is_reported():
    det = AdaptiveGLRT(window=40, delta=5.0, h=3.0, gamma0=8.0, h1=1.0)
    with pytest.raises(ValueError, match=r"h1|never exceeds"):
        calibrate_arl(det, 1e9, seed=1, max_samples=1e6)


@pytest.mark.slow
def test_dask_equals_local():
    distributed = pytest.importorskip("distributed")
    local = calibrate_arl(EWMA(), 2000, seed=7, max_samples=1e6)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):  # fmt: skip
        remote = calibrate_arl(EWMA(), 2000, seed=7, max_samples=1e6, client=client)
        measured = measure_arl0(local.apply(EWMA()), seed=8, max_samples=5e5, client=client)
    assert remote.threshold == local.threshold and remote.arl0 == local.arl0
    assert measured.arl == measure_arl0(local.apply(EWMA()), seed=8, max_samples=5e5).arl


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: threshold_for_arl(CUSUM, 500), "instance"),
        (lambda: threshold_for_arl(object(), 500), "threshold_param"),
        (lambda: threshold_for_arl(EWMA(), 1.0), "arl0"),
        (lambda: threshold_for_arl(EWMA(), cast(Any, "500")), "arl0"),
        (lambda: threshold_for_arl(EWMA(), math.inf), "arl0"),
        (lambda: threshold_for_arl(EWMA(), 500, method="magic"), "method"),
        (lambda: threshold_for_arl(EWMA(), 500, seed="a"), "seed"),
        (lambda: threshold_for_arl(EWMA(), 500, confidence=1.0), "confidence"),
        (lambda: threshold_for_arl(WindowedGLRT(window=100), 50, seed=1), "warm-up"),
        (lambda: threshold_for_arl(EWMA(), 500, n_runs=10_000, run_length=10_000), "max_samples"),
        (lambda: threshold_for_arl(Shewhart(), 1e7), "max_samples"),
        (lambda: threshold_for_arl(EWMA(), 500, method="markov-chain"), "CUSUM"),
        (lambda: measure_arl0(EWMA(), method="search"), "method"),
    ],
)
def test_bad_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_documented_cusum_threshold_is_the_computed_one() -> None:
    """The module docstring and docs/calibration.md quote the chain's h for k = 0.5, ARL0 465;
    both must say what the code computes (they once disagreed in the fourth decimal)."""
    import re
    from pathlib import Path

    import detectors.calibration as cal
    from detectors import CUSUM, calibrate_arl

    h = calibrate_arl(CUSUM(k=0.5), 465).threshold
    doc = Path(__file__).parents[2] / "docs" / "calibration.md"
    quoted = re.findall(r"ARL0 465 gives h = (\d\.\d+)", doc.read_text())
    quoted += re.findall(r"ARL0 465 gives ``h = (\d\.\d+)``", cal.__doc__ or "")
    assert len(quoted) == 2
    for q in quoted:
        assert float(q) == round(h, len(q) - 2), (q, h)
