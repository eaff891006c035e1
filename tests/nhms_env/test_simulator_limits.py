"""Issue 10 at the simulator's edges: sizes estimated up front, and every bad argument a
ValueError that names it (never a hang, a MemoryError, an OverflowError or a silent inf)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nhms_env.simulator as sim
from nhms_env import (
    FrictionFault,
    LeakageFault,
    NHMSParameters,
    NHMSStepper,
    SensorFault,
    SensorNoise,
    friction_residual,
    friction_steady,
    leakage_residual,
    rhs,
    simulate,
    simulate_batch,
    steady_state,
    valve_flow,
)

BASE = NHMSParameters.with_base_leakage()


def _bad(value: object) -> Any:
    """A deliberately ill-typed argument: the hints exclude it, the test checks its refusal."""
    return value


@pytest.mark.parametrize(
    ("call", "needles"),
    [
        # 1e9 samples: hung for minutes before (a 128 GB allocation)
        (lambda: simulate(1e6, valve=2e-4), ("duration/dt", "samples", "limit")),
        (lambda: simulate(1e7, valve=2e-4), ("duration", "1e+06")),
        # spun in compiled code: t + h == t at 1e308 s
        (lambda: simulate(1e308, dt=5e307, valve=2e-4), ("duration", "at most")),
        (lambda: simulate(1.0, dt=5e-324, valve=2e-4), ("duration / dt",)),
        (lambda: simulate_batch(20.0, valve=2e-4, n_runs=10**12), ("runs", "limit")),
        (lambda: sim.simulate_reference(1e6, valve=2e-4), ("duration/dt", "limit")),
    ],
)
def test_sizes_are_refused_before_anything_is_allocated(
    call: Callable[[], Any], needles: tuple[str, ...]
) -> None:
    with pytest.raises(ValueError) as exc:
        call()
    for needle in needles:
        assert needle in str(exc.value)


def test_memory_limit_is_a_setting_and_the_message_gives_size_and_limit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sim, "MEMORY_LIMIT", 8 * 16 * 999)  # just below 1000 samples
    with pytest.raises(ValueError, match=r"1000 samples would allocate about 128 kB.*127.9"):
        simulate(1.0, valve=2e-4)
    simulate(0.999, valve=2e-4)  # fits
    with pytest.raises(ValueError, match="3 runs x 1000 samples"):
        simulate_batch(1.0, valve=2e-4, n_runs=3)


def test_event_times_far_beyond_the_run_do_not_overflow() -> None:
    # OverflowError in the schedule ("nhms simulate --leak 0,0.1,1e308")
    tr = simulate(0.1, valve=2e-4, params=BASE, faults=[LeakageFault(0.0, 0.1, ramp=1e308)])
    assert np.isfinite(tr.pL).all()
    tr = simulate(0.1, valve=2e-4, params=BASE, faults=[LeakageFault(1e308, 0.1)])
    assert not tr.fault_active.any()


def test_integrator_reports_a_step_that_cannot_advance_time() -> None:
    from nhms_env import _integrator as _ig
    from nhms_env._schedule import identity_row

    x = np.array([0.0, 0.0, 10.0, 0.0])
    P = BASE.as_array()
    seg_t = np.array([0.0])
    seg_v = identity_row()[None]
    atol = sim.ATOL
    # at t = 1e300 a step of 1e-3 s does not change t: the kernel must return, not spin
    st_, _, _, _ = _ig.advance(
        x, 1e300, 1e300 * (1 + 1e-15), 2e-4, 80.0, P, seg_t, seg_v, 1, 0, 1e-3, 1e-6, atol
    )
    assert st_ == _ig.STEP_TOO_SMALL


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: simulate(0.01, valve=_bad(2e-4 + 0j)), "valve"),
        (lambda: simulate(0.01, valve=np.full(10, 2e-4, dtype=complex)), "valve"),
        (lambda: simulate(0.01, valve=2e-4, supply=_bad([80.0 + 1j] * 10)), "supply"),
        (lambda: simulate(0.01, valve=lambda t: 2e-4 + 0j * t), "valve"),
        (lambda: simulate(0.01, valve=2e-4, initial_state=_bad({})), "initial_state"),
        (lambda: simulate(0.01, valve=2e-4, initial_state=_bad("abcd")), "initial_state"),
        (
            lambda: simulate(0.01, valve=2e-4, initial_state=_bad([0, 0, 1j, 0])),
            "initial_state",
        ),
        (
            lambda: simulate_batch(0.01, valve=2e-4, n_runs=2, initial_state=_bad(0.0)),
            "initial_state",
        ),
        (
            lambda: simulate_batch(0.01, valve=2e-4, n_runs=2, initial_state=_bad({})),
            "initial_state",
        ),
        (lambda: simulate_batch(0.01, valve=2e-4, noise=_bad([SensorNoise(), "x"])), "noise"),
        (lambda: simulate_batch(0.01, valve=2e-4, params=_bad([BASE, 3.0])), "params"),
        (lambda: simulate_batch(0.01, valve=2e-4, seeds=_bad(5)), "seeds"),
        (lambda: steady_state("a", 80), "x_v"),  # type: ignore[arg-type]
        (lambda: steady_state(2e-4, 80 + 1j), "p"),  # type: ignore[arg-type]
        (lambda: rhs(0.0, np.array([0, 0, 1j, 0]), 1e-4, 80.0), "state"),
        (lambda: valve_flow(_bad(1e-4j), 80.0, 10.0), "x_v"),
        (lambda: friction_steady(np.array([1j])), "v"),
        (lambda: leakage_residual(np.ones(10) * (1 + 0j), 1e-4, 80.0), "y2"),
        (lambda: friction_residual(np.ones(100), np.ones(100) * 1j), "y2"),
        (lambda: SensorNoise(pressure_std=1e308), "pressure_std"),
        (lambda: SensorNoise(position_std=1j), "position_std"),  # type: ignore[arg-type]
        (lambda: NHMSStepper(1).step(np.array([1e-4 + 0j]), np.array([80.0])), "valve"),
    ],
)
def test_bad_values_are_value_errors_naming_the_argument(
    call: Callable[[], Any], name: str
) -> None:
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()


def test_numpy_integers_are_real_numbers() -> None:
    # numpy integers are real numbers: NHMSParameters(M=np.int64(41)) is accepted
    np_: Any = np  # the hints say int/float; numpy scalars are what this test passes
    prm = NHMSParameters(M=np_.int64(41), k=np_.int32(11400))
    assert prm.M == 41.0 and isinstance(prm.M, float)
    nz = SensorNoise(position_std=np_.int64(0), pressure_std=np_.float32(0.1))
    assert nz.position_std == 0.0 and isinstance(nz.position_std, float)
    f = LeakageFault(np_.int64(1), np_.int32(1))
    assert f.start == 1.0
    simulate(np_.int64(1), dt=np.float64(1e-3), valve=np_.int64(0), noise=nz, params=prm)


def test_bounded_noise_never_puts_inf_into_the_measurement() -> None:
    nz = SensorNoise(pressure_std=1e4, position_std=10.0)
    tr = simulate(0.5, valve=2e-4, noise=nz, seed=0)
    assert np.isfinite(tr.y2).all() and np.isfinite(tr.y1).all()


def test_sensor_fault_overflow_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="pressure_sensor fault"):
        simulate(2.0, valve=2e-4, faults=[SensorFault("pressure", 0.0, bias=1e308, drift=1e308)])


_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.complex_numbers(max_magnitude=1e10),
    st.booleans(),
    st.text(max_size=3),
    st.none(),
)


@settings(max_examples=150, deadline=None)
@given(duration=_numbers, dt=_numbers, valve=_numbers, supply=_numbers)
def test_fuzz_simulate_gives_a_result_or_a_named_value_error(
    duration: Any, dt: Any, valve: Any, supply: Any
) -> None:
    kw = {"duration": duration, "dt": dt, "valve": valve, "supply": supply}
    try:
        tr = simulate(duration, dt=dt, valve=valve, supply=supply, noise=None)
    except ValueError as exc:
        msg = str(exc)
        assert any(k in msg for k in kw), msg
    except sim.SimulationError:
        pass  # a valid but diverging plant (e.g. reversed flow at a huge supply) is reported
    else:
        assert np.isfinite(tr.pL).all()


@settings(max_examples=80, deadline=None)
@given(
    field=st.sampled_from(["M", "k", "beta", "cL", "Fc", "Fs", "vs"]),
    value=_numbers,
    noise_field=st.sampled_from(["position_std", "pressure_std"]),
    noise_value=_numbers,
)
def test_fuzz_parameters_and_noise(
    field: str, value: Any, noise_field: str, noise_value: Any
) -> None:
    for ctor, name, v in ((NHMSParameters, field, value), (SensorNoise, noise_field, noise_value)):
        try:
            obj = ctor(**{name: v})
        except ValueError as exc:
            assert name in str(exc) or "Fs" in str(exc)
        else:
            got = getattr(obj, name)
            assert isinstance(got, float) and math.isfinite(got)


def test_cli_refuses_sizes_with_one_line(nhms: Callable[..., Any], tmp_path: Path) -> None:
    for args, needle in (
        (("--duration", "1e7"), "duration"),  # a clear error, not a MemoryError traceback
        (("--duration", "1e308", "--dt", "5e307"), "duration"),  # spun ignoring SIGINT
    ):
        r = nhms("simulate", *args, "--out", str(tmp_path / "o"), cwd=tmp_path)
        r.assert_user_error(needle)
        assert not (tmp_path / "o").exists()
    r = nhms("simulate", "--leak", "0,0.1,1e308", "--duration", "1", "--out", str(tmp_path / "l"))
    assert r.returncode == 0, r.stderr  # was an OverflowError traceback in the schedule


def test_friction_fault_multipliers_accept_numpy_numbers() -> None:
    np_: Any = np  # the hints say int/float; numpy scalars are what this test passes
    f = FrictionFault(np_.float32(1.0), coulomb=np_.int64(2))
    assert f.coulomb == 2.0
