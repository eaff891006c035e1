"""Fuzz of the public API's numeric arguments: a result, or a ValueError/TypeError naming them.

Every target below calls one public function or constructor with one argument replaced by a
drawn value (zero, negative, subnormal, huge, non-finite, huge integers, bools, text, complex,
wrong shapes, empty arrays) and every other argument at a small, valid setting. The contract
(issue 10): the call either returns, and then what it documents as finite is finite (no
silent NaN), or it raises ``ValueError``/``TypeError`` whose message names the argument.
Any other exception fails the test. Sizes are bounded (short durations, small windows, few
simulations) so one example takes milliseconds and a refusal of an absurd size is what a
huge value must meet, never a hang. CI derandomises hypothesis (tests/conftest.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import detectors as D
import nhms_env as E
import validation as V
from nhms_env.envs import DecisionTrace, choose_stop_rule, fit_belief_map, reliability

Call = Callable[[Any], object]
Check = Callable[[object], None]

# -- drawn values ------------------------------------------------------------------------------

SPECIAL_SCALARS: list[Any] = [
    0,
    0.0,
    -0.0,
    -1,
    -1.0,
    1,
    2,
    0.5,
    5e-324,  # smallest subnormal
    1e-310,
    1e-300,
    1e-160,
    1e153,
    1e300,
    1e308,
    -1e308,
    math.inf,
    -math.inf,
    math.nan,
    2**31,
    2**63,
    2**64 + 1,
    -(2**63),
    10**400,  # beyond float: OverflowError on float(), must be a ValueError
    True,
    False,
    np.int64(3),
    np.float32(1e38),
    np.float64(math.nan),
    np.bool_(True),
    1 + 2j,
    np.complex128(1.0),
    "1",
    "0.05",
    "a",
    "",
    None,
    [],
    [1.0, 2.0],
    (),
    {},
    np.array([]),
    np.array(1.0),
    np.zeros((2, 2)),
    object(),
]

_rng = np.random.default_rng(0)
STREAM = _rng.standard_normal(300) + np.r_[np.zeros(150), 3.0 * np.ones(150)]
_TRACE = DecisionTrace(
    truth=np.array([1, 2, 0]),
    onset_step=np.array([3, 0, -1]),
    decision=_rng.integers(0, 3, (3, 40)).astype(np.int8),
    top_belief=_rng.choice([0.6, 0.95, 0.999], (3, 40)),
    detected=np.ones((3, 40), dtype=bool),
)
SPECIAL_ARRAYS: list[Any] = [
    np.array([]),
    np.zeros(300),  # constant
    STREAM * 1e-160,
    STREAM * 1e-300,
    STREAM * 1e200,
    STREAM * 1e300,
    STREAM + 1e12,
    np.r_[STREAM[:100], np.nan, STREAM[101:]],
    np.r_[STREAM[:100], np.inf, STREAM[101:]],
    np.full(300, 5e-324),
    STREAM.astype(np.float32),
    STREAM.astype(complex),
    STREAM.astype(object),
    STREAM.astype(str),
    (STREAM > 0),
    np.arange(300),
    STREAM.reshape(3, 100),
    STREAM.reshape(3, 10, 10),
    STREAM[:3],
    [float(v) for v in STREAM[:50]],
    ["1", "2", "3"],
    "abc",
    None,
    3.0,
    math.nan,
]


def scalars() -> st.SearchStrategy[Any]:
    return st.one_of(
        st.sampled_from(SPECIAL_SCALARS),
        st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
        st.integers(-(2**70), 2**70),
    )


def sizes() -> st.SearchStrategy[Any]:
    """Counts and lengths: small ones run, the huge ones must be refused (bounded work)."""
    return st.one_of(
        st.sampled_from(SPECIAL_SCALARS),
        st.integers(-3, 40),
        st.sampled_from([10**9, 2**62, 10**30]),
    )


def durations() -> st.SearchStrategy[Any]:
    """Seconds of simulation: short ones run, absurd ones must be refused up front."""
    return st.one_of(
        st.sampled_from(SPECIAL_SCALARS),
        st.floats(-1.0, 0.2),
        st.floats(1e7, 1e308),
    )


def arrays() -> st.SearchStrategy[Any]:
    return st.one_of(st.sampled_from(SPECIAL_ARRAYS), st.sampled_from(SPECIAL_SCALARS))


# -- what an accepted call must give -----------------------------------------------------------


def _finite(*arrays: Any) -> None:
    for a in arrays:
        a = np.asarray(a, dtype=float)
        assert np.isfinite(a).all(), f"non-finite values in a result: {a.ravel()[:8]}"


def _no_nan(*arrays: Any) -> None:
    for a in arrays:
        a = np.asarray(a, dtype=float)
        assert not np.isnan(a).any(), f"NaN in a result: {a.ravel()[:8]}"


def trajectory_finite(tr: Any) -> None:
    _finite(tr.y1, tr.y2, tr.y, tr.pL)


def detector_runs(det: Any) -> None:
    """An accepted detector must run on an ordinary stream without NaN in its statistic."""
    r = det.run(STREAM)
    _no_nan(r.statistic)
    det.reset()
    _no_nan(det.update(1.0))


def fault_simulates(fault: Any) -> None:
    tr = E.simulate(0.05, valve=2e-4, faults=[fault], seed=0)
    trajectory_finite(tr)


def number_finite(v: object) -> None:
    _finite(v)


def number_not_nan(v: object) -> None:
    _no_nan(v)


def residual_finite(r: Any) -> None:
    _finite(r.values)


def report_finite(rep: Any) -> None:
    reps = getattr(rep, "reports", None) or [rep]
    for one in reps:
        _finite(one.whiteness.pvalue, one.normality.pvalue)


def frame_no_nan(frame: Any) -> None:
    _no_nan(np.asarray(frame.select_dtypes("number")))


def nothing(_: object) -> None:
    return None


@dataclass(frozen=True)
class Target:
    """One public call with the argument ``arg`` replaced by the drawn value."""

    name: str
    arg: str
    call: Call
    check: Check = nothing
    values: Callable[[], st.SearchStrategy[Any]] = scalars


def _params(name: str) -> Call:
    return lambda v: E.NHMSParameters(**{name: v})


def simulates_with_params(prm: Any) -> None:
    trajectory_finite(E.simulate(0.02, valve=2e-4, params=prm, seed=0))


def _run_of(cls: Any) -> Call:
    return lambda v: cls().run(v)


def _update_of(cls: Any) -> Call:
    return lambda v: cls().update(v)


def _cusum_arl_with(arg: str) -> Call:
    return lambda v: D.cusum_arl(**{arg: v}, n_states=60)


def _det(cls: type, arg: str, **fixed: Any) -> Target:
    values = sizes if arg in ("window", "n0_min", "n0_max") else scalars
    return Target(
        f"{cls.__name__}({arg})", arg, lambda v: cls(**fixed, **{arg: v}), detector_runs, values
    )


SIM: dict[str, Any] = {"valve": 2e-4, "seed": 0}
TARGETS: list[Target] = [
    # simulator
    Target(
        "simulate(duration)",
        "duration",
        lambda v: E.simulate(v, **SIM),
        trajectory_finite,
        durations,
    ),
    Target("simulate(dt)", "dt", lambda v: E.simulate(0.05, dt=v, **SIM), trajectory_finite),
    Target("simulate(valve)", "valve", lambda v: E.simulate(0.05, valve=v), trajectory_finite),
    Target(
        "simulate(supply)",
        "supply",
        lambda v: E.simulate(0.05, valve=2e-4, supply=v),
        trajectory_finite,
    ),
    Target("simulate(seed)", "seed", lambda v: E.simulate(0.02, valve=2e-4, seed=v)),
    Target(
        "simulate(initial_state)",
        "initial_state",
        lambda v: E.simulate(0.02, valve=2e-4, initial_state=v),
        trajectory_finite,
        arrays,
    ),
    Target(
        "simulate_batch(n_runs)",
        "n_runs",
        lambda v: E.simulate_batch(0.01, valve=2e-4, n_runs=v),
        trajectory_finite,
        sizes,
    ),
    Target(
        "simulate_batch(duration)",
        "duration",
        lambda v: E.simulate_batch(v, valve=2e-4, n_runs=2),
        trajectory_finite,
        durations,
    ),
    Target(
        "simulate_batch(seeds)",
        "seeds",
        lambda v: E.simulate_batch(0.01, valve=2e-4, seeds=v),
        nothing,
        arrays,
    ),
    Target(
        "simulate_batch(num_threads)",
        "num_threads",
        lambda v: E.simulate_batch(0.01, valve=2e-4, n_runs=2, num_threads=v),
        nothing,
        sizes,
    ),
    Target("steady_state(x_v)", "x_v", lambda v: E.steady_state(v, 80.0), number_finite),
    Target("steady_state(p)", "p", lambda v: E.steady_state(2e-4, v), number_finite),
    # fault schedules, then simulated
    Target("LeakageFault(start)", "start", lambda v: E.LeakageFault(v, 0.1), fault_simulates),
    Target(
        "LeakageFault(magnitude)", "magnitude", lambda v: E.LeakageFault(0.0, v), fault_simulates
    ),
    Target("LeakageFault(end)", "end", lambda v: E.LeakageFault(0.0, 0.1, end=v), fault_simulates),
    Target(
        "LeakageFault(ramp)", "ramp", lambda v: E.LeakageFault(0.0, 0.1, ramp=v), fault_simulates
    ),
    Target(
        "FrictionFault(coulomb)",
        "coulomb",
        lambda v: E.FrictionFault(0.0, coulomb=v),
        fault_simulates,
    ),
    Target(
        "FrictionFault(viscous)",
        "viscous",
        lambda v: E.FrictionFault(0.0, viscous=v),
        fault_simulates,
    ),
    Target(
        "ActuatorFault(bias)",
        "bias",
        lambda v: E.ActuatorFault("valve", 0.0, bias=v),
        fault_simulates,
    ),
    Target(
        "ActuatorFault(gain)",
        "gain",
        lambda v: E.ActuatorFault("supply", 0.0, gain=v),
        fault_simulates,
    ),
    Target(
        "SensorFault(bias)",
        "bias",
        lambda v: E.SensorFault("pressure", 0.0, bias=v),
        fault_simulates,
    ),
    Target(
        "SensorFault(drift)",
        "drift",
        lambda v: E.SensorFault("position", 0.0, drift=v),
        fault_simulates,
    ),
    Target(
        "SensorFault(noise_scale)",
        "noise_scale",
        lambda v: E.SensorFault("pressure", 0.0, noise_scale=v),
        fault_simulates,
    ),
    # plant and noise
    Target(
        "SensorNoise(pressure_std)",
        "pressure_std",
        lambda v: trajectory_finite(
            E.simulate(0.02, valve=2e-4, noise=E.SensorNoise(pressure_std=v), seed=0)
        ),
    ),
    Target(
        "SensorNoise(position_std)",
        "position_std",
        lambda v: trajectory_finite(
            E.simulate(0.02, valve=2e-4, noise=E.SensorNoise(position_std=v), seed=0)
        ),
    ),
    *[
        Target(
            f"NHMSParameters({p})",
            p,
            _params(p),
            simulates_with_params,
        )
        for p in ("M", "beta", "Vt", "cL", "Fc", "vs", "Cd")
    ],
    Target(
        "PlantUncertainty(std)",
        "cL",  # the message names the entry: plant_uncertainty['cL']
        lambda v: E.PlantUncertainty(std={"cL": v}),
        lambda u: _finite(
            E.simulate(0.02, valve=2e-4, plant_uncertainty=u, seed=0).y2,
        ),
    ),
    Target(
        "PlantUncertainty(offset)",
        "beta",
        lambda v: E.PlantUncertainty(offset={"beta": v}),
        lambda u: _finite(
            E.simulate(0.02, valve=2e-4, plant_uncertainty=u, seed=0).y2,
        ),
    ),
    # residuals
    Target(
        "leakage_residual(y2)",
        "y2",
        lambda v: E.leakage_residual(v, 2e-4, 80.0),
        residual_finite,
        arrays,
    ),
    Target(
        "leakage_residual(u1)",
        "u1",
        lambda v: E.leakage_residual(np.full(50, 79.0), v, 80.0),
        residual_finite,
    ),
    Target(
        "leakage_residual(noise_std)",
        "noise_std",
        lambda v: E.leakage_residual(np.full(50, 79.0), 2e-4, 80.0, noise_std=v),
        residual_finite,
    ),
    Target(
        "friction_residual(dt)",
        "dt",
        lambda v: E.friction_residual(np.linspace(0, 0.01, 200), np.full(200, 60.0), dt=v),
        residual_finite,
    ),
    Target(
        "friction_residual(window)",
        "window",
        lambda v: E.friction_residual(np.linspace(0, 0.01, 200), np.full(200, 60.0), window=v),
        residual_finite,
    ),
    # detectors: constructors, then a run and an update
    *[_det(D.CUSUM, a) for a in ("k", "h", "mu0", "sigma")],
    *[_det(D.EWMA, a) for a in ("lam", "L", "mu0", "sigma")],
    *[_det(D.GLRCUSUM, a, **({} if a == "window" else {"window": 20})) for a in ("window", "h")],
    _det(D.GLRCUSUM, "sigma", window=20),
    *[_det(D.VarianceCUSUM, a) for a in ("ratio", "h", "sigma")],
    *[_det(D.WindowedGLRT, a, window=40) for a in ("n0_min", "n0_max", "threshold", "var_floor")],
    _det(D.WindowedGLRT, "window"),
    _det(D.FixedThresholdGLRT, "threshold", window=40),
    *[_det(D.AdaptiveGLRT, a, window=40) for a in ("delta", "h", "gamma0", "h1", "h2")],
    *[_det(D.HysteresisAlarm, a) for a in ("h1", "h2")],
    *[
        Target(f"{cls.__name__}.run(x)", "x", _run_of(cls), nothing, arrays)
        for cls in (D.CUSUM, D.EWMA, D.VarianceCUSUM)
    ],
    Target(
        "GLRCUSUM.run(x)",
        "x",
        lambda v: _no_nan(D.GLRCUSUM(window=20).run(v).statistic),
        nothing,
        arrays,
    ),
    Target(
        "GLRCUSUM(window=None).run(x)",
        "x",
        lambda v: _no_nan(D.GLRCUSUM(window=None).run(v).statistic),
        nothing,
        arrays,
    ),
    Target(
        "WindowedGLRT.run(x)",
        "x",
        lambda v: _no_nan(D.WindowedGLRT(window=40).run(v).statistic),
        nothing,
        arrays,
    ),
    Target(
        "AdaptiveGLRT.run(x)",
        "x",
        lambda v: _no_nan(D.AdaptiveGLRT(window=40).run(v).statistic),
        nothing,
        arrays,
    ),
    *[
        Target(f"{cls.__name__}.update(x)", "x", _update_of(cls), number_not_nan)
        for cls in (D.CUSUM, D.EWMA, D.GLRCUSUM, D.VarianceCUSUM, D.AdaptiveGLRT)
    ],
    Target(
        "glrt_scan(x)", "x", lambda v: _no_nan(D.glrt_scan(v, 2, 40).statistic), nothing, arrays
    ),
    Target("glrt_scan(n0_min)", "n0_min", lambda v: D.glrt_scan(STREAM, v, 40), nothing, sizes),
    Target("glrt_scan(n0_max)", "n0_max", lambda v: D.glrt_scan(STREAM, 2, v), nothing, sizes),
    Target(
        "glrt_statistic(n0)", "n0", lambda v: D.glrt_statistic(STREAM, v), number_not_nan, sizes
    ),
    # thresholds and run lengths
    Target(
        "threshold_for_pfa(pfa)",
        "pfa",
        lambda v: D.threshold_for_pfa(v, n_samples=100),
        number_not_nan,
    ),
    Target(
        "threshold_for_pfa(n_samples)",
        "n_samples",
        lambda v: D.threshold_for_pfa(0.01, n_samples=v),
        number_not_nan,
        sizes,
    ),
    Target(
        "threshold_for_pfa(n_sim)",
        "n_sim",
        lambda v: D.threshold_for_pfa(0.1, n_samples=50, method="monte_carlo", n_sim=v, seed=0),
        number_not_nan,
        sizes,
    ),
    Target(
        "threshold_for_pfa(monte_carlo pfa)",
        "pfa",
        lambda v: D.threshold_for_pfa(v, n_samples=50, method="monte_carlo", seed=0),
        number_not_nan,
    ),
    Target(
        "pfa_for_threshold(threshold)",
        "threshold",
        lambda v: D.pfa_for_threshold(v, n_samples=100),
        number_finite,
    ),
    Target(
        "threshold_for_arl(arl0)",
        "arl0",
        lambda v: D.threshold_for_arl(D.CUSUM(), v),
        number_not_nan,
    ),
    *[
        Target(
            f"cusum_arl({a})",
            a,
            _cusum_arl_with(a),
            number_not_nan,
        )
        for a in ("k", "h", "shift", "scale")
    ],
    Target(
        "cusum_arl(n_states)", "n_states", lambda v: D.cusum_arl(n_states=v), number_not_nan, sizes
    ),
    Target(
        "arl_estimate(run_lengths)",
        "run_lengths",
        lambda v: D.arl_estimate(v),
        nothing,
        arrays,
    ),
    Target(
        "arl_estimate(confidence)",
        "confidence",
        lambda v: D.arl_estimate([10, 20, 30], v),
        frame_no_nan,
    ),
    Target(
        "choose_stop_rule(alpha)",
        "alpha",
        lambda v: choose_stop_rule(_TRACE, alpha=v),
        nothing,
    ),
    Target(
        "choose_stop_rule(level)",
        "level",
        lambda v: choose_stop_rule(_TRACE, level=v),
        nothing,
    ),
    Target(
        "DecisionTrace.first_isolation(confidence)",
        "confidence",
        lambda v: _TRACE.first_isolation(v, 5),
        nothing,
    ),
    Target(
        "DecisionTrace.first_isolation(min_dwell)",
        "min_dwell",
        lambda v: _TRACE.first_isolation(0.9, v),
        nothing,
        sizes,
    ),
    Target(
        "fit_belief_map(belief)",
        "belief",
        lambda v: fit_belief_map(v, np.zeros(np.shape(v)[0] if np.ndim(v) else 1, dtype=int)),
        nothing,
        arrays,
    ),
    Target(
        "reliability(bins)",
        "bins",
        lambda v: reliability(np.full((3, 2), 0.5), np.array([0, 1, 0]), bins=v),
        nothing,
        sizes,
    ),
    Target("run_lengths(alarm)", "alarm", lambda v: D.run_lengths(v), nothing, arrays),
    Target(
        "detection_metrics(alarm)",
        "alarm",
        lambda v: D.detection_metrics(v, []),
        nothing,
        arrays,
    ),
    Target(
        "detection_metrics(dt)",
        "dt",
        lambda v: D.detection_metrics(STREAM > 2, [(100, 200)], dt=v),
        nothing,
    ),
    Target(
        "detection_metrics(grace)",
        "grace",
        lambda v: D.detection_metrics(STREAM > 2, [(100, 200)], grace=v),
        nothing,
    ),
    # validation
    Target("validate_residual(x)", "x", lambda v: V.validate_residual(v), report_finite, arrays),
    Target("validate_residual(fs)", "fs", lambda v: V.validate_residual(STREAM, v), report_finite),
    Target(
        "validate_residual(alpha)",
        "alpha",
        lambda v: V.validate_residual(STREAM, alpha=v),
        report_finite,
    ),
    Target(
        "validate_residual(lags)",
        "lags",
        lambda v: V.validate_residual(STREAM, lags=v),
        report_finite,
        sizes,
    ),
]


def contract(target: Target, value: Any) -> None:
    """The call returns (and passes the target's check) or names the argument it refuses."""
    try:
        out = target.call(value)
    except (ValueError, TypeError) as e:
        assert target.arg in str(e), (
            f"{target.name} with {value!r}: {type(e).__name__} not naming {target.arg!r}: {e}"
        )
        return
    try:
        target.check(out)
    except (ValueError, E.SimulationError):
        # Accepted alone but refused in use: a fault whose total leakage turns negative is a
        # ValueError of simulate, an absurd one a SimulationError saying where it diverged.
        return


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_public_numeric_arguments_give_a_result_or_name_themselves(
    target: Target, data: st.DataObject
) -> None:
    contract(target, data.draw(target.values(), label=target.arg))


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
def test_every_special_value(target: Target) -> None:
    """The fixed edge values, each one, for every target (what hypothesis may not draw)."""
    pool = SPECIAL_ARRAYS + SPECIAL_SCALARS if target.values is arrays else SPECIAL_SCALARS
    for value in pool:
        contract(target, value)


# -- the defects this fuzz found, one regression test each -------------------------------------

HUGE_INT = 10**400  # beyond the float range: float() raises OverflowError


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: E.simulate(HUGE_INT, valve=2e-4), "duration"),
        (lambda: E.simulate(0.05, valve=HUGE_INT), "valve"),
        (lambda: E.LeakageFault(0.0, HUGE_INT), "magnitude"),
        (lambda: E.NHMSParameters(M=HUGE_INT), "M"),
        (lambda: E.PlantUncertainty(std={"cL": HUGE_INT}), "cL"),
        (lambda: E.steady_state(HUGE_INT, 80.0), "x_v"),
        (lambda: E.simulate_batch(0.01, valve=2e-4, n_runs=HUGE_INT), "n_runs"),
        (lambda: D.CUSUM(k=HUGE_INT).run(STREAM), "k"),
        (lambda: D.CUSUM().update(HUGE_INT), "x"),
        (
            lambda: D.threshold_for_pfa(0.1, n_samples=50, method="monte_carlo", n_sim=HUGE_INT),
            "n_sim",
        ),
        (lambda: V.validate_residual([HUGE_INT] + [0.0] * 99), "x"),
        (lambda: V.validate_residual(STREAM, fs=HUGE_INT), "fs"),
        (lambda: V.validate_residual(STREAM, lags=HUGE_INT), "lags"),
    ],
)
def test_integers_beyond_the_float_range_are_value_errors(
    call: Callable[[], object], name: str
) -> None:
    with pytest.raises(ValueError, match=name):
        call()


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: D.threshold_for_pfa(0.01, n_samples=2**31), "n_samples"),
        (lambda: D.pfa_for_threshold(5.0, n_samples=2**40), "n_samples"),
        (lambda: D.WindowedGLRT(window=2**31).run(STREAM), "window"),
        (lambda: D.GLRCUSUM(window=2**31).run(STREAM), "window"),
        (lambda: D.cusum_arl(n_states=2**31), "n_states"),
    ],
)
def test_sizes_that_would_exhaust_memory_are_refused_up_front(
    call: Callable[[], object], name: str
) -> None:
    # each allocated O(size) arrays first (16 GiB at 2**31) and died in a MemoryError
    with pytest.raises(ValueError, match=name):
        call()


def test_pfa_for_threshold_at_extreme_thresholds() -> None:
    # 5e-324 gave NaN; 2**31 tried to allocate 15.6 GiB of blocks; 1e153 a bincount error
    cases: list[dict[str, Any]] = [{"n_samples": 100}, {"n_samples": 100, "known_jump": True}]
    for kw in cases:
        assert D.pfa_for_threshold(5e-324, **kw) == 1.0
        for c in (2.0**31, 1e153, 1e308):
            assert D.pfa_for_threshold(c, **kw) == 0.0
        p = [D.pfa_for_threshold(c, **kw) for c in (1e-300, 1.0, 10.0, 30.0, 100.0)]
        assert all(0.0 <= a <= 1.0 for a in p) and p == sorted(p, reverse=True)
    assert math.copysign(1.0, D.pfa_for_threshold(1e308, n_samples=100)) == 1.0  # not -0.0


def test_cusum_arl_at_extreme_scales() -> None:
    # h = 1e308 and a subnormal scale raised OverflowError / ZeroDivisionError
    assert D.cusum_arl(h=1e308) == math.inf
    assert D.cusum_arl(scale=5e-324) == math.inf  # in control, noiseless: never alarms
    # noiseless with drift 3 - 0.5 per sample: S_n = 2.5 n first exceeds h = 4 at n = 2
    assert D.cusum_arl(0.5, 4.0, 3.0, scale=1e-310, two_sided=False) == 2.0
    assert D.cusum_arl(0.5, 4.0, 3.0, scale=5e-324) == 2.0


def test_steady_state_at_extreme_pressure_is_finite() -> None:
    prm = E.NHMSParameters()
    y, _, p_l, _ = E.steady_state(2e-4, 1e308, prm)
    assert math.isfinite(y) and y == pytest.approx(prm.A / (10.0 * prm.k) * p_l)


@pytest.mark.parametrize("cL", [1e300, 1e307, 1e308])
def test_steady_state_with_a_huge_leakage_holds_no_pressure(cL: float) -> None:
    # 2 cL p overflowed to inf/inf = NaN, and the error blamed the rest position
    _, _, p_l, _ = E.steady_state(2e-4, 80.0, E.NHMSParameters(cL=cL))
    assert 0.0 <= p_l < 1e-12


@pytest.mark.parametrize("kq", [1e300, 1e308])
def test_steady_state_with_a_huge_valve_gain_holds_the_supply(kq: float) -> None:
    from nhms_env.model import steady_pressure

    assert steady_pressure(2e-4, 80.0, 1e-11, kq) == pytest.approx(80.0, rel=1e-12)


def test_tiny_alpha_gives_an_unbounded_interval_not_a_zero_division() -> None:
    rep = V.validate_residual(STREAM - STREAM.mean(), alpha=5e-324)
    assert isinstance(rep, V.ResidualReport)
    assert rep.normality.sigma.high == math.inf and math.isfinite(rep.normality.sigma.low)


def test_grace_beyond_the_record_covers_the_record() -> None:
    alarm = STREAM > 2.0
    huge = D.detection_metrics(alarm, [(100, 200)], grace=1e308)
    whole = D.detection_metrics(alarm, [(100, 200)], grace=len(alarm) * 1e-3)
    assert huge.to_frame().equals(whole.to_frame())


def test_monte_carlo_pfa_too_small_for_the_budget_names_pfa() -> None:
    with pytest.raises(ValueError, match="pfa"):
        D.threshold_for_pfa(5e-324, n_samples=50, method="monte_carlo", seed=0)


@pytest.mark.parametrize("window", [1e308, math.inf, math.nan, "a", 2**31, -1.0])
def test_friction_residual_window_is_checked(window: Any) -> None:
    y1, y2 = np.linspace(0, 0.01, 200), np.full(200, 60.0)
    with pytest.raises(ValueError, match="window"):
        E.friction_residual(y1, y2, window=window)


def test_arl_estimate_names_run_lengths() -> None:
    bads: list[Any] = ["abc", [1 + 2j], {}, object()]
    for bad in bads:
        with pytest.raises(ValueError, match="run_lengths"):
            D.arl_estimate(bad)


def test_batch_size_errors_name_n_runs_and_seeds() -> None:
    with pytest.raises(ValueError, match="n_runs"):
        E.simulate_batch(0.01, valve=2e-4, n_runs=2**31)
    with pytest.raises(ValueError, match="seeds"):
        E.simulate_batch(0.01, valve=2e-4, seeds=[])


# -- malformed files nhms reads back: manifests and checkpoints --------------------------------

_SHA = "0" * 64


def _manifest(files: str) -> str:
    return '{"format": "nhms-output", "files": ' + files + "}"


def _entry(name: str, size: str) -> str:
    return f'"{name}": {{"size": {size}, "sha256": "{_SHA}"}}'


manifest_texts = st.one_of(
    st.integers(1, 200_000).map(lambda d: _manifest("[" * d + "]" * d)),  # nested 2e5 deep
    st.sampled_from(["1e400", "-1", "1.5", "true", "NaN", "Infinity", '"1"', "1" * 5000]).map(
        lambda v: _manifest("{" + _entry("a", v) + "}")  # sizes overflowing or not integers
    ),
    st.just(_manifest("{" + _entry("a", "1") + ", " + _entry("a", "1") + "}")),  # duplicate
    st.binary(max_size=300).map(lambda b: b.decode("latin-1")),
    st.sampled_from(["../a", "/etc/passwd", "", ".", "a/../../b"]).map(
        lambda rel: _manifest("{" + _entry(rel, "1") + "}")
    ),
)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=manifest_texts)
def test_a_malformed_manifest_is_a_value_error_naming_out(tmp_path: Any, text: str) -> None:
    from nhms_env.experiments import check_output_dir
    from nhms_env.experiments._output import MARKER

    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    (out / "a").write_text("a")
    (out / MARKER).write_text(text, encoding="latin-1")
    with pytest.raises(ValueError, match="--out"):
        check_output_dir(out, force=True)


@pytest.fixture(scope="module")
def checkpoint_dir(tmp_path_factory: pytest.TempPathFactory) -> Any:
    from nhms_env.experiments.montecarlo import BenchmarkConfig, run_chunk
    from nhms_env.experiments.montecarlo._checkpoint import save
    from nhms_env.experiments.montecarlo._config import tasks

    cfg = BenchmarkConfig.from_names(
        runs=2, chunk_size=1, scenarios="fault_free", detectors="cusum"
    )
    path = tmp_path_factory.mktemp("ckpt") / "b.checkpoint"
    save(path, cfg, [run_chunk(tasks(cfg)[0])])
    return cfg, path


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_a_damaged_checkpoint_is_a_value_error_naming_it(
    checkpoint_dir: Any, data: st.DataObject
) -> None:
    """Chunks cut short or overwritten (even with a manifest that agrees), indexes with a
    chunk twice, deep or overflowing JSON: a ValueError naming the checkpoint, never more."""
    import shutil
    import tempfile
    from pathlib import Path

    from nhms_env.experiments.montecarlo._checkpoint import load

    cfg, source = checkpoint_dir
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "b.checkpoint"
        shutil.copytree(source, path)
        _damage(path, data)
        try:
            load(path, cfg)
        except ValueError as exc:
            assert str(path) in str(exc), exc


def _damage(path: Any, data: st.DataObject) -> None:
    import hashlib
    import json

    from nhms_env.experiments._output import MARKER

    name = data.draw(st.sampled_from(sorted(p.name for p in path.iterdir() if p.name != MARKER)))
    raw = (path / name).read_bytes()
    how = data.draw(st.sampled_from(["truncate", "overwrite", "twice", "json"]))
    if how == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif how == "overwrite":
        at = data.draw(st.integers(0, len(raw) - 1))
        raw = raw[:at] + data.draw(st.binary(min_size=1, max_size=64)) + raw[at + 64 :]
    elif how == "twice":
        index = json.loads((path / "checkpoint.json").read_text())
        name, index["chunks"] = "checkpoint.json", index["chunks"] * 2
        raw = json.dumps(index).encode()
    else:
        name = "checkpoint.json"
        deep = "[" * 100_000 + "]" * 100_000
        raw = data.draw(st.sampled_from([deep, '{"finished_chunks": 1e400}'])).encode()
    (path / name).write_bytes(raw)
    if data.draw(st.booleans()):  # a manifest that agrees: the reader itself must refuse
        manifest = json.loads((path / MARKER).read_text())
        manifest["files"][name] = {"size": len(raw), "sha256": hashlib.sha256(raw).hexdigest()}
        (path / MARKER).write_text(json.dumps(manifest))
