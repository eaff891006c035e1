"""simulate / simulate_batch / simulate_reference: invariances, faults, accuracy, bad input."""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import nhms_env._runner as _runner
import nhms_env.simulator as sim
from nhms_env import (
    ActuatorFault,
    Fault,
    FrictionFault,
    LeakageFault,
    NHMSParameters,
    SensorFault,
    SensorNoise,
    SimulationError,
    simulate,
    simulate_batch,
    simulate_reference,
    steady_state,
)

BASE = NHMSParameters.with_base_leakage()
STATES = ("y", "v", "pL", "z")
# Accuracy targets of issue 2 section 4 against Radau at rtol = 1e-9.
PL_TOL = 1e-3  # bar
Y_TOL = 1e-6  # m


def prbs(n: int, seed: int, centre: float = 2e-4, amp: float = 2e-5) -> np.ndarray:
    """A valve input that changes every sample around an operating point, m."""
    return centre + amp * np.sign(np.random.default_rng(seed).standard_normal(n))


def same_states(a, b) -> None:
    for s in STATES:
        np.testing.assert_array_equal(getattr(a, s), getattr(b, s), err_msg=s)


# ----------------------------------------------------------------------------- invariances


@settings(max_examples=60, deadline=None)
@given(
    xv=st.floats(-1e-3, 1e-3),
    p=st.floats(1.0, 300.0),
    cL=st.one_of(st.just(0.0), st.floats(1e-4, 2.0)),
)
def test_steady_state_stays(xv: float, p: float, cL: float) -> None:
    # cL = 0 with an open valve is included: pL = p, dp = 0 and the orifice gain is unbounded.
    prm = BASE.replace(cL=cL)
    y0, _, pL0, _ = steady_state(xv, p, prm)
    # Gaps p - |pL| below 1e-8 bar with cL > 0: see the next test.
    assume(cL == 0.0 or xv == 0.0 or p - abs(pL0) >= 1e-8)
    tr = simulate(0.05, valve=xv, supply=p, params=prm, noise=None)
    assert np.abs(tr.pL - pL0).max() <= 1e-9 * max(1.0, p)
    assert np.abs(tr.y - y0).max() <= 1e-12 * max(1.0, abs(y0))
    assert np.abs(tr.v).max() <= 1e-12


@settings(max_examples=30, deadline=None)
@given(
    xv=st.floats(-1e-3, 1e-3).filter(lambda x: abs(x) > 1e-5),
    p=st.floats(1.0, 300.0),
    cL=st.floats(1e-9, 1e-3),
)
def test_steady_state_near_the_orifice_singularity(xv: float, p: float, cL: float) -> None:
    """Small leakage, open valve: p - |pL| ~ (cL p / (kq x_v))^2 falls to 1e-12 bar and below.

    The rest state is not kept at rounding level there: the orifice law is not Lipschitz at
    dp = 0 and the solution chatters about it (up to ~1.6e-4 bar over random samples of 200
    cases, docs/MODEL.md), inside the accuracy targets, which is what is asserted.
    """
    prm = BASE.replace(cL=cL)
    y0, _, pL0, _ = steady_state(xv, p, prm)
    tr = simulate(0.05, valve=xv, supply=p, params=prm, noise=None)
    assert np.abs(tr.pL - pL0).max() <= PL_TOL
    assert np.abs(tr.y - y0).max() <= Y_TOL


@settings(max_examples=15, deadline=None)
@given(xv=st.floats(5e-5, 1e-3), dcl=st.floats(0.01, 1.0))
def test_more_leakage_lowers_load_pressure(xv: float, dcl: float) -> None:
    a = simulate(0.4, valve=xv, params=BASE, noise=None)
    b = simulate(0.4, valve=xv, params=BASE, noise=None, faults=[LeakageFault(0.1, dcl)])
    np.testing.assert_array_equal(a.pL[a.t <= 0.1], b.pL[b.t <= 0.1])
    # Measured: a large step makes pL overshoot upward for ~10 ms (the spring pushes the
    # piston back into the chamber), so the sign holds for the settled part and the average.
    late = a.t >= 0.3
    assert (b.pL[late] < a.pL[late]).all()
    assert b.pL[a.t > 0.1].mean() < a.pL[a.t > 0.1].mean()
    # The piston retracts with the spring: y follows pL.
    assert (b.y[late] < a.y[late]).all()
    # And it heads for the lower equilibrium of the faulty plant.
    pl_fault = steady_state(xv, 80.0, BASE.replace(cL=BASE.cL + dcl))[2]
    assert abs(b.pL[-1] - pl_fault) < abs(a.pL[-1] - pl_fault)
    # Mirrored valve: |pL| drops.
    c = simulate(0.4, valve=-xv, params=BASE, noise=None, faults=[LeakageFault(0.1, dcl)])
    np.testing.assert_allclose(c.pL, -b.pL, rtol=1e-9, atol=1e-9)


def test_same_seed_bit_identical_and_different_seed_differs() -> None:
    kw: dict[str, Any] = dict(
        valve=prbs(300, 1), params=BASE, faults=[LeakageFault(0.1, 0.1, end=0.2)]
    )
    a = simulate(0.3, seed=7, **kw)
    b = simulate(0.3, seed=7, **kw)
    c = simulate(0.3, seed=8, **kw)
    for f in ("y1", "y2", *STATES):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    same_states(a, c)
    assert not np.any(a.y1 == c.y1) and not np.any(a.y2 == c.y2)
    g = simulate(0.3, seed=np.random.default_rng(7), **kw)
    np.testing.assert_array_equal(a.y2, g.y2)


def test_noise_statistics() -> None:
    n = 20000
    tr = simulate(n * 1e-3, valve=2e-4, params=BASE, seed=3)
    w1, w2 = tr.y1 - tr.y, tr.y2 - tr.pL
    # 99.9% normal interval for the mean, chi-square-normal approximation for the std.
    z = 3.29
    for w, s in ((w1, 1e-5), (w2, 0.0963)):
        assert abs(w.mean()) <= z * s / math.sqrt(n)
        assert abs(w.std(ddof=1) / s - 1) <= z / math.sqrt(2 * (n - 1))
    quiet = simulate(0.1, valve=2e-4, params=BASE, noise=None)
    np.testing.assert_array_equal(quiet.y1, quiet.y)
    np.testing.assert_array_equal(quiet.y2, quiet.pL)
    custom = simulate(0.1, valve=2e-4, params=BASE, noise=SensorNoise(0.0, 1.0), seed=3)
    np.testing.assert_array_equal(custom.y1, custom.y)
    assert not np.array_equal(custom.y2, custom.pL)


def test_batch_equals_single_runs() -> None:
    n = 200
    valves: list[Any] = [2e-4, prbs(n, 2), lambda t: 1e-3 * np.ones_like(t), -3e-4]
    supplies: list[Any] = [80.0, 80.0, np.linspace(80, 60, n), 120.0]
    faults: list[Any] = [
        [LeakageFault(0.05, 0.1, end=0.1)],
        [],
        [FrictionFault(0.0125, coulomb=2.0), SensorFault("pressure", 0.1, bias=1.0)],
        [ActuatorFault("valve", 0.05, gain=0.5), LeakageFault(0.02, 0.3, ramp=0.05)],
    ]
    params = [BASE, BASE.replace(cL=0.5), NHMSParameters(), BASE.replace(M=80.0)]
    seeds = [1, 2, 3, 4]
    batch = simulate_batch(
        0.2, valve=valves, supply=supplies, faults=faults, params=params, seeds=seeds
    )
    assert batch.n_runs == 4 and batch.pL.shape == (4, n)
    for i in range(4):
        one = simulate(
            0.2,
            valve=valves[i],
            supply=supplies[i],
            faults=faults[i],
            params=params[i],
            seed=seeds[i],
        )
        run = batch.run(i)
        for f in ("y1", "y2", "u1", "u2", "x_v", "p", "cL", "Fc", "Fs", "sigma2", *STATES):
            np.testing.assert_array_equal(getattr(run, f), getattr(one, f), err_msg=f"{i} {f}")
        np.testing.assert_array_equal(run.labels, one.labels)
        np.testing.assert_array_equal(batch.fault_active[i], one.fault_active)


def test_batch_shared_arguments_and_run_count() -> None:
    b = simulate_batch(0.05, valve=2e-4, params=BASE, seeds=[1, 2, 3])
    assert b.n_runs == 3
    np.testing.assert_array_equal(b.pL[0], b.pL[2])  # same plant, same inputs
    assert not np.array_equal(b.y2[0], b.y2[1])
    assert simulate_batch(0.05, valve=2e-4, n_runs=5).n_runs == 5
    v2 = np.stack([prbs(50, 1), prbs(50, 2)])
    b2 = simulate_batch(0.05, valve=v2, params=BASE, seeds=[0, 0])
    np.testing.assert_array_equal(b2.u1, v2)
    with pytest.raises(ValueError, match="disagree on the number of runs"):
        simulate_batch(0.05, valve=[1e-4, 2e-4], seeds=[1, 2, 3])
    with pytest.raises(ValueError, match="needs n_runs"):
        simulate_batch(0.05, valve=1e-4)
    with pytest.raises(ValueError, match="n_runs"):
        simulate_batch(0.05, valve=1e-4, n_runs=0)
    with pytest.raises(ValueError, match=r"valve must lie in"):
        simulate_batch(0.05, valve=[1e-4, 0.5], seeds=[1, 2])


def test_callable_and_array_inputs_agree() -> None:
    t = np.arange(100) * 1e-3
    a = simulate(0.1, valve=lambda tt: 1e-4 + 1e-3 * tt, noise=None, params=BASE)
    b = simulate(0.1, valve=1e-4 + 1e-3 * t, noise=None, params=BASE)
    c = simulate(0.1, valve=lambda tt: 1e-4 + 1e-3 * float(tt), noise=None, params=BASE)
    same_states(a, b)
    same_states(a, c)


def test_other_sample_rate() -> None:
    a = simulate(0.2, dt=5e-4, valve=prbs(400, 3), params=BASE, noise=None)
    assert a.t.size == 400 and a.t[1] == 5e-4 and a.dt == 5e-4
    ref = simulate_reference(0.2, dt=5e-4, valve=prbs(400, 3), params=BASE)
    assert np.abs(ref[2] - a.pL).max() <= PL_TOL


# ----------------------------------------------------------------------------- faults


def test_event_off_the_sample_grid() -> None:
    f = LeakageFault(0.0125, 0.2, end=0.0305)
    kw: dict[str, Any] = dict(valve=2e-4, params=BASE, faults=[f])
    tr = simulate(0.06, noise=None, **kw)
    nom = simulate(0.06, noise=None, valve=2e-4, params=BASE)
    # Samples at 12 ms and before see no fault; at 13 ms half a sample of it has acted.
    np.testing.assert_array_equal(tr.pL[:13], nom.pL[:13])
    assert tr.pL[13] < nom.pL[13]
    np.testing.assert_array_equal(tr.cL[[12, 13, 30, 31]], [0.19, 0.39, 0.39, 0.19])
    ref = simulate_reference(0.06, **kw)
    assert np.abs(ref[2] - tr.pL).max() <= PL_TOL
    # The exact onset matters: a fault starting on the grid at 12 or 13 ms is distinguishable.
    for start in (0.012, 0.013):
        other = simulate(
            0.06, noise=None, valve=2e-4, params=BASE, faults=[LeakageFault(start, 0.2, end=0.0305)]
        )
        assert np.abs(other.pL - ref[2]).max() > 10 * np.abs(tr.pL - ref[2]).max()


def test_event_on_the_sample_grid_at_14_s() -> None:
    f = LeakageFault(14.0, 0.1, end=15.0)
    tr = simulate(15.5, valve=2e-4, params=BASE, faults=[f], noise=None)
    k = 14000
    assert tr.t[k] == pytest.approx(14.0)
    assert tr.cL[k - 1] == 0.19 and tr.cL[k] == pytest.approx(0.29) and tr.cL[15000] == 0.19
    # At rest (to rounding) up to the onset; the fault acts from t_k on.
    assert abs(tr.pL[k] - tr.pL[k - 1]) <= 1e-12
    assert tr.pL[k + 1] < tr.pL[k] - 1e-3
    assert tr.fault_mask[0, k] and not tr.fault_mask[0, k - 1] and not tr.fault_mask[0, 15000]


def test_one_sample_fault_is_not_stepped_over() -> None:
    nom = simulate(0.05, valve=2e-4, params=BASE, noise=None)
    for fault in (LeakageFault(0.02, 0.5, end=0.021), LeakageFault(0.0203, 0.5, end=0.0207)):
        tr = simulate(0.05, valve=2e-4, params=BASE, faults=[fault], noise=None)
        dip = nom.pL - tr.pL
        assert dip[:21].max() == 0.0 and dip[21] > 1e-3
        ref = simulate_reference(0.05, valve=2e-4, params=BASE, faults=[fault])
        assert np.abs(ref[2] - tr.pL).max() <= 0.05 * dip[21]


def test_overlapping_faults_compose() -> None:
    kw: dict[str, Any] = dict(valve=2e-4, params=BASE, noise=None)
    two = simulate(0.3, faults=[LeakageFault(0.1, 0.05, end=0.2)] * 2, **kw)
    one = simulate(0.3, faults=[LeakageFault(0.1, 0.1, end=0.2)], **kw)
    same_states(two, one)
    assert two.labels[150] == "leakage+leakage"
    fr = simulate(
        0.3,
        faults=[FrictionFault(0.1, coulomb=2.0), FrictionFault(0.1, coulomb=1.5, stiction=3.0)],
        **kw,
    )
    assert fr.Fc[200] == pytest.approx(810.0) and fr.Fs[200] == pytest.approx(1500.0)
    mixed = simulate(0.3, faults=[LeakageFault(0.1, 0.1, end=0.2), LeakageFault(0.15, 0.2)], **kw)
    np.testing.assert_allclose(mixed.cL[[50, 120, 170, 250]], [0.19, 0.29, 0.49, 0.39])
    # Intermittent fault: several entries.
    inter = simulate(0.3, faults=[LeakageFault(0.05, 0.1, end=0.1), LeakageFault(0.2, 0.1)], **kw)
    np.testing.assert_array_equal(inter.fault_active[[40, 60, 150, 250]], [0, 1, 0, 1])


def test_sensor_faults_change_only_measurements() -> None:
    kw: dict[str, Any] = dict(valve=prbs(400, 5), params=BASE, seed=11)
    nom = simulate(0.4, **kw)
    sf = [
        SensorFault("pressure", 0.1, end=0.3, bias=2.0, drift=10.0, noise_scale=3.0),
        SensorFault("position", 0.2, bias=1e-3, noise_scale=0.0),
    ]
    tr = simulate(0.4, faults=sf, **kw)
    same_states(tr, nom)
    for f in ("u1", "u2", "x_v", "p", "cL"):
        np.testing.assert_array_equal(getattr(tr, f), getattr(nom, f))
    t = tr.t
    on = (t >= 0.1) & (t < 0.3)
    w2 = nom.y2 - nom.pL
    np.testing.assert_allclose(tr.y2[~on], nom.y2[~on], rtol=0, atol=0)
    np.testing.assert_allclose(
        tr.y2[on], nom.pL[on] + 2.0 + 10.0 * (t[on] - 0.1) + 3.0 * w2[on], rtol=0, atol=1e-12
    )
    pos = t >= 0.2
    np.testing.assert_array_equal(tr.y1[~pos], nom.y1[~pos])
    np.testing.assert_allclose(tr.y1[pos], nom.y[pos] + 1e-3, rtol=0, atol=1e-15)


def test_actuator_faults_change_the_applied_inputs() -> None:
    n = 300
    u = prbs(n, 6)
    t = np.arange(n) * 1e-3
    on = (t >= 0.1) & (t < 0.2)
    kw: dict[str, Any] = dict(params=BASE, noise=None)
    tr = simulate(
        0.3,
        valve=u,
        faults=[
            ActuatorFault("valve", 0.1, end=0.2, gain=0.5, bias=1e-5),
            ActuatorFault("supply", 0.15, bias=-10.0, gain=0.9),
        ],
        **kw,
    )
    np.testing.assert_array_equal(tr.u1, u)  # the command is recorded as given
    np.testing.assert_allclose(tr.x_v, np.where(on, 0.5 * u + 1e-5, u), rtol=1e-15)
    np.testing.assert_allclose(tr.p, np.where(t >= 0.15, 0.9 * 80 - 10, 80.0))
    # The plant sees exactly what a fault-free plant given those inputs sees.
    same = simulate(0.3, valve=tr.x_v, supply=tr.p, **kw)
    np.testing.assert_allclose(tr.pL, same.pL, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.y, same.y, rtol=0, atol=1e-12)
    nom = simulate(0.3, valve=u, **kw)
    # From the sample after the onset (the state at t = 0.1 s precedes the fault) to the end.
    assert np.abs(tr.pL - nom.pL)[101:].min() > 0.0
    np.testing.assert_array_equal(tr.pL[:101], nom.pL[:101])


def test_leakage_ramp() -> None:
    f = LeakageFault(0.05, 0.2, ramp=0.1, end=0.25)
    tr = simulate(0.3, valve=2e-4, params=BASE, faults=[f], noise=None)
    np.testing.assert_allclose(
        tr.cL[[50, 75, 100, 150, 249, 250]], [0.19, 0.24, 0.29, 0.39, 0.39, 0.19], atol=1e-12
    )
    ref = simulate_reference(0.3, valve=2e-4, params=BASE, faults=[f])
    assert np.abs(ref[2] - tr.pL).max() <= PL_TOL
    assert np.abs(ref[0] - tr.y).max() <= Y_TOL
    step = simulate(0.3, valve=2e-4, params=BASE, noise=None, faults=[LeakageFault(0.05, 0.2)])
    # The ramp lowers pL more gently at first (later the step's overshoot muddles the order).
    assert (tr.pL[51:58] > step.pL[51:58]).all()
    assert abs(tr.pL[249] - step.pL[249]) < 0.2


def test_labels_mask_and_frame() -> None:
    faults = [LeakageFault(0.05, 0.1, end=0.15), FrictionFault(0.1, coulomb=2.0)]
    tr = simulate(0.2, valve=2e-4, params=BASE, faults=faults, seed=0)
    assert tr.fault_names == ("leakage", "friction")
    assert tr.fault_mask.shape == (2, 200)
    np.testing.assert_array_equal(
        tr.labels[[0, 60, 120, 180]], ["", "leakage", "leakage+friction", "friction"]
    )
    np.testing.assert_array_equal(tr.fault_active, tr.t >= 0.05)
    df = tr.to_frame()
    assert len(df) == 200 and df.index.name == "t"
    for c in (
        "y",
        "v",
        "pL",
        "z",
        "y1",
        "y2",
        "u1",
        "u2",
        "x_v",
        "p",
        "cL",
        "Fc",
        "Fs",
        "sigma2",
        "fault_active",
        "label",
    ):
        assert c in df.columns
    np.testing.assert_array_equal(df["y2"].to_numpy(), tr.y2)
    assert df["label"].iloc[120] == "leakage+friction"
    nothing = simulate(0.01, valve=2e-4, params=BASE)
    assert not nothing.fault_active.any() and set(nothing.labels) == {""}


def test_plot_headless() -> None:
    from matplotlib.figure import Figure

    tr = simulate(0.05, valve=2e-4, params=BASE, faults=[LeakageFault(0.02, 0.1)], seed=0)
    assert isinstance(tr.plot(), Figure)


# ----------------------------------------------------------------------------- accuracy


def _errors(tr, ref: np.ndarray) -> tuple[float, float]:
    return float(np.abs(tr.pL - ref[2]).max()), float(np.abs(tr.y - ref[0]).max())


@pytest.mark.parametrize(
    "case",
    [
        dict(valve=2e-4, faults=[LeakageFault(0.2, 0.1, end=0.35)]),
        dict(valve=prbs(500, 1)),
        dict(valve=1e-3, faults=[LeakageFault(0.2, 0.1)]),
    ],
    ids=["leak-step", "prbs-every-sample", "wide-open"],
)
def test_accuracy_against_radau(case: dict) -> None:
    tr = simulate(0.5, params=BASE, noise=None, **case)
    ref = simulate_reference(0.5, params=BASE, method="Radau", rtol=1e-9, **case)
    e_pl, e_y = _errors(tr, ref)
    assert e_pl <= PL_TOL and e_y <= Y_TOL


def test_accuracy_zero_leakage_open_valve_by_convergence(monkeypatch: pytest.MonkeyPatch) -> None:
    """cL = 0, open valve, a supply dip: pL crosses p (dp = 0, unbounded orifice gain).

    The Radau reference stalls at this singularity (a 10-minute run did not finish), so this
    checks convergence instead: the default tolerances against a run with tolerances 1e5
    tighter. RTOL and ATOL are globals of nhms_env._runner read at every call, so
    monkeypatching them there works.
    """
    supply = np.full(500, 80.0)
    supply[100:300] = 70.0
    kw: dict[str, Any] = dict(supply=supply, params=NHMSParameters(), noise=None)
    for xv in (2e-4, 1e-3):
        coarse = simulate(0.5, valve=xv, **kw)
        with monkeypatch.context() as m:
            m.setattr(_runner, "RTOL", 1e-11)
            m.setattr(_runner, "ATOL", np.array([1e-13, 1e-12, 1e-10, 1e-13]))
            fine = simulate(0.5, valve=xv, **kw)
        assert not np.array_equal(coarse.pL, fine.pL)  # the patch took effect
        assert np.abs(coarse.pL - fine.pL).max() <= PL_TOL
        assert np.abs(coarse.y - fine.y).max() <= Y_TOL
        assert (coarse.pL[150:300] < 80.0).all() and coarse.pL[0] == 80.0


@pytest.mark.parametrize("ramp", [0.0, 0.1])
def test_leak_opening_on_a_plant_resting_at_the_orifice_singularity(ramp: float) -> None:
    """Table I (cL = 0) at rest sits exactly at dp = 0, where the orifice slope is infinite.

    With that slope in the Jacobian a linearly implicit step cannot move pL, so pL = p stayed
    a false fixed point after a leak opened (0.65 bar off the reference); the Jacobian now takes
    the slope over the step's pressure change there.
    """
    case: dict[str, Any] = dict(
        valve=2e-4, params=NHMSParameters(), faults=[LeakageFault(0.1, 0.1, ramp=ramp)]
    )
    tr = simulate(0.5, noise=None, **case)
    ref = simulate_reference(0.5, method="Radau", rtol=1e-9, **case)
    assert tr.pL[0] == 80.0 and tr.pL[-1] < 79.9
    e_pl, e_y = _errors(tr, ref)
    assert e_pl <= PL_TOL and e_y <= Y_TOL


def test_batch_runs_sharing_one_generator_draw_in_run_order() -> None:
    """Noise is drawn in threads; runs that share a Generator must still draw in run order."""
    kw: dict[str, Any] = dict(valve=2e-4, params=BASE)
    shared: list[Any] = [np.random.default_rng(7)] * 4  # hints: Sequence[int | SeedSequence]
    b = simulate_batch(0.2, seeds=shared, **kw)
    g = np.random.default_rng(7)
    for i in range(4):
        tr = simulate(0.2, seed=g, **kw)
        np.testing.assert_array_equal(b.y1[i], tr.y1)
        np.testing.assert_array_equal(b.y2[i], tr.y2)


def test_batch_calls_a_shared_callable_once_and_copies_shared_arrays() -> None:
    calls = []

    def valve(t: np.ndarray) -> np.ndarray:
        calls.append(1)
        return 2e-4 + 1e-5 * len(calls) + 0.0 * t

    faults: list[list[Fault]] = [[], [LeakageFault(0.05, 0.1)], [FrictionFault(0.05, coulomb=2.0)]]
    b = simulate_batch(0.1, valve=valve, faults=faults, params=BASE, seeds=[0, 1, 2])
    assert len(calls) == 1
    np.testing.assert_array_equal(b.x_v, b.u1)  # no actuator fault: applied == commanded
    supply = np.full(100, 80.0)
    b = simulate_batch(0.1, valve=2e-4, supply=supply, params=BASE, n_runs=2, seeds=[0, 1])
    tr = simulate(0.1, valve=2e-4, supply=supply, params=BASE, seed=0)
    supply[:] = 70.0  # the caller's array changes afterwards; the results must not
    assert (b.u2 == 80.0).all() and (tr.u2 == 80.0).all()
    assert not b.u2.flags.writeable  # a shared command is one read-only row


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(duration=0.0), r"duration must be a positive"),
        (dict(duration=-1.0), r"duration must be a positive"),
        (dict(duration=math.nan), r"duration must be a positive"),
        (dict(duration="1"), r"duration must be a positive"),
        (dict(dt=0.0), r"dt must be a positive"),
        (dict(dt=-1e-3), r"dt must be a positive"),
        (dict(dt=math.inf), r"dt must be a positive"),
        (dict(duration=0.0105), r"duration \(0.0105 s\) must be a whole number"),
        (dict(duration=1e-3), r"whole number \(>= 2\)"),
        (dict(valve=np.full(7, 1e-4)), r"valve must be .* \(100 values\), got shape \(7,\)"),
        (dict(valve=np.full((100, 2), 1e-4)), r"valve must be"),
        (
            dict(valve=np.r_[np.full(50, 1e-4), np.nan, np.full(49, 1e-4)]),
            r"valve must be finite; sample 50",
        ),
        (dict(supply=math.inf), r"supply must be finite"),
        (dict(supply=-5.0), r"supply must lie in \[0, 1000\] bar"),
        (dict(valve=0.5), r"valve must lie in .* m \(x_v is in metres, not millimetres\)"),
        (dict(valve=lambda t: "x"), r"valve callable"),
        (dict(seed=-3), r"seed must be"),
        (dict(seed=1.5), r"seed must be"),
        (dict(seed="abc"), r"seed must be"),
        (dict(noise=0.1), r"noise must be a SensorNoise or None"),
        (dict(params={"cL": 0.1}), r"params must be an NHMSParameters"),
        (dict(faults=[LeakageFault(0.01, -0.5)]), r"total leakage coefficient negative"),
        (dict(faults=["leak"]), r"faults must contain"),
        (dict(initial_state=(0, 0, math.nan, 0)), r"initial_state must be 4 finite numbers"),
        (dict(initial_state=(0, 0, 0)), r"initial_state must be 4 finite numbers"),
    ],
)
def test_bad_input_is_a_value_error(kwargs: dict, match: str) -> None:
    args: dict[str, Any] = dict(duration=0.1, valve=1e-4, params=BASE)
    args.update(kwargs)
    d = args.pop("duration")
    with pytest.raises(ValueError, match=match):
        simulate(d, **args)


def test_bad_noise_and_faults_rejected_on_construction() -> None:
    for kw in (dict(position_std=-1.0), dict(pressure_std=math.nan), dict(pressure_std="1")):
        with pytest.raises(ValueError, match="SensorNoise"):
            SensorNoise(**kw)
    with pytest.raises(ValueError, match="sensor must be one of"):
        SensorFault("temperature", 0.1)
    with pytest.raises(ValueError, match="actuator must be one of"):
        ActuatorFault("pump", 0.1)
    with pytest.raises(ValueError, match=r"end .* must be later than start"):
        LeakageFault(0.2, 0.1, end=0.1)


def test_bad_seed_in_batch() -> None:
    with pytest.raises(ValueError, match="seed must be"):
        simulate_batch(0.05, valve=1e-4, seeds=[1, -2])


def test_diverging_state_raises_simulation_error() -> None:
    # No input within the validated ranges diverges (the plant is dissipative and the
    # integrator L-stable); absurd initial states do. pL beyond 1e5 bar is a diverged state:
    with pytest.raises(
        SimulationError, match=r"at t = [0-9.e-]+ s .*non-finite or diverging.*pL = "
    ):
        simulate(0.05, valve=1e-3, params=BASE, initial_state=(0.0, 0.0, 2e5, 0.0))
    # An overflowing velocity: the first steps blow pL up within nanoseconds.
    with pytest.raises(
        SimulationError, match=r"at t = [0-9.e-]+ s \(.*\).*ydot = [0-9.]+e\+(199|200) m/s, pL = "
    ):
        simulate(0.05, valve=1e-3, params=BASE, initial_state=(0.0, 1e200, 0.0, 0.0))
    # In a batch all runs share initial_state, so every run diverges; the first is named.
    with pytest.raises(SimulationError, match=r"in run 0 at t = .*pL = "):
        simulate_batch(0.05, valve=1e-3, params=BASE, seeds=[0, 1], initial_state=(0, 0, 2e5, 0))
    # The message formatter itself, for a later run index and a NaN state.
    with pytest.raises(SimulationError, match=r"in run 3 at t = 0.5 s .*pL = nan bar"):
        sim._raise_failure(2, 0.5, np.array([1.0, 2.0, np.nan, 0.0]), run=3)


def test_reference_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="dt must be"):
        simulate_reference(0.1, dt=0.0, valve=1e-4)


@pytest.mark.parametrize(
    ("fault", "match"),
    [
        (ActuatorFault("valve", 0.5, bias=0.02), "applied valve"),
        (ActuatorFault("valve", 0.5, gain=100.0), "applied valve"),
        (ActuatorFault("supply", 0.5, bias=-100.0), "applied supply"),
    ],
)
def test_actuator_fault_pushing_inputs_out_of_range_is_rejected(fault: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        simulate(1.0, valve=5e-4, faults=[fault], params=BASE)


def test_text_inputs_noise_and_seed_are_rejected_before_integration() -> None:
    with pytest.raises(ValueError, match="valve must be numeric"):
        simulate(1.0, valve="1e-3")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="noise must be a SensorNoise"):
        simulate(1.0, valve=5e-4, noise="x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed must be"):
        simulate_batch(1.0, valve=5e-4, seeds=cast(Any, ["abc", "def"]))


def test_batch_takes_per_run_initial_states_and_a_generator_for_seeds() -> None:
    x0 = [[0.6, 0.0, 77.0, 0.0], [0.5, 0.0, 70.0, 0.0]]
    b = simulate_batch(0.1, valve=5e-4, params=BASE, initial_state=np.asarray(x0), seeds=[1, 2])
    for i in range(2):
        s = simulate(0.1, valve=5e-4, params=BASE, initial_state=x0[i], seed=i + 1)
        np.testing.assert_array_equal(b.pL[i], s.pL)
        np.testing.assert_array_equal(b.y2[i], s.y2)
    # A Generator seeds the runs through its spawned children, reproducibly.
    b2 = simulate_batch(0.1, valve=5e-4, params=BASE, seeds=np.random.default_rng(0), n_runs=3)
    kids = np.random.default_rng(0).spawn(3)
    for i in range(3):
        s = simulate(0.1, valve=5e-4, params=BASE, seed=kids[i])
        np.testing.assert_array_equal(b2.y2[i], s.y2)
    assert not np.array_equal(b2.y2[0], b2.y2[1])


def test_batch_run_builds_only_its_own_derived_arrays() -> None:
    # run(i) of a big batch derives only run i's x_v, p, cL, ... (memory must not grow with runs)
    faults = [LeakageFault(0.1, 0.1)]
    b = simulate_batch(0.3, valve=2e-4, seeds=list(range(20)), faults=faults)
    r = b.run(7)
    assert "_derived_arrays" not in b.__dict__
    for k in ("x_v", "p", "cL", "Fc", "Fs", "sigma2"):
        np.testing.assert_array_equal(getattr(r, k), getattr(b, k)[7])
    np.testing.assert_array_equal(b.run(7).cL, r.cL)
