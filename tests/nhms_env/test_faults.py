"""Fault objects and their compilation into integrator segments."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhms_env import ActuatorFault, FrictionFault, LeakageFault, SensorFault
from nhms_env._schedule import (
    SEG_BS,
    SEG_BV,
    SEG_CL,
    SEG_CL_SLOPE,
    SEG_FC,
    SEG_FS,
    SEG_GS,
    SEG_GV,
    SEG_S2,
    check_faults,
    compile_schedule,
    snap,
)


def test_activity_interval_is_half_open() -> None:
    f = LeakageFault(14.0, 0.1, end=15.0)
    t = np.array([13.999, 14.0, 14.5, 14.999, 15.0, 16.0])
    np.testing.assert_array_equal(f.active(t), [False, True, True, True, False, False])
    assert bool(LeakageFault(1.0, 0.1).active(1e9))
    assert f.event_times() == (14.0, 15.0)
    assert LeakageFault(1.0, 0.1).event_times() == (1.0,)


def test_leakage_ramp() -> None:
    f = LeakageFault(1.0, 0.2, end=3.0, ramp=0.5)
    np.testing.assert_allclose(
        f.offset(np.array([0.9, 1.0, 1.25, 1.5, 2.0, 3.0])), [0, 0, 0.1, 0.2, 0.2, 0]
    )
    assert f.event_times() == (1.0, 3.0, 1.5)
    # A ramp longer than the fault never completes: no completion event.
    assert LeakageFault(1.0, 0.2, end=1.2, ramp=0.5).event_times() == (1.0, 1.2)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: LeakageFault(-1.0, 0.1), "start"),
        (lambda: LeakageFault(math.nan, 0.1), "start"),
        (lambda: LeakageFault(1.0, math.inf), "magnitude"),
        (lambda: LeakageFault(1.0, 0.1, ramp=-1.0), "ramp"),
        (lambda: LeakageFault(1.0, 0.1, end=math.nan), "end"),
        (lambda: LeakageFault("1", 0.1), "start"),  # type: ignore[arg-type]
        (lambda: FrictionFault(1.0, coulomb=0.0), "coulomb"),
        (lambda: FrictionFault(1.0, stiction=-1.0), "stiction"),
        (lambda: FrictionFault(1.0, viscous=-0.5), "viscous"),
        (lambda: SensorFault("pressure", 1.0, bias=math.nan), "bias"),
        (lambda: SensorFault("pressure", 1.0, noise_scale=-1.0), "noise_scale"),
        (lambda: ActuatorFault("valve", 1.0, gain=-1.0), "gain"),
        (lambda: ActuatorFault("supply", 1.0, bias=math.inf), "bias"),
    ],
)
def test_bad_fault_values_name_the_field(make, field: str) -> None:
    with pytest.raises(ValueError, match=rf"\.{field}\b"):
        make()


@pytest.mark.parametrize("cls", [LeakageFault, FrictionFault])
def test_end_before_start_rejected(cls) -> None:
    kwargs = {"magnitude": 0.1} if cls is LeakageFault else {}
    with pytest.raises(ValueError, match=r"end \(1.0 s\) must be later than start \(2.0 s\)"):
        cls(2.0, end=1.0, **kwargs)
    with pytest.raises(ValueError, match="end"):
        cls(2.0, end=2.0, **kwargs)


def test_unknown_sensor_and_actuator() -> None:
    with pytest.raises(ValueError, match=r"sensor must be one of \('position', 'pressure'\)"):
        SensorFault("temperature", 1.0)
    with pytest.raises(ValueError, match=r"actuator must be one of \('valve', 'supply'\)"):
        ActuatorFault("pump", 1.0)


def test_labels() -> None:
    assert LeakageFault(0, 0.1).label == "leakage"
    assert FrictionFault(0).label == "friction"
    assert SensorFault("position", 0).label == "position_sensor"
    assert SensorFault("pressure", 0).label == "pressure_sensor"
    assert ActuatorFault("valve", 0).label == "valve_actuator"
    assert ActuatorFault("supply", 0).label == "supply_actuator"


def test_check_faults() -> None:
    f = LeakageFault(1.0, 0.1)
    assert check_faults(None) == ()
    assert check_faults(f) == (f,)
    assert check_faults([f, f]) == (f, f)
    with pytest.raises(ValueError, match="faults must contain"):
        check_faults([f, "leak"])
    with pytest.raises(ValueError, match="faults must be a sequence"):
        check_faults("leak")


def test_snap() -> None:
    assert snap(14.0, 1e-3) == 14000 * 1e-3
    assert snap(14000 * 1e-3 + 1e-15, 1e-3) == 14000 * 1e-3
    assert snap(0.0125, 1e-3) == 0.0125  # half a sample: stays off the grid
    assert snap(0.0125, 1e-3) != 12 * 1e-3 and snap(0.0125, 1e-3) != 13 * 1e-3


def test_schedule_segments_and_composition() -> None:
    faults = [
        LeakageFault(1.0, 0.1, end=3.0),
        LeakageFault(2.0, 0.05),  # overlaps: magnitudes add
        FrictionFault(1.5, end=2.5, coulomb=2.0, viscous=0.5),
        FrictionFault(2.0, end=2.5, coulomb=1.5, stiction=3.0),  # overlaps: gains multiply
        ActuatorFault("valve", 0.5, end=1.0, gain=0.5, bias=1e-5),
        ActuatorFault("valve", 0.7, end=1.0, gain=0.8, bias=2e-5),
        ActuatorFault("supply", 3.5, bias=-5.0, gain=0.9),
        SensorFault("pressure", 0.2, end=0.3, bias=1.0),  # measurement only: no segment
    ]
    seg_t, seg_v = compile_schedule(faults, 1e-3, 5.0, 0.19)
    np.testing.assert_allclose(seg_t, [0, 0.5, 0.7, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5])
    # Events are snapped onto k * dt (0.7 becomes 700 * 1e-3): look rows up by nearest time.
    row = {round(t, 9): seg_v[i] for i, t in enumerate(seg_t.tolist())}
    assert row[0.0][SEG_CL] == 0 and row[0.0][SEG_FC] == 1 and row[0.0][SEG_GV] == 1
    assert row[0.7][SEG_GV] == pytest.approx(0.4) and row[0.7][SEG_BV] == pytest.approx(3e-5)
    assert row[1.0][SEG_CL] == pytest.approx(0.1) and row[1.0][SEG_GV] == 1
    assert row[2.0][SEG_CL] == pytest.approx(0.15)
    assert row[2.0][SEG_FC] == pytest.approx(3.0)
    assert row[2.0][SEG_FS] == pytest.approx(3.0)
    assert row[2.0][SEG_S2] == pytest.approx(0.5)
    assert row[2.5][SEG_FC] == 1 and row[2.5][SEG_CL] == pytest.approx(0.15)
    assert row[3.0][SEG_CL] == pytest.approx(0.05)
    assert row[3.5][SEG_GS] == pytest.approx(0.9) and row[3.5][SEG_BS] == pytest.approx(-5)
    assert not seg_v[:, SEG_CL_SLOPE].any()


def test_schedule_ramp_and_intermittent() -> None:
    faults = [LeakageFault(1.0, 0.2, end=2.0, ramp=0.4), LeakageFault(3.0, 0.1, end=3.001)]
    seg_t, seg_v = compile_schedule(faults, 1e-3, 5.0, 0.0)
    np.testing.assert_allclose(seg_t, [0, 1.0, 1.4, 2.0, 3.0, 3.001])
    assert seg_v[1, SEG_CL] == 0 and seg_v[1, SEG_CL_SLOPE] == pytest.approx(0.5)
    assert seg_v[2, SEG_CL] == pytest.approx(0.2) and seg_v[2, SEG_CL_SLOPE] == 0
    assert seg_v[4, SEG_CL] == pytest.approx(0.1) and seg_v[5, SEG_CL] == 0


def test_events_outside_the_run_are_dropped() -> None:
    seg_t, _ = compile_schedule([LeakageFault(7.0, 0.1), LeakageFault(0.0, 0.1)], 1e-3, 5.0, 0.0)
    np.testing.assert_array_equal(seg_t, [0.0])


def test_negative_total_leakage_rejected() -> None:
    with pytest.raises(ValueError, match=r"total leakage coefficient negative.*c_L must stay >= 0"):
        compile_schedule([LeakageFault(1.0, -0.3)], 1e-3, 5.0, 0.19)
    # A sealing improvement that keeps c_L >= 0 is allowed.
    _, seg_v = compile_schedule([LeakageFault(1.0, -0.19)], 1e-3, 5.0, 0.19)
    assert seg_v[1, SEG_CL] == pytest.approx(-0.19)
