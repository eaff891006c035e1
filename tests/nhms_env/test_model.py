"""The NHMS model: right-hand side, steady state, orifice law, steady friction, Jacobian."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nhms_env import NHMSParameters, friction_steady, rhs, steady_state, valve_flow
from nhms_env.model import jacobian_kernel, rhs_kernel

BASE = NHMSParameters.with_base_leakage()

valves = st.floats(-1e-3, 1e-3, allow_nan=False)
supplies = st.floats(1.0, 300.0)
leaks = st.one_of(st.just(0.0), st.floats(0.0, 2.0))


@settings(max_examples=200, deadline=None)
@given(xv=valves, p=supplies, cL=leaks)
def test_steady_state_is_an_equilibrium(xv: float, p: float, cL: float) -> None:
    prm = BASE.replace(cL=cL)
    x0 = np.array(steady_state(xv, p, prm))
    assert x0[1] == 0.0 and x0[3] == 0.0
    d = rhs(0.0, x0, xv, p, prm)
    # Relative to the scale of each balance: flows ~ kq |x_v| sqrt(p), forces ~ A p / 10.
    flow_scale = prm.flow_gain * max(abs(xv), 1e-9) * math.sqrt(p) + cL * p + 1e-12
    # Near pL = p the rounding of pL (~eps p) enters the orifice flow as sqrt(eps p): that much
    # flow imbalance is the floating-point floor of any steady state (tiny cL, open valve).
    root_floor = prm.flow_gain * abs(xv) * math.sqrt(4 * np.finfo(float).eps * p)
    assert abs(d[2]) <= prm.pressure_gain * (1e-12 * flow_scale + root_floor)
    assert abs(d[1]) <= 1e-12 * prm.A * p / 10.0 / prm.M
    assert d[0] == 0.0 and d[3] == 0.0
    # The pressure is on the physical side: |pL| <= p, with the sign of the valve.
    assert abs(x0[2]) <= p
    assert x0[2] * xv >= 0.0


@given(xv=st.floats(1e-6, 1e-3), p=supplies)
def test_zero_leakage_gives_supply_pressure(xv: float, p: float) -> None:
    prm = NHMSParameters()
    assert steady_state(xv, p, prm)[2] == p
    assert steady_state(-xv, p, prm)[2] == -p
    assert steady_state(0.0, p, prm)[2] == 0.0


@given(xv=st.floats(1e-6, 1e-3), p=supplies, cL=st.floats(0.0, 2.0))
def test_negative_valve_is_the_mirror(xv: float, p: float, cL: float) -> None:
    prm = BASE.replace(cL=cL)
    a = np.array(steady_state(xv, p, prm))
    b = np.array(steady_state(-xv, p, prm))
    np.testing.assert_array_equal(b, -a + 0.0)
    x = np.array([0.01, 0.02, 30.0, 1e-5])
    np.testing.assert_allclose(rhs(0, -x, -xv, p, prm), -rhs(0, x, xv, p, prm), rtol=1e-12)


def test_steady_pressure_closed_form() -> None:
    # kq x_v sqrt(p - pL) = cL pL, checked against a root finder.
    from scipy.optimize import brentq

    for xv, p, cL in [(2e-4, 80.0, 0.19), (1e-3, 80.0, 0.19), (1e-5, 150.0, 1.5)]:
        prm = BASE.replace(cL=cL)
        kq = prm.flow_gain
        want = brentq(
            lambda pl, kq=kq, xv=xv, p=p, cL=cL: kq * xv * math.sqrt(p - pl) - cL * pl,
            0.0,
            p,
            xtol=1e-14,
        )
        assert steady_state(xv, p, prm)[2] == pytest.approx(want, abs=1e-10)
        y = steady_state(xv, p, prm)[0]
        assert y == pytest.approx(prm.A * want / (10 * prm.k), rel=1e-12)


def test_steady_state_bad_input() -> None:
    for xv, p in [(math.nan, 80.0), (1e-4, math.inf), (1e-4, -1.0)]:
        with pytest.raises(ValueError, match="steady_state"):
            steady_state(xv, p, BASE)
    with pytest.raises(ValueError, match="spring"):
        steady_state(1e-4, 80.0, BASE.replace(k=0.0))
    with pytest.raises(ValueError, match="params"):
        steady_state(1e-4, 80.0, {"cL": 0.1})  # type: ignore[arg-type]


@given(xv=st.floats(1e-6, 1e-3), p=supplies, dp=st.floats(1e-3, 50.0))
def test_valve_flow_reverses_with_pressure_drop(xv: float, p: float, dp: float) -> None:
    kq = BASE.flow_gain
    fwd = float(valve_flow(xv, p, p - dp, BASE))
    rev = float(valve_flow(xv, p, p + dp, BASE))
    # p - (p - dp) carries a rounding error ~ eps p, relative ~ eps p / dp <= 1e-10.
    assert fwd == pytest.approx(kq * xv * math.sqrt(dp), rel=1e-9)
    assert rev == pytest.approx(-fwd, rel=1e-9)
    assert float(valve_flow(xv, p, p, BASE)) == 0.0
    # Negative opening connects the chamber to the other port: dp = p + pL
    # (docs/MODEL.md#orifice-sign).
    assert float(valve_flow(-xv, p, -(p - dp), BASE)) == pytest.approx(-fwd, rel=1e-9)


def test_valve_flow_units() -> None:
    # 1 mm opening, 80 bar drop: Q_L = 6000 sqrt(10) Cd w x_v sqrt(dp/rho) L/min, * 50/3 cm^3/s.
    ql = 6000 * math.sqrt(10) * 0.65 * 7 * 1e-3 * math.sqrt(80 / 900)
    assert float(valve_flow(1e-3, 80.0, 0.0)) == pytest.approx(ql * 50 / 3, rel=1e-12)
    np.testing.assert_allclose(
        valve_flow(np.array([1e-4, -1e-4]), 80.0, np.array([40.0, -40.0])),
        [BASE.flow_gain * 1e-4 * math.sqrt(40), -BASE.flow_gain * 1e-4 * math.sqrt(40)],
    )


@given(v=st.floats(-1.0, 1.0))
def test_friction_steady_matches_model_notes_1(v: float) -> None:
    prm = NHMSParameters()
    want = (270 + (500 - 270) * math.exp(-abs(v) / 0.05)) * np.sign(v) + 500 * v
    assert float(friction_steady(v, prm)) == pytest.approx(want, rel=1e-12, abs=1e-12)
    # The LuGre ODE at constant velocity converges to it: z_ss = sign(v) g(v) (Eq. 12 = 0),
    # F = sigma0 z_ss + sigma2 v (Eq. 11 with zdot = 0).
    if v != 0.0:
        gs = 270 + 230 * math.exp(-abs(v) / 0.05)
        z = math.copysign(gs / 5880, v)
        out = rhs(0, np.array([0.0, v, 0.0, z]), 0.0, 80.0, prm.replace(k=0.0, d=0.0))
        assert abs(out[3]) <= 1e-12 * abs(v)
        assert -out[1] * prm.M == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_friction_steady_overrides() -> None:
    f = friction_steady(np.array([0.1]), Fc=540.0, Fs=1000.0, sigma2=0.0)
    assert f[0] == pytest.approx(540 + 460 * math.exp(-2.0))
    assert float(friction_steady(0.0)) == 0.0


def test_rhs_equations() -> None:
    # Eqs. (2), (3), (11)-(13) written out by hand at an arbitrary state.
    prm = BASE
    y, v, pL, z, xv, p = 0.3, 0.02, 60.0, 2e-5, 3e-4, 80.0
    q = prm.flow_gain * xv * math.sqrt(p - pL)
    gs = prm.Fc + (prm.Fs - prm.Fc) * math.exp(-abs(v) / prm.vs)
    zd = v - abs(v) * prm.sigma0 * z / gs
    ff = prm.sigma0 * z + prm.sigma1 * zd + prm.sigma2 * v
    want = [
        v,
        (prm.A * pL / 10 - prm.k * y - prm.d * v - ff) / prm.M,
        4 * prm.beta / prm.Vt * (q - prm.A * v - prm.cL * pL),
        zd,
    ]
    np.testing.assert_allclose(
        rhs(0.0, np.array([y, v, pL, z]), xv, p, prm), np.array(want), rtol=1e-13
    )


@settings(max_examples=100, deadline=None)
@given(
    xv=valves,
    v=st.floats(-0.2, 0.2).filter(lambda v: abs(v) > 1e-6),
    pL=st.floats(-70.0, 79.0),
    z=st.floats(-1e-4, 1e-4),
    cL=leaks,
)
def test_analytic_jacobian_matches_finite_differences(
    xv: float, v: float, pL: float, z: float, cL: float
) -> None:
    P = BASE.as_array()
    x = np.array([0.1, v, pL, z])
    args = (xv, 80.0, P, cL, BASE.Fc, BASE.Fs, BASE.sigma2)
    J = np.empty((4, 4))
    jacobian_kernel(x, *args, J)
    fp, fm = np.empty(4), np.empty(4)
    for c in range(4):
        h = 1e-7 * max(abs(x[c]), {0: 1e-2, 1: 1e-3, 2: 1.0, 3: 1e-5}[c])
        xp, xm = x.copy(), x.copy()
        xp[c] += h
        xm[c] -= h
        rhs_kernel(xp, *args, fp)
        rhs_kernel(xm, *args, fm)
        num = (fp - fm) / (2 * h)
        np.testing.assert_allclose(J[:, c], num, rtol=1e-5, atol=1e-6 * np.abs(J).max())
