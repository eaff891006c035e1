"""GLRT statistic, scan and the streaming windowed GLRT."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from detectors import FixedThresholdGLRT, WindowedGLRT, glrt_scan, glrt_statistic
from detectors.testing import signals


def naive(x, n0):
    n = len(x)
    return n * np.log(x.var()) - n0 * np.log(x[:n0].var()) - (n - n0) * np.log(x[n0:].var())


def test_scan_equals_direct_formula_eq36():
    rng = np.random.default_rng(3)
    x = rng.normal(size=300)
    x[120:] = 1.0 + 2.0 * x[120:]
    r = glrt_scan(x, 5, 290)
    ref = np.array([naive(x, k) for k in range(5, 291)])
    np.testing.assert_allclose(r.statistic, ref, rtol=1e-10)
    assert r.best == int(np.argmax(ref)) + 5
    assert abs(r.best - 120) <= 5
    assert r.max == pytest.approx(ref.max(), rel=1e-12)
    assert glrt_statistic(x, 120) == pytest.approx(naive(x, 120), rel=1e-10)
    assert list(r.candidates[[0, -1]]) == [5, 290]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sig=signals(min_size=20, max_size=1500, level=0.0),
    log2a=st.integers(-10, 10),
    sign=st.sampled_from([-1.0, 1.0]),
    b_over_noise=st.floats(-1e6, 1e6),
)
def test_affine_invariance(sig, log2a, sign, b_over_noise):
    # An exact affine map (x and b on a 2**-20 grid, a a power of two), so any difference is
    # glrt_scan's own rounding: a general a*x + b far above the noise already perturbs the
    # input by eps*|b| per sample, which moves 2-sample segments by ~4e-9 relative (seen in CI).
    x = np.round(sig.x * 2.0**20) / 2.0**20
    a = sign * 2.0**log2a
    b = a * np.round(b_over_noise * float(np.std(x)) * 2.0**20) / 2.0**20
    y = a * x + b
    assert np.array_equal((y - b) / a, x)
    r0 = glrt_scan(x)
    r1 = glrt_scan(y)
    scale = max(1.0, float(np.max(np.abs(r0.statistic))))
    np.testing.assert_allclose(r1.statistic, r0.statistic, rtol=1e-9, atol=1e-9 * scale)
    assert r1.max == pytest.approx(r0.max, rel=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    sig=signals(min_size=20, max_size=400, level=0.0),
    a=st.floats(1e-3, 1e3) | st.floats(-1e3, -1e-3),
    b_over_noise=st.floats(-1e3, 1e3),
)
def test_affine_invariance_general_maps(sig, a, b_over_noise):
    # General a, b with the DC level up to 1e3 noise: input rounding stays below 1e-10.
    x = sig.x
    y = a * x + b_over_noise * abs(a) * float(np.std(x))
    r0, r1 = glrt_scan(x), glrt_scan(y)
    scale = max(1.0, float(np.max(np.abs(r0.statistic))))
    np.testing.assert_allclose(r1.statistic, r0.statistic, rtol=1e-9, atol=1e-9 * scale)


def test_constant_segments_use_the_variance_floor():
    x = np.concatenate([np.full(50, 3.0), np.random.default_rng(0).normal(size=50)])
    r = glrt_scan(x)
    assert np.all(np.isfinite(r.statistic))
    assert r.best == 50
    # a constant segment of n samples is worth n ln(1/var_floor) at most
    assert r.max < 50 * np.log(1e12) + 100
    assert glrt_scan(np.full(30, 7.5)).max == 0.0
    # a coarser floor lowers the constant segment's contribution
    assert glrt_scan(x, var_floor=1e-4).max < r.max


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([1.0, 2.0, np.nan, 4.0, 5.0],), "finite"),
        (([1.0, 2.0, np.inf, 4.0, 5.0],), "finite"),
        ((np.zeros((3, 10)),), "1-D"),
        (([1.0, 2.0, 3.0],), "at least 4"),
        ((np.arange(10.0), 1), "n0_min"),
        ((np.arange(10.0), 2, 9), "n0_max"),
        ((np.arange(10.0), 6, 5), "n0_min <= n0_max"),
        ((np.arange(10.0), 2.5), "integer"),
    ],
)
def test_scan_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        glrt_scan(*args)


def test_statistic_bad_n0():
    with pytest.raises(ValueError, match="n0"):
        glrt_statistic(np.arange(10.0), 9)
    with pytest.raises(ValueError, match="n0"):
        glrt_statistic(np.arange(10.0), 1)


@settings(max_examples=25, deadline=None)
@given(
    sig=signals(min_size=60, max_size=400),
    window=st.integers(8, 50),
    data=st.data(),
)
def test_windowed_equals_scan_of_the_window(sig, window, data):
    lo = data.draw(st.integers(2, window - 2))
    hi = data.draw(st.integers(lo, window - 2))
    x = sig.x
    for mode in ("sliding", "growing"):
        r = WindowedGLRT(window, lo, hi, mode=mode).run(x)
        assert np.all(r.statistic[: window - 1] == 0.0)
        for k in range(window - 1, len(x), max(1, len(x) // 15)):
            if mode == "sliding":
                ref = glrt_scan(x[k - window + 1 : k + 1], lo, hi)
            else:
                off = k + 1 - window
                ref = glrt_scan(x[: k + 1], lo + off, hi + off)
            scale = max(1.0, abs(ref.max))
            assert abs(r.statistic[k] - ref.max) <= 1e-9 * scale


def test_windowed_best_jump_and_memory_bound():
    rng = np.random.default_rng(5)
    x = rng.normal(size=3000)
    x[2500:] += 1.5
    d = WindowedGLRT(window=400)
    d.run(x[:2700])
    assert abs(d.best_jump - 2500) <= 10
    # state size depends on the window only: O(window) doubles, whatever the stream length
    size = d._state.nbytes
    d.run(rng.normal(size=20000))
    assert d._state.nbytes == size <= 40 * 400 * 8


def test_windowed_detects_mean_shift_of_the_paper_kind():
    # a DC level far above the noise, as for the leakage residual
    rng = np.random.default_rng(11)
    x = 5.0e3 + 0.1 * rng.normal(size=6000)
    x[4000:5000] += 0.05
    r = FixedThresholdGLRT(threshold=40.0, window=1200).run(x)
    assert not r.alarm[:4000].any()
    assert r.alarm[4000:5200].any()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"window": 3}, "window"),
        ({"window": 100, "n0_min": 1}, "n0_min"),
        ({"window": 100, "n0_max": 99}, "n0_max"),
        ({"window": 100, "mode": "expanding"}, "mode"),
        ({"window": 100, "threshold": np.nan}, "threshold"),
        ({"window": 100, "var_floor": 0.0}, "var_floor"),
    ],
)
def test_windowed_parameter_validation(kwargs, match):
    det = WindowedGLRT(**kwargs)  # the constructor only stores (scikit-learn's rule)
    with pytest.raises(ValueError, match=match):
        det.reset()
    with pytest.raises(ValueError, match=match):
        det.run(np.zeros(200))
    with pytest.raises(ValueError, match="threshold"):
        FixedThresholdGLRT(None).reset()  # type: ignore[arg-type]


def test_scan_plot_summary_and_frame():
    from matplotlib.figure import Figure

    r = glrt_scan(np.random.default_rng(0).normal(size=200))
    fig = r.plot(dt=1e-3, t0=13.1)
    assert isinstance(fig, Figure) and fig.axes and r.to_frame().shape == (197, 2)
    other = Figure()
    ax = other.add_subplot()
    assert r.plot(ax=ax) is other and ax.lines
    s = r.summary()
    assert isinstance(s, str) and f"at n0 = {r.best}" in s and "N = 200" in s


def _reference(x, k, window, lo, hi, mode):
    if mode == "sliding":
        return glrt_scan(x[k - window + 1 : k + 1], lo, hi).max
    off = k + 1 - window
    return glrt_scan(x[: k + 1], lo + off, hi + off).max


@pytest.mark.parametrize("mode", ["sliding", "growing"])
def test_windowed_no_drift_over_a_long_stream(mode):
    # 1e6 samples on a DC level 1e4 times the noise, with level and variance
    # changes along the way, fed in uneven chunks; the incremental state must not
    # drift away from a fresh glrt_scan of the same data
    rng = np.random.default_rng(21)
    n, window, lo, hi = 1_000_000, 300, 2, 298
    x = 1.0e3 + 0.1 * rng.standard_normal(n)
    x[200_000:450_000] += 0.3
    x[600_000:] = 1.0e3 + 0.25 * (x[600_000:] - 1.0e3)
    x[-400:-150] += 0.05
    det = WindowedGLRT(window, lo, hi, mode=mode)
    stats = np.concatenate(
        [det.run(c).statistic for c in np.split(x, [1, 2, 777, 100_003, 500_000, 999_990])]
    )
    for k in (window - 1, 199_999, 200_150, 450_100, 600_050, n - 300, n - 2, n - 1):
        ref = _reference(x, k, window, lo, hi, mode)
        assert abs(stats[k] - ref) <= 1e-9 * max(1.0, abs(ref)), (k, stats[k], ref)


@pytest.mark.parametrize("mode", ["sliding", "growing"])
def test_windowed_quantised_data_and_constant_runs_match_the_scan(mode):
    # ties and exactly constant segments exercise the variance floor: a
    # constant segment must give a variance below the floor, as in glrt_scan
    rng = np.random.default_rng(4)
    x = np.round(0.6 * rng.standard_normal(700))
    x[100:160] = 2.0
    x[300:303] = -1.0
    x[500:560] = 0.0
    for window, lo, hi in ((40, 2, 38), (97, 2, 95), (23, 5, 12)):
        r = WindowedGLRT(window, lo, hi, mode=mode).run(x)
        for k in range(window - 1, len(x)):
            ref = _reference(x, k, window, lo, hi, mode)
            assert abs(r.statistic[k] - ref) <= 1e-9 * max(1.0, abs(ref)), (window, k)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sig=signals(min_size=150, max_size=600, level=0.0),
    window=st.integers(8, 140),
    log2a=st.integers(-10, 10),
    sign=st.sampled_from([-1.0, 1.0]),
    b_over_noise=st.floats(-1e6, 1e6),
    mode=st.sampled_from(["sliding", "growing"]),
)
def test_windowed_affine_invariance(sig, window, log2a, sign, b_over_noise, mode):
    # x on a 2**-20 grid, a a power of two and b on the grid: a*x + b is exact
    # in float64, so any difference is the detector's own rounding. (With a
    # general a*x + b far above the noise, the rounding of the input alone moves
    # the 2-sample-segment statistics by up to ~4e-9 relative, glrt_scan alike.)
    x = np.round(sig.x * 2.0**20) / 2.0**20
    a = sign * 2.0**log2a
    b = a * np.round(b_over_noise * float(np.std(x)) * 2.0**20) / 2.0**20
    y = a * x + b
    assert np.array_equal((y - b) / a, x)
    s0 = WindowedGLRT(window, mode=mode).run(x).statistic
    s1 = WindowedGLRT(window, mode=mode).run(y).statistic
    scale = np.maximum(1.0, np.abs(s0))
    assert np.all(np.abs(s1 - s0) <= 1e-9 * scale)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sig=signals(min_size=150, max_size=500, level=1e6),
    window=st.integers(8, 140),
    mode=st.sampled_from(["sliding", "growing"]),
)
def test_windowed_equals_scan_far_above_the_noise(sig, window, mode):
    # DC levels up to 1e6 (1e5 to 1e7 times the noise): the window is compared
    # with glrt_scan of the same samples at every step
    x = sig.x
    r = WindowedGLRT(window, mode=mode).run(x).statistic
    for k in range(window - 1, len(x)):
        ref = _reference(x, k, window, 2, window - 2, mode)
        assert abs(r[k] - ref) <= 1e-9 * max(1.0, abs(ref))


@pytest.mark.parametrize("mode", ["sliding", "growing"])
@pytest.mark.parametrize("window", [5, 64, 1202])
def test_windowed_update_and_any_chunking_equal_one_run_bit_for_bit(mode, window):
    # the per-position scratch is rebuilt at every chunk start; it must
    # reproduce the incremental values exactly, at every block phase
    rng = np.random.default_rng(window)
    n = 3 * window + 157
    x = 7.0 + rng.standard_normal(n)
    x[n // 2 :] += 0.7
    det = WindowedGLRT(window, mode=mode)
    whole = det.run(x).statistic
    det.reset()
    cuts = np.sort(rng.choice(np.arange(1, n), size=25, replace=False))
    parts = np.concatenate([det.run(c).statistic for c in np.split(x, cuts)])
    np.testing.assert_array_equal(parts, whole)
    det.reset()
    tail = [det.update(v) for v in x[: window + 40]]
    np.testing.assert_array_equal(tail, whole[: window + 40])


def test_windowed_sliding_keeps_precision_after_the_level_moves_away():
    # the first sample (and the old reference) sits 1e7 noise units above the
    # later data; the sliding window must match glrt_scan of its own samples
    rng = np.random.default_rng(9)
    x = 0.1 * rng.standard_normal(3000)
    x[:50] += 1.0e6
    x[2000:] += 0.04
    w = 400
    r = WindowedGLRT(w).run(x).statistic
    for k in range(w + 50, len(x), 37):
        ref = glrt_scan(x[k - w + 1 : k + 1]).max
        assert abs(r[k] - ref) <= 1e-9 * max(1.0, abs(ref)), k
