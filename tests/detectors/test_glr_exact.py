"""GLRCUSUM(window=None): the exact GLR over every change time since the restart."""

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from detectors import GLRCUSUM, make_detector, measure_arl0, threshold_for_arl
from detectors._glr_hull import FULL_SCAN, HULL_CAP


def brute_force(x, alarm, mu0=0.0, sigma=1.0):
    """max over tau of (S_n - S_tau)^2 / (2 (n - tau)), restarting after each given alarm."""
    z = (np.asarray(x, float) - mu0) / sigma
    out = np.empty(z.size)
    start = 0
    for k in range(z.size):
        seg = z[start : k + 1]
        tail = np.cumsum(seg[::-1])  # sums over the last 1, 2, ... samples
        out[k] = np.max(tail * tail / (2.0 * np.arange(1, seg.size + 1)))
        if alarm[k]:
            start = k + 1
    return out


_finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.lists(_finite, min_size=1, max_size=250),
    h=st.one_of(st.just(math.inf), st.floats(0.5, 50.0)),
    mu0=st.floats(-10.0, 10.0),
    sigma=st.floats(0.1, 100.0),
    drift=st.floats(-0.5, 0.5),
)
def test_equals_brute_force_over_all_change_times(x, h, mu0, sigma, drift):
    x = np.asarray(x) + drift * np.arange(len(x))  # drifts grow the hulls
    r = GLRCUSUM(window=None, h=h, mu0=mu0, sigma=sigma).run(x)
    # restarts where the detector alarmed; the alarm is exactly stat > h
    assert np.array_equal(r.alarm, r.statistic > h)
    ref = brute_force(x, r.alarm, mu0, sigma)
    np.testing.assert_allclose(r.statistic, ref, rtol=1e-8, atol=1e-300)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(60, 500),
    slope=st.floats(1e-3, 1.0),
    noise=st.floats(0.0, 0.05),
    sign=st.sampled_from([-1.0, 1.0]),
    h=st.one_of(st.just(math.inf), st.floats(50.0, 5e3)),
    seed=st.integers(0, 2**32 - 1),
)
def test_large_hulls_use_the_pruned_scan_and_equal_brute_force(n, slope, noise, sign, h, seed):
    # a drifting mean with little noise puts most points on one hull, beyond FULL_SCAN
    # vertices, where the scan with its two stopping rules runs instead of the full loop
    rng = np.random.default_rng(seed)
    x = sign * slope * np.arange(n) * (1.0 + noise * rng.standard_normal(n))
    det = GLRCUSUM(window=None, h=h)
    r = det.run(x)
    ref = brute_force(x, r.alarm)
    np.testing.assert_allclose(r.statistic, ref, rtol=1e-8, atol=1e-300)


def test_pruned_scan_is_exercised():
    x = 0.01 * np.arange(400) * (1.0 + 0.01 * np.random.default_rng(2).standard_normal(400))
    det = GLRCUSUM(window=None, h=math.inf)
    r = det.run(x)
    assert det.hull_peak > FULL_SCAN
    np.testing.assert_allclose(r.statistic, brute_force(x, r.alarm), rtol=1e-8)


@settings(max_examples=25, deadline=None)
@given(
    x=st.lists(_finite, min_size=1, max_size=300),
    h=st.floats(0.5, 30.0),
    data=st.data(),
)
def test_update_equals_run_equals_chunked_run_bit_for_bit(x, h, data):
    x = np.asarray(x) / 100.0
    cuts = sorted(set(data.draw(st.lists(st.integers(1, max(1, x.size - 1)), max_size=6))))
    det = GLRCUSUM(window=None, h=h)
    whole = det.clone().run(x)
    d = det.clone()
    parts = [d.run(c) for c in np.split(x, cuts) if c.size]
    assert np.array_equal(np.concatenate([p.statistic for p in parts]), whole.statistic)
    u = det.clone()
    stat = np.array([u.update(v) for v in x])
    assert np.array_equal(stat, whole.statistic)
    assert u.alarm == bool(whole.alarm[-1])
    # and the windowed kernel with a window longer than the stream is the same statistic
    w = GLRCUSUM(window=x.size, h=h).run(x)
    assert np.array_equal(w.alarm, whole.alarm)
    np.testing.assert_allclose(w.statistic, whole.statistic, rtol=1e-8, atol=1e-300)


def test_equals_changepoint_online_focus():
    cpo = pytest.importorskip("changepoint_online")
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.normal(size=3000), 0.3 + rng.normal(size=1000)])
    focus = cpo.Focus(cpo.Gaussian(loc=0.0), side="both")
    ref = np.empty(x.size)
    for i, v in enumerate(x):
        focus.update(v)
        ref[i] = focus.statistic()
    ours = GLRCUSUM(window=None, h=math.inf).run(x).statistic
    np.testing.assert_allclose(ours, ref, rtol=1e-8)
    assert ours[-1] > 20  # the change was there to see


def test_restart_after_alarm_empties_the_hulls():
    det = GLRCUSUM(window=None, h=5.0)
    det.run(np.r_[np.zeros(50), np.full(20, 3.0)])
    assert det.hull_peak > 1
    x = np.full(5, 3.0)
    stat = [det.update(v) for v in x]
    # an alarm restarts: the next sample is a fresh one-sample segment, 3**2 / 2
    det.reset()
    r = det.run(np.array([0.0, 4.0, 3.0]))
    assert r.alarm.tolist() == [False, True, False] and r.statistic[2] == 4.5
    assert det.hull_size == (2, 2)
    assert all(s >= 0 for s in stat)


def test_hull_stays_small_on_a_long_null_stream():
    # 1e7 samples without an alarm (h = inf, no restart): the vertices of the convex minorant
    # of a random walk are distributed as 1 + the cycles of a random permutation of n (mean
    # H_n + 1 = 17.7 at 1e7); a Chernoff bound gives P(> 60 at any n <= 1e7) < 1e-7
    det = GLRCUSUM(window=None, h=math.inf)
    rng = np.random.default_rng(11)
    for _ in range(10):
        det.run(rng.standard_normal(1_000_000))
    assert det.hull_peak <= 60 and det.hull_truncations == 0
    assert max(det.hull_size) <= det.hull_peak


@pytest.mark.slow
def test_mean_hull_size_matches_the_permutation_cycle_law():
    # E[#vertices of the lower hull of S_0..S_{n-1}] = 1 + H_{n-1}; sd of one run is
    # sqrt(H - pi^2/6) ~ 3.2 at n = 1e5: the mean of 200 runs within 4 standard errors
    n, runs = 100_000, 200
    rng = np.random.default_rng(5)
    sizes: list[int] = []
    for _ in range(runs):
        det = GLRCUSUM(window=None, h=math.inf)
        det.run(rng.standard_normal(n))
        sizes.extend(det.hull_size)
    harmonic = float(np.sum(1.0 / np.arange(1, n)))
    sd = math.sqrt(harmonic - math.pi**2 / 6)
    assert abs(np.mean(sizes) - (1.0 + harmonic)) < 4 * sd / math.sqrt(len(sizes))


def test_monotone_worst_case_is_capped_and_exact_after_the_cut():
    # a ramp puts every point on the lower hull (exact in binary: integer multiples of 2^-10)
    n = 3 * HULL_CAP
    x = np.arange(n) * 2.0**-10
    det = GLRCUSUM(window=None, h=math.inf)
    # (not at a sample whose push dropped vertices: its evaluation saw the hull before the drop)
    checkpoints = (HULL_CAP - 1, HULL_CAP + 7, 2 * HULL_CAP + 100, n - 5)
    got = {}
    start = 0
    for c in checkpoints:
        r = det.run(x[start : c + 1])
        start = c + 1
        nlo, _ = det.hull_size
        assert nlo <= HULL_CAP
        got[c] = (r.statistic[-1], nlo)
    assert det.hull_truncations >= 1
    assert det.hull_peak == HULL_CAP
    for c, (stat, nlo) in list(got.items())[1:]:
        # after sample c the lower hull holds the change times c + 2 - nlo .. c + 1 (the
        # last one pushed after the evaluation): the statistic was the exact GLR over the
        # segments of the last 1 .. nlo - 1 samples
        seg = x[c + 2 - nlo : c + 1]
        tail = np.cumsum(seg[::-1])
        ref = np.max(tail**2 / (2.0 * np.arange(1, nlo)))
        assert stat == pytest.approx(ref, rel=1e-9)
        full = brute_force(x[: c + 1], np.zeros(c + 1, bool))[-1]
        assert stat <= full  # a lower bound, strict once the best change time was dropped
    assert stat < full
    # the first drop came after sample HULL_CAP - 1, evaluated over every change time
    full = brute_force(x[:HULL_CAP], np.zeros(HULL_CAP, bool))[-1]
    assert got[HULL_CAP - 1][0] == pytest.approx(full, rel=1e-9)


def test_rejected_samples_leave_the_state():
    det = GLRCUSUM(window=None, h=8.0, sigma=1e-160)
    det.run(np.zeros(10))
    before = (det.hull_size, det.hull_peak)
    for bad, match in ((math.nan, "finite"), (math.inf, "finite"), (1.0, "standard deviations")):
        with pytest.raises(ValueError, match=match):
            det.update(bad)
    assert (det.hull_size, det.hull_peak) == before
    assert det.update(0.0) == 0.0


def test_window_none_through_the_registry_and_calibration():
    det = make_detector("glr_cusum", window=None, h=6.0)
    assert det.get_params()["window"] is None
    assert make_detector("glr_cusum_exact").get_params()["window"] is None
    h = threshold_for_arl(GLRCUSUM(window=None), 400, seed=1, max_samples=4e5)
    # at least the windowed rule's threshold: more change times, larger statistic
    h_win = threshold_for_arl(GLRCUSUM(window=20), 400, seed=1, max_samples=4e5)
    assert h > h_win > 0
    got = measure_arl0(GLRCUSUM(window=None, h=h), seed=2, max_samples=4e5)
    assert got.ci_low < 400 * 1.3 and got.ci_high > 400 / 1.3


@pytest.mark.slow
def test_nhms_benchmark_calibrates_the_exact_glr(nhms, tmp_path):
    # through the real entry point: the registry name, the sweep and --arl0's calibration
    import pandas as pd

    out = tmp_path / "b"
    run = nhms(
        "benchmark", "--out", str(out), "--runs", "2", "--workers", "1", "--quiet",
        "--scenarios", "leak_step_0.2", "--detectors", "glr_cusum,glr_cusum_exact",
        "--valve", "2e-4", "--arl0", "5", "--arl0-samples", "1000000",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    eq = pd.read_csv(out / "equal_arl.csv").set_index(["scenario", "detector"])
    row: Any = eq.loc[("leak_step_0.2", "glr_cusum_exact")]
    assert row["threshold_param"] == "h" and row["threshold"] > 0
    assert row["arl0_low_s"] < 5.0 * 1.5 and row["arl0_high_s"] > 5.0 / 1.5
    assert row["detection_probability"] == 1.0


def test_nhms_benchmark_refuses_a_bad_window_in_one_line(nhms, tmp_path):
    out = tmp_path / "b"
    run = nhms(
        "benchmark", "--out", str(out), "--runs", "2", "--quiet",
        "--detectors", "tests.detectors.test_glr_exact:_bad_window_glr",
    )  # fmt: skip
    assert run.returncode == 2 and "window" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr
    assert not out.exists()


def _bad_window_glr(**params):
    return GLRCUSUM(window=0, **params)


@settings(max_examples=30, deadline=None)
@given(
    x=st.lists(_finite, min_size=1, max_size=200),
    window=st.integers(1, 50),
    scale=st.sampled_from([2.0**-20, 1.0, 2.0**30]),
)
def test_more_change_times_never_lower_the_statistic_and_scale_is_exact(x, window, scale):
    # before the first alarm the windowed statistic maximises over a subset of the change
    # times; with x, mu0 and sigma scaled by a power of two the statistic is bit for bit equal
    arr = np.asarray(x) / 10.0
    full = GLRCUSUM(window=None, h=math.inf).run(arr).statistic
    win = GLRCUSUM(window=window, h=math.inf).run(arr).statistic
    assert np.all(win <= full * (1 + 1e-12))
    scaled = GLRCUSUM(window=None, h=math.inf, mu0=0.0, sigma=scale).run(arr * scale)
    assert np.array_equal(scaled.statistic, full)
