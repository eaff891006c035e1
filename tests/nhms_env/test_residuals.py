"""Residual generators: leakage (Eq. 28/29) and friction (Eq. 20 with docs/MODEL.md#eq18-sigma0)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhms_env import (
    ActuatorFault,
    FrictionFault,
    LeakageFault,
    NHMSParameters,
    SensorFault,
    SensorNoise,
    estimate_velocity,
    friction_residual,
    friction_steady,
    leakage_residual,
    simulate,
    steady_state,
)

BASE = NHMSParameters.with_base_leakage()
NOISE = SensorNoise()
SIGMA = 0.0963  # bar
Z = 3.29  # two-sided 99.9% normal quantile


def residual_std(xv: float, d: float, cL: float) -> float:
    """Eq. (30): std of the linearised residual, cm^3/s, at p - pL = d."""
    return (BASE.flow_gain * xv / (2 * math.sqrt(d)) + cL) * SIGMA


def test_leakage_residual_is_zero_mean_without_fault() -> None:
    n = 10000
    xv = 2e-4
    tr = simulate(n * 1e-3, valve=xv, params=BASE, seed=21)
    d = 80 - steady_state(xv, 80, BASE)[2]
    s = residual_std(xv, d, BASE.cL)
    lin = leakage_residual(tr.y2, tr.u1, tr.u2, BASE, linearized=True)
    exact = leakage_residual(tr.y2, tr.u1, tr.u2, BASE)
    assert lin.valid.all() and exact.valid.all()
    assert abs(lin.values.std(ddof=1) / s - 1) <= Z / math.sqrt(2 * (n - 1))
    assert abs(lin.values.mean()) <= Z * s / math.sqrt(n)
    # Eq. (28) is concave in the noise: E[sqrt(d - w)] ~ sqrt(d) - sigma^2 / (8 d^1.5).
    bias = -BASE.flow_gain * xv * SIGMA**2 / (8 * d**1.5)
    assert abs(exact.values.mean() - bias) <= Z * s / math.sqrt(n) + abs(bias) * 0.5
    # Noise-free, the residual of the nominal plant vanishes.
    quiet = simulate(0.1, valve=xv, params=BASE, noise=None)
    assert np.abs(leakage_residual(quiet.y2, xv, 80.0, BASE).values).max() <= 1e-9


def test_wrong_nominal_leakage_gives_a_dc_level() -> None:
    # The plant leaks 0.19 but the residual assumes Table I's 0: r = 0.19 pL
    # (docs/MODEL.md#base-leakage).
    tr = simulate(0.2, valve=2e-4, params=BASE, noise=None)
    r = leakage_residual(tr.y2, tr.u1, tr.u2, NHMSParameters())
    np.testing.assert_allclose(r.values, 0.19 * tr.pL, rtol=1e-9)


def test_leakage_step_shifts_the_mean_by_delta_cL_pL() -> None:
    xv, dcl = 2e-4, 0.1
    f = LeakageFault(1.0, dcl)
    quiet = simulate(14.0, valve=xv, params=BASE, faults=[f], noise=None)
    noisy = simulate(14.0, valve=xv, params=BASE, faults=[f], seed=5)
    pl_fault = steady_state(xv, 80, BASE.replace(cL=BASE.cL + dcl))[2]
    settled = quiet.t >= 11.0  # measured 2% settling time after the step: 8.7 s at 2e-4 m
    rq = leakage_residual(quiet.y2, xv, 80.0, BASE).values
    # In steady state exactly dcl * pL (flow balance of the faulty plant, nominal residual).
    np.testing.assert_allclose(rq[settled], dcl * pl_fault, rtol=0.01)
    assert abs(rq[quiet.t < 1.0]).max() <= 1e-9
    rn = leakage_residual(noisy.y2, xv, 80.0, BASE, linearized=True, operating_pressure=pl_fault)
    m = int(settled.sum())
    s = residual_std(xv, 80 - pl_fault, BASE.cL)
    assert abs(rn.values[settled].mean() - dcl * pl_fault) <= Z * s / math.sqrt(m) + 0.01 * 7.5


def test_samples_at_or_above_supply_are_flagged_not_nan() -> None:
    y2 = np.array([79.0, 79.9, 80.0, 80.5, 81.0, 79.99])
    r = leakage_residual(y2, 2e-4, 80.0, BASE)
    assert np.isfinite(r.values).all()
    np.testing.assert_array_equal(r.valid, [True, False, False, False, False, False])
    assert r.invalid_reason[2] == r.invalid_reason[3] == "y2 >= p (no forward orifice flow)"
    assert "max_ratio" in r.invalid_reason[1]
    np.testing.assert_allclose(r.validity_ratio[:2], [SIGMA / 1.0, SIGMA / 0.1])
    assert np.isinf(r.validity_ratio[2:5]).all()
    # Reversed flow above p: the orifice formula with sign(dp) sqrt(|dp|)
    # (docs/MODEL.md#orifice-sign).
    kq = BASE.flow_gain
    assert r.values[4] == pytest.approx(-kq * 2e-4 * 1.0 - 0.19 * 81.0)
    assert r.valid_fraction == pytest.approx(1 / 6)
    closed = leakage_residual(np.array([0.1, 0.2]), 0.0, 80.0, BASE)
    assert not closed.valid.any() and "valve closed" in closed.invalid_reason[0]
    df = r.to_frame()
    assert list(df.columns) == ["value", "valid", "validity_ratio", "invalid_reason"]


def test_validity_ratio_at_the_wide_open_valve() -> None:
    # docs/MODEL.md#validity-ratio: at 1e-3 m, p - pL = 0.1 bar ~ sigma; most samples flagged.
    tr = simulate(2.0, valve=1e-3, params=BASE, seed=2)
    r = leakage_residual(tr.y2, tr.u1, tr.u2, BASE)
    assert np.median(r.validity_ratio[np.isfinite(r.validity_ratio)]) > 0.3
    assert r.valid_fraction < 0.5
    # Probability that y2 >= p is Phi(-d / sigma) with d = p - pL: check with a 99.9% interval.
    from scipy.stats import norm

    d = 80 - tr.pL.mean()
    q = norm.cdf(-d / SIGMA)
    n = tr.t.size
    above = float((tr.y2 >= 80).mean())
    assert abs(above - q) <= Z * math.sqrt(q * (1 - q) / n)


def test_linearized_close_to_exact_when_noise_is_small() -> None:
    tr = simulate(2.0, valve=1e-4, params=BASE, seed=3)  # sigma / (p - pL) = 0.012
    exact = leakage_residual(tr.y2, tr.u1, tr.u2, BASE).values
    lin = leakage_residual(tr.y2, tr.u1, tr.u2, BASE, linearized=True).values
    d = 80 - np.median(tr.y2)
    # Second-order Taylor term kq x_v w^2 / (8 d^1.5), w up to ~5 sigma.
    bound = BASE.flow_gain * 1e-4 * (5 * SIGMA) ** 2 / (8 * d**1.5)
    assert np.abs(exact - lin).max() <= bound
    assert np.abs(exact - lin).max() <= 0.05 * exact.std()


def test_leakage_residual_bad_input() -> None:
    with pytest.raises(ValueError, match="y2 must be finite"):
        leakage_residual(np.array([1.0, np.nan]), 1e-4, 80.0)
    with pytest.raises(ValueError, match="u1 must have 2 samples"):
        leakage_residual(np.array([1.0, 2.0]), np.array([1e-4] * 3), 80.0)
    with pytest.raises(ValueError, match="params must be"):
        leakage_residual(np.array([1.0]), 1e-4, 80.0, params="x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_ratio"):
        leakage_residual(np.array([1.0]), 1e-4, 80.0, max_ratio=0.0)
    with pytest.raises(ValueError, match="at least one sample"):
        leakage_residual(np.array([]), 1e-4, 80.0)


def test_leakage_residual_fault_sensitivity() -> None:
    """Which faults move the leakage residual at rest (documented in docs/MODEL.md)."""
    xv = 2e-4
    faults = {
        "friction": FrictionFault(0.5, coulomb=2.0, stiction=2.0),
        "position_sensor": SensorFault("position", 0.5, bias=1e-3),
        "pressure_sensor": SensorFault("pressure", 0.5, bias=0.5),
        "valve_actuator": ActuatorFault("valve", 0.5, gain=0.9),
        "supply_actuator": ActuatorFault("supply", 0.5, bias=-2.0),
    }
    shift = {}
    for name, f in faults.items():
        tr = simulate(3.0, valve=xv, params=BASE, faults=[f], noise=None)
        r = leakage_residual(tr.y2, tr.u1, tr.u2, BASE).values  # commands, not applied inputs
        shift[name] = float(np.abs(r[tr.t >= 0.6]).max())
    assert shift["friction"] <= 1e-9  # at rest: no friction force changes the flow balance
    assert shift["position_sensor"] <= 1e-9  # y1 is not used (rounding-level residual)
    for name in ("pressure_sensor", "valve_actuator", "supply_actuator"):
        assert shift[name] > 0.5, name


# ----------------------------------------------------------------------------- friction


def constant_speed_run(
    v0: float = 0.1,
    dur: float = 3.0,
    faults: tuple = (),
    seed: int | None = 0,
    noise: SensorNoise | None = NOISE,
):
    """Feed-forward valve that drives the piston at v0 against the spring (pL ramps).

    Flow balance A v0 + cL pL + (Vt / 4 beta) dpL/dt = kq x_v sqrt(p - pL), with the force
    balance A pL / 10 = k y + d v0 + F(v0); starts in the LuGre steady state z = g(v0).
    """
    n = round(dur / 1e-3)
    t = np.arange(n) * 1e-3
    y = 0.02 + v0 * t
    pl = 10 * (BASE.k * y + BASE.d * v0 + float(friction_steady(v0, BASE))) / BASE.A
    dpl = 10 * BASE.k * v0 / BASE.A
    xv = (BASE.A * v0 + BASE.cL * pl + dpl / BASE.pressure_gain) / (
        BASE.flow_gain * np.sqrt(80 - pl)
    )
    gs = BASE.Fc + (BASE.Fs - BASE.Fc) * math.exp(-v0 / BASE.vs)
    x0 = (y[0], v0, pl[0], gs / BASE.sigma0)
    return simulate(
        dur, valve=xv, params=BASE, initial_state=x0, faults=list(faults), seed=seed, noise=noise
    )


def test_friction_residual_zero_at_constant_speed() -> None:
    quiet = constant_speed_run(noise=None)
    assert np.ptp(quiet.v) < 1e-4  # the piston does move at constant speed
    r = friction_residual(quiet.y1, quiet.y2, velocity=quiet.v, params=BASE)
    assert r.valid.all()
    assert np.abs(r.values).max() <= 0.2  # N (inertia, start-up), vs forces of ~2-4 kN
    tr = constant_speed_run(seed=8)
    r = friction_residual(tr.y1, tr.y2, params=BASE)  # Savitzky-Golay velocity from y1
    inner = slice(100, -100)  # the filter's edge samples use one-sided fits
    vals = r.values[inner]
    s = BASE.A * SIGMA / 10  # pressure noise dominates: 9.1 N
    n = vals.size
    assert abs(vals.mean()) <= Z * s / math.sqrt(n) + 0.5
    assert abs(vals.std(ddof=1) / s - 1) < 0.05


def test_friction_residual_shifts_under_friction_fault() -> None:
    f = FrictionFault(1.0, coulomb=1.5, stiction=1.5)
    tr = constant_speed_run(dur=5.0, faults=(f,), seed=9)
    r = friction_residual(tr.y1, tr.y2, params=BASE)
    v0 = 0.1
    # Extra friction at steady state: 0.5 (Fc + (Fs - Fc) exp(-v/vs)) = 150.6 N. Measured: the
    # bristle state z relaxes at |v| sigma0 / g ~ 1.3 /s under the fault (z_ss ~ 8 cm with
    # Table I's soft sigma0), so the shift reaches 98% only ~3.5 s after the onset.
    want = 0.5 * (BASE.Fc + (BASE.Fs - BASE.Fc) * math.exp(-v0 / BASE.vs))
    late = (tr.t >= 4.4) & (tr.t < 4.9)
    assert r.values[late].mean() == pytest.approx(want, rel=0.03)
    early = (tr.t >= 0.2) & (tr.t < 0.9)
    assert abs(r.values[early].mean()) < 3 * 9.1 / math.sqrt(early.sum()) + 0.5


def test_friction_residual_invalid_at_rest() -> None:
    tr = simulate(1.0, valve=2e-4, params=BASE, seed=1)
    r = friction_residual(tr.y1, tr.y2, params=BASE)
    assert not r.valid.any()
    assert set(r.invalid_reason) == {"|v| < v_min (stiction: friction undetermined)"}
    np.testing.assert_array_less(1.0, r.validity_ratio)


def test_estimate_velocity() -> None:
    t = np.arange(2000) * 1e-3
    y = 0.1 + 0.05 * t + 0.01 * np.sin(2 * np.pi * 0.5 * t)
    v = estimate_velocity(y, 1e-3)
    want = 0.05 + 0.01 * np.pi * np.cos(np.pi * t)
    # Smoothing bias of a 51-sample quadratic fit on this sinusoid: ~1e-4 m/s.
    np.testing.assert_allclose(v, want, atol=2e-4)
    noisy = y + np.random.default_rng(0).standard_normal(t.size) * 1e-5
    assert np.abs(estimate_velocity(noisy, 1e-3)[50:-50] - want[50:-50]).std() < 2e-4
    with pytest.raises(ValueError, match="dt must be"):
        estimate_velocity(y, 0.0)
    with pytest.raises(ValueError, match="needs at least"):
        estimate_velocity(y[:10], 1e-3)


def test_friction_residual_bad_input() -> None:
    with pytest.raises(ValueError, match="y2 must have 3 samples"):
        friction_residual(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="v_min"):
        friction_residual(np.zeros(3), np.zeros(3), velocity=np.zeros(3), v_min=0.0)
    with pytest.raises(ValueError, match="velocity must be finite"):
        friction_residual(np.zeros(3), np.zeros(3), velocity=np.array([0, np.inf, 0]))


def test_leakage_residual_rejects_a_valve_in_millimetres_and_text() -> None:
    with pytest.raises(ValueError, match="metres, not millimetres"):
        leakage_residual(np.full(10, 79.0), 1.6, 80.0)
    with pytest.raises(ValueError, match="u1 must be numeric"):
        leakage_residual(np.full(3, 79.0), "1e-3", 80.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="supply pressure"):
        leakage_residual(np.full(3, 79.0), 1e-3, -1.0)


@pytest.mark.parametrize("dt", [1e308, 1e306])
def test_friction_residual_refuses_a_time_axis_beyond_the_float_range(dt: float) -> None:
    n = 200
    with pytest.raises(ValueError, match="dt must give the 200-sample time axis"):
        friction_residual(np.linspace(0.0, 1.0, n), np.ones(n), dt=dt)
