"""Fault kinds declared as data: any target and mode, in every loop, and the docs' example."""

from __future__ import annotations

import math
import pickle
import re
from dataclasses import FrozenInstanceError
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nhms_env import (
    Fault,
    LeakageFault,
    NHMSParameters,
    NHMSStepper,
    SensorFault,
    simulate,
    simulate_batch,
    simulate_reference,
)
from nhms_env.envs import FaultSampler
from nhms_env.faults import BUILTIN_FAULTS, TARGETS
from nhms_env.params import PARAMETER_NAMES

DOC = Path(__file__).resolve().parents[2] / "docs" / "faults.md"
PRM = NHMSParameters.with_base_leakage()


class BulkModulusFault(Fault):
    target = "beta"
    mode = "scale"
    magnitudes = (0.5, 0.8)


class ValveBiasFault(Fault):
    target = "valve"
    mode = "add"
    unit = "m"


def _kind(target: str, mode: str) -> type[Fault]:
    return type(f"{target.title()}{mode.title()}Fault", (Fault,), {"target": target, "mode": mode})


def test_docs_example_runs() -> None:
    """The "Adding a fault type" snippet of docs/faults.md, as written there."""
    section = DOC.read_text(encoding="utf-8").split("## Adding a fault type", 1)[1]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1
    exec(compile(blocks[0], str(DOC), "exec"), {"__name__": "faults_doc"})


def test_readme_links_the_faults_page() -> None:
    readme = (DOC.parents[1] / "README.md").read_text(encoding="utf-8")
    assert "docs/faults.md" in readme


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    name=st.sampled_from([n for n in PARAMETER_NAMES if n not in ("Fc", "Fs")]),
    mode=st.sampled_from(["add", "scale"]),
    size=st.floats(0.05, 0.5),
)
def test_a_fault_from_the_start_is_the_changed_plant(name: str, mode: str, size: float) -> None:
    """On any parameter, a fault present from t = 0 simulates bit for bit as the plant with
    that parameter changed (rest state, dynamics and noise)."""
    base = getattr(PRM, name)
    if mode == "scale":
        m, changed = 1.0 + size, base * (1.0 + size)
    else:
        m = size * max(base, 1e-3)
        changed = base * 1.0 + m
    kind = _kind(name, mode)
    a = simulate(0.2, valve=2e-4, params=PRM, faults=[kind(0.0, m)], seed=5)
    b = simulate(0.2, valve=2e-4, params=PRM.replace(**{name: changed}), seed=5)
    for s in ("y", "v", "pL", "z", "y1", "y2"):
        np.testing.assert_array_equal(getattr(a, s), getattr(b, s), err_msg=s)


@pytest.mark.parametrize("name", ["Fc", "Fs"])
def test_friction_forces_one_at_a_time(name: str) -> None:
    m = 1.2 if name == "Fs" else 0.8  # keeps Fs >= Fc for the changed plant
    a = simulate(0.2, valve=2e-4, params=PRM, faults=[_kind(name, "scale")(0.0, m)], seed=5)
    b = simulate(0.2, valve=2e-4, params=PRM.replace(**{name: getattr(PRM, name) * m}), seed=5)
    np.testing.assert_array_equal(a.pL, b.pL)
    np.testing.assert_array_equal(a.y, b.y)


def test_input_targets_are_the_changed_commands() -> None:
    a = simulate(0.3, valve=2e-4, params=PRM, faults=[ValveBiasFault(0.0, 5e-5)], seed=2)
    b = simulate(0.3, valve=2e-4 + 5e-5, params=PRM, seed=2)
    np.testing.assert_array_equal(a.pL, b.pL)
    np.testing.assert_array_equal(a.x_v, b.u1)
    supply = _kind("supply", "scale")
    c = simulate(0.3, valve=2e-4, params=PRM, faults=[supply(0.0, 0.9)], seed=2)
    d = simulate(0.3, valve=2e-4, supply=80.0 * 0.9, params=PRM, seed=2)
    np.testing.assert_array_equal(c.pL, d.pL)


def test_measurement_targets() -> None:
    y2_bias, y2_gain, y1_noise = _kind("y2", "add"), _kind("y2", "scale"), _kind("y1", "noise")
    ref = simulate(0.5, valve=2e-4, params=PRM, seed=4)
    bias = simulate(0.5, valve=2e-4, params=PRM, faults=[y2_bias(0.2, 0.7)], seed=4)
    builtin = simulate(
        0.5, valve=2e-4, params=PRM, faults=[SensorFault("pressure", 0.2, bias=0.7)], seed=4
    )
    np.testing.assert_array_equal(bias.y2, builtin.y2)
    np.testing.assert_array_equal(bias.pL, ref.pL)  # the plant does not see a sensor
    k = bias.t >= 0.2
    np.testing.assert_allclose(bias.y2[k] - ref.y2[k], 0.7, rtol=1e-12)
    quiet = simulate(0.5, valve=2e-4, params=PRM, faults=[y2_gain(0.2, 1.1)], noise=None)
    np.testing.assert_allclose(quiet.y2[k], 1.1 * quiet.pL[k], rtol=1e-15)
    np.testing.assert_array_equal(quiet.y2[~k], quiet.pL[~k])
    loud = simulate(0.5, valve=2e-4, params=PRM, faults=[y1_noise(0.0, 3.0)], seed=4)
    np.testing.assert_allclose(loud.y1 - loud.y, 3.0 * (ref.y1 - ref.y), atol=1e-15)  # y ~ 1 m


def test_a_ramp_on_any_target_matches_the_reference() -> None:
    """Ramps on targets other than c_L take every stage at its own time; the result agrees
    with scipy's Radau as closely as the fault-free run does."""
    valve = lambda t: 2e-4 + 1e-4 * np.sin(2 * np.pi * 5 * t)  # noqa: E731
    free = simulate(0.6, valve=valve, params=PRM, noise=None)
    err0 = np.abs(free.pL - simulate_reference(0.6, valve=valve, params=PRM)[2]).max()
    mass = _kind("M", "add")
    for faults in (
        [BulkModulusFault(0.1, 0.5, end=0.5, ramp=0.2)],
        [_kind("valve", "scale")(0.1, 0.5, ramp=0.3)],
        [mass(0.1, 30.0, ramp=0.3)],
    ):
        tr = simulate(0.6, valve=valve, params=PRM, faults=faults, noise=None)
        ref = simulate_reference(0.6, valve=valve, params=PRM, faults=faults)
        assert np.abs(tr.pL - ref[2]).max() <= 3 * err0 + 1e-9, faults
        assert np.abs(tr.pL - free.pL).max() > 100 * err0  # the fault did something


def test_batch_stepper_and_env_agree() -> None:
    f = [BulkModulusFault(0.1, 0.6, ramp=0.05)]
    one = simulate(0.3, valve=2e-4, params=PRM, faults=f, noise=None)
    batch = simulate_batch(0.3, valve=2e-4, params=PRM, faults=[[], f], noise=None)
    np.testing.assert_array_equal(batch.pL[1], one.pL)
    st_ = NHMSStepper(1)
    st_.configure(0, params=PRM, faults=f, valve=2e-4)
    for k in range(1, 300):
        st_.step(np.array([2e-4]), np.array([80.0]))
        assert st_.state[0, 2] == one.pL[k]
    assert st_.effective()["beta"][0] == pytest.approx(0.6 * PRM.beta)
    assert st_.effective()["Vt"][0] == PRM.Vt


def test_declarations_are_checked() -> None:
    with pytest.raises(ValueError, match="target must be one of"):
        _kind("bogus", "add")
    with pytest.raises(ValueError, match="mode must be one of"):
        _kind("beta", "double")
    with pytest.raises(ValueError, match="mode 'noise' needs a target in"):
        _kind("beta", "noise")
    with pytest.raises(TypeError, match="declares no target"):
        Fault(0.0, 1.0)
    with pytest.raises(ValueError, match=r"BulkModulusFault\.magnitude must be in \[0, inf\]"):
        BulkModulusFault(0.0, -0.5)
    with pytest.raises(ValueError, match=r"ValveBiasFault\.magnitude must be finite in m"):
        ValveBiasFault(0.0, math.inf)
    with pytest.raises(ValueError, match=r"BulkModulusFault\.end"):
        BulkModulusFault(1.0, 0.5, end=0.5)
    with pytest.raises(ValueError, match=r"BulkModulusFault\.ramp must be >= 0"):
        BulkModulusFault(1.0, 0.5, ramp=-1.0)


def test_a_plant_made_unphysical_is_a_value_error() -> None:
    with pytest.raises(ValueError, match=r"plant's beta 0 at t = 0.1 s.*beta must stay"):
        simulate(0.3, valve=2e-4, params=PRM, faults=[BulkModulusFault(0.1, 0.0)])
    with pytest.raises(ValueError, match=r"plant's M -10 .*M must stay finite and > 0"):
        simulate(0.3, valve=2e-4, params=PRM, faults=[_kind("M", "add")(0.1, -51.0)])
    with pytest.raises(ValueError, match="both ramp a scale of beta"):
        simulate(
            0.3,
            valve=2e-4,
            faults=[BulkModulusFault(0.1, 0.5, ramp=0.1), BulkModulusFault(0.15, 0.5, ramp=0.1)],
        )
    with pytest.raises(ValueError, match="push the applied valve"):
        simulate(0.3, valve=2e-4, faults=[ValveBiasFault(0.1, 0.05)])


def test_user_kinds_are_frozen_values() -> None:
    f = BulkModulusFault(0.5, 0.7, end=2.0)
    assert f == BulkModulusFault(0.5, 0.7, 2.0) and f != BulkModulusFault(0.5, 0.8, 2.0)
    assert hash(f) == hash(BulkModulusFault(0.5, 0.7, 2.0))
    assert repr(f) == "BulkModulusFault(start=0.5, magnitude=0.7, end=2.0, ramp=0.0)"
    assert pickle.loads(pickle.dumps(f)) == f
    with pytest.raises(FrozenInstanceError):
        f.magnitude = 1.0
    assert f.label == "bulk_modulus" and ValveBiasFault.name == "valve_bias"
    assert f.event_times() == (0.5, 2.0)
    assert BulkModulusFault(0.5, 0.7, ramp=0.3).event_times() == (0.5, 0.8)


def test_builtin_declarations() -> None:
    names = [k.name for k in BUILTIN_FAULTS]
    assert names == [
        "leakage",
        "friction",
        "position_sensor",
        "pressure_sensor",
        "valve_actuator",
        "supply_actuator",
    ]
    assert LeakageFault.target == "cL" and LeakageFault.mode == "add"
    assert all(set(k.targets) <= set(TARGETS) for k in BUILTIN_FAULTS)
    for k in BUILTIN_FAULTS:  # each kind builds its class's fault with its range's magnitude
        assert k.magnitudes is not None
        f = k.make(0.25, k.magnitudes[1])
        assert f.label == k.name and f.start == 0.25


def test_huge_leakage_is_a_value_error_naming_it() -> None:
    # issue 20: 1e308 ended in SimulationError (the model overflowed)
    with pytest.raises(ValueError, match=r"LeakageFault\.magnitude must be in \[-1e\+06, 1e\+06\]"):
        LeakageFault(0.0, 1e308)
    tr = simulate(0.2, valve=2e-4, faults=[LeakageFault(0.0, 1e6)], noise=None)
    assert np.isfinite(tr.pL).all()


def test_sampler_draws_a_user_kind_from_its_declaration() -> None:
    s = FaultSampler(kinds=("no_fault", BulkModulusFault), probabilities=(0.0, 1.0))
    assert s.kinds == ("no_fault", "bulk_modulus")
    assert s.ranges["bulk_modulus"] == (0.5, 0.8)
    rng = np.random.default_rng(0)
    draws = [s.sample(rng) for _ in range(200)]
    assert {k for k, _ in draws} == {"bulk_modulus"}
    m = np.array([f[0].magnitude for _, f in draws])
    assert isinstance(draws[0][1][0], BulkModulusFault)
    assert m.min() >= 0.5 and m.max() <= 0.8
    # uniform on the range: the mean within 4 standard errors of 0.65
    assert abs(m.mean() - 0.65) < 4 * 0.3 / math.sqrt(12 * m.size)
    with pytest.raises(ValueError, match="declares no magnitudes"):
        FaultSampler(kinds=(ValveBiasFault,))
    assert FaultSampler(kinds=(ValveBiasFault,), magnitudes={"valve_bias": (0, 1e-5)}).ranges


def test_magnitude_scale() -> None:
    half = FaultSampler(magnitude_scale=0.5)
    assert half.ranges["leakage"] == (0.01, 0.04)
    assert half.ranges["friction"] == (1.5, 2.5)  # a multiplier: its distance from 1
    assert half.ranges["valve_actuator"] == (0.85, 0.95)
    assert half.ranges["supply_actuator"] == (-3.5, -1.0)
    assert half.magnitudes["leakage"] == (0.02, 0.08)  # the declared ranges, unscaled
    user = FaultSampler(kinds=(BulkModulusFault,), magnitude_scale=2.0)
    assert user.ranges["bulk_modulus"] == pytest.approx((0.0, 0.6))
    for bad in (0, -1.0, math.nan, math.inf, "1", True):
        with pytest.raises(ValueError, match="magnitude_scale must be"):
            FaultSampler(magnitude_scale=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"magnitudes\['valve_actuator'\].*times magnitude_scale"):
        FaultSampler(magnitude_scale=5.0)  # valve gain 1 + 5 (0.7 - 1) < 0


def test_any_kind_is_bounded_before_the_model_overflows() -> None:
    """A kind of the user's has no declared limits; the schedule bounds the plant it makes
    (without it, c_L = 1e308 overflowed the model: a SimulationError, not a ValueError)."""
    with pytest.raises(ValueError, match=r"plant's cL 1e\+308 at t = 0 s, more than 1e\+06 times"):
        simulate(0.2, valve=2e-4, faults=[_kind("cL", "add")(0.0, 1e308)], noise=None)
    with pytest.raises(ValueError, match=r"plant's beta .* more than 1e\+06 times"):
        simulate(0.2, valve=2e-4, faults=[BulkModulusFault(0.1, 1e300)], noise=None)


def test_faults_on_one_target_compose() -> None:
    """Scales multiply the nominal value, then the additions add, whichever kind they are."""
    from nhms_env import ActuatorFault

    faults = [
        ActuatorFault("valve", 0.1, gain=0.8, bias=1e-5),
        ValveBiasFault(0.2, 2e-5, end=0.3),
        _kind("valve", "scale")(0.15, 0.5),
    ]
    tr = simulate(0.4, valve=2e-4, params=PRM, faults=faults, noise=None)
    t = tr.t
    gain = np.where(t >= 0.1, 0.8, 1.0) * np.where(t >= 0.15, 0.5, 1.0)
    bias = np.where(t >= 0.1, 1e-5, 0.0) + np.where((t >= 0.2) & (t < 0.3), 2e-5, 0.0)
    np.testing.assert_allclose(tr.x_v, 2e-4 * gain + bias, rtol=1e-14)
