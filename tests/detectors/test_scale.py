"""The GLRT family at any scale: every finite, non-constant input, under any a*x + b."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from detectors import AdaptiveGLRT, FixedThresholdGLRT, WindowedGLRT, glrt_scan, glrt_statistic
from detectors.testing import signals


def _step(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = 0.1 * rng.standard_normal(n)
    x[n // 2 :] += 1.0
    return x


def _close(a, b, rtol=1e-9):
    a = np.asarray(a)
    b = np.asarray(b)
    return np.all(np.abs(a - b) <= rtol * np.maximum(1.0, np.abs(b)))


def test_fixed_threshold_glrt_alarms_the_same_on_a_tiny_step():
    s = _step(600, 1)
    ref = FixedThresholdGLRT(100, window=100).run(s)
    assert ref.alarm.sum() > 50
    for a in (1e-160, 1e-300, 1e200, 2.0**-1000):
        r = FixedThresholdGLRT(100, window=100).run(a * s)
        assert np.array_equal(r.alarm, ref.alarm), a
        assert _close(r.statistic, ref.statistic)


@pytest.mark.parametrize("a", [1e-160, 1e-300, 5e-324 * 2**40, 1e153, 1e300, 1.7e308])
def test_glrt_scan_is_finite_and_scale_free_at_extreme_scales(a):
    x = _step(2000, 2)
    x /= np.max(np.abs(x))  # |x| <= 1, so a * x stays finite
    ref = glrt_scan(x)
    r = glrt_scan(a * x)
    assert np.all(np.isfinite(r.statistic))
    assert _close(r.statistic, ref.statistic) and r.best == ref.best
    assert glrt_statistic(a * x, 1000) == pytest.approx(glrt_statistic(x, 1000), rel=1e-9)
    clean = np.r_[np.zeros(1000), np.ones(1000)]
    assert glrt_scan(a * clean).max == glrt_scan(clean).max > 0


@pytest.mark.parametrize("a", [1e-300, 1e-160, 1e200, 1e300])
@pytest.mark.parametrize("mode", ["sliding", "growing"])
def test_windowed_and_adaptive_glrt_at_extreme_scales(a, mode):
    x = _step(3000, 3)
    w = WindowedGLRT(200, mode=mode).run(x).statistic
    wa = WindowedGLRT(200, mode=mode).run(a * x).statistic
    assert np.all(np.isfinite(wa)) and _close(wa, w)
    ad = AdaptiveGLRT(delta=20, h=60, gamma0=15, h1=20, window=200, mode=mode)
    g = ad.clone().run(x)
    ga = ad.clone().run(a * x)
    assert np.all(np.isfinite(ga.statistic)) and _close(ga.statistic, g.statistic, 1e-7)
    assert np.array_equal(ga.alarm, g.alarm) and g.alarm.any()


def _grid(x):
    # x on a 2**-20 grid, so that x + b and 2**k (x + b) are exact in float64
    return np.round(x * 2.0**20) / 2.0**20


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sig=signals(min_size=20, max_size=1000, level=0.0),
    k=st.integers(-990, 990),
    sign=st.sampled_from([-1.0, 1.0]),
    b_over_noise=st.floats(-1e6, 1e6),
)
def test_scan_is_bit_identical_under_powers_of_two(sig, k, sign, b_over_noise):
    # a power of two is exact, and the statistic depends only on ratios of variances:
    # the kernels' own power-of-two normalisation then gives identical bits
    x = _grid(sig.x)
    x = x + np.round(b_over_noise * float(np.std(x)) * 2.0**20) / 2.0**20
    y = sign * 2.0**k * x
    assert np.array_equal(y / (sign * 2.0**k), x)
    assert np.array_equal(glrt_scan(y).statistic, glrt_scan(x).statistic)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sig=signals(min_size=20, max_size=600, level=0.0),
    log10a=st.floats(-300, 300),
    sign=st.sampled_from([-1.0, 1.0]),
    b_over_noise=st.floats(-1e3, 1e3),
)
def test_scan_invariant_under_any_affine_map_from_1e_300_to_1e300(sig, log10a, sign, b_over_noise):
    x = sig.x
    a = sign * 10.0**log10a
    y = a * x + b_over_noise * abs(a) * float(np.std(x))
    r0, r1 = glrt_scan(x), glrt_scan(y)
    scale = max(1.0, float(np.max(np.abs(r0.statistic))))
    np.testing.assert_allclose(r1.statistic, r0.statistic, rtol=1e-9, atol=1e-9 * scale)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sig=signals(min_size=60, max_size=400, level=0.0),
    window=st.integers(8, 60),
    k=st.integers(-990, 990),
    mode=st.sampled_from(["sliding", "growing"]),
)
def test_streams_are_bit_identical_under_powers_of_two(sig, window, k, mode):
    x = _grid(sig.x)
    y = 2.0**k * x
    s0 = WindowedGLRT(window, mode=mode).run(x).statistic
    assert np.array_equal(WindowedGLRT(window, mode=mode).run(y).statistic, s0)
    ad = AdaptiveGLRT(delta=5.0, h=30.0, gamma0=5.0, h1=10.0, window=window, mode=mode)
    r0, r1 = ad.clone().run(x), ad.clone().run(y)
    assert np.array_equal(r1.statistic, r0.statistic) and np.array_equal(r1.alarm, r0.alarm)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sig=signals(min_size=60, max_size=400, level=0.0),
    window=st.integers(8, 60),
    log10a=st.floats(-300, 300),
    sign=st.sampled_from([-1.0, 1.0]),
    b_over_noise=st.floats(-1e3, 1e3),
    mode=st.sampled_from(["sliding", "growing"]),
)
def test_streams_invariant_under_any_affine_map(sig, window, log10a, sign, b_over_noise, mode):
    x = sig.x
    a = sign * 10.0**log10a
    y = a * x + b_over_noise * abs(a) * float(np.std(x))
    s0 = WindowedGLRT(window, mode=mode).run(x).statistic
    s1 = WindowedGLRT(window, mode=mode).run(y).statistic
    assert np.all(np.abs(s1 - s0) <= 1e-9 * np.maximum(1.0, np.abs(s0)))


def _multiscale(rng, n_segments, exponents):
    # segments of noise with changes, each at its own power of ten
    parts = []
    for _ in range(n_segments):
        m = int(rng.integers(30, 250))
        seg = rng.standard_normal(m)
        seg[m // 2 :] = 0.7 + 2.0 * seg[m // 2 :]
        parts.append(10.0 ** float(rng.choice(exponents)) * seg)
    return np.concatenate(parts)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("mode", ["sliding", "growing"])
def test_a_stream_moving_across_300_decades_matches_the_scan(seed, mode):
    # the stream re-bases its power-of-two scale as the data move; at every sample the
    # statistic equals glrt_scan of the same samples, which normalises each record itself
    rng = np.random.default_rng(seed)
    x = _multiscale(rng, 12, [-300, -200, -150, -20, 0, 30, 150, 250, 300])
    window = int(rng.integers(10, 90))
    r = WindowedGLRT(window, mode=mode).run(x).statistic
    assert np.all(np.isfinite(r))
    for k in range(window - 1, len(x), 3 if mode == "sliding" else 17):
        if mode == "sliding":
            ref = glrt_scan(x[k - window + 1 : k + 1]).max
        else:
            off = k + 1 - window
            ref = glrt_scan(x[: k + 1], 2 + off, window - 2 + off).max
        assert abs(r[k] - ref) <= 1e-9 * max(1.0, abs(ref)), (k, r[k], ref)


def test_zeros_then_tiny_values_then_huge_ones():
    # exact zeros carry no scale; the first nonzero sample (5e-324) sets it
    x = np.concatenate(
        [np.zeros(50), 5e-324 * np.arange(1, 61.0), 1e300 * _step(120, 5), np.zeros(40)]
    )
    for mode in ("sliding", "growing"):
        r = WindowedGLRT(30, mode=mode).run(x).statistic
        assert np.all(np.isfinite(r))
        for k in range(29, len(x)):
            off = k + 1 - 30
            rec = x[k - 29 : k + 1] if mode == "sliding" else x[: k + 1]
            lo = 2 if mode == "sliding" else 2 + off
            ref = glrt_scan(rec, lo, lo + 26).max
            assert abs(r[k] - ref) <= 1e-9 * max(1.0, abs(ref)), (mode, k)
