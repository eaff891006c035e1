"""NHMSStepper: per-sample batched stepping reproduces simulate() exactly."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from nhms_env import (
    ActuatorFault,
    FrictionFault,
    LeakageFault,
    NHMSParameters,
    NHMSStepper,
    SimulationError,
    simulate,
)

BASE = NHMSParameters.with_base_leakage()


def _states(tr) -> np.ndarray:
    return np.vstack([tr.y, tr.v, tr.pL, tr.z]).T


def test_stepper_equals_simulate_bit_for_bit() -> None:
    n = 300
    rng = np.random.default_rng(4)
    plants: list[dict[str, Any]] = [
        dict(
            params=BASE, faults=[LeakageFault(0.05, 0.1, end=0.1)], valve=2e-4 + 0 * rng.random(n)
        ),
        dict(
            params=BASE.replace(cL=0.4),
            faults=[FrictionFault(0.0125, coulomb=2.0), LeakageFault(0.1, 0.2, ramp=0.05)],
            valve=2e-4 + 2e-5 * np.sign(rng.standard_normal(n)),
        ),
        dict(params=NHMSParameters(), faults=[], valve=np.full(n, 1e-3)),
        dict(
            params=BASE,
            faults=[ActuatorFault("supply", 0.02, end=0.2, bias=-10.0)],
            valve=np.linspace(-3e-4, 3e-4, n),
        ),
    ]
    supply = np.where(np.arange(n) < 150, 80.0, 75.0)
    st = NHMSStepper(len(plants))
    for i, pl in enumerate(plants):
        st.configure(
            i, params=pl["params"], faults=pl["faults"], valve=pl["valve"][0], supply=supply[0]
        )
    got = np.empty((len(plants), n, 4))
    got[:, 0] = st.state
    for k in range(n - 1):
        u1 = np.array([pl["valve"][k] for pl in plants])
        got[:, k + 1] = st.step(u1, np.full(len(plants), supply[k]))
    np.testing.assert_array_equal(st.k, n - 1)
    np.testing.assert_allclose(st.t, (n - 1) * 1e-3)
    for i, pl in enumerate(plants):
        tr = simulate(
            n * 1e-3,
            valve=pl["valve"],
            supply=supply,
            params=pl["params"],
            faults=pl["faults"],
            noise=None,
        )
        np.testing.assert_array_equal(got[i], _states(tr), err_msg=f"plant {i}")


def test_effective_parameters() -> None:
    st = NHMSStepper(2)
    st.configure(0, params=BASE, faults=[LeakageFault(0.002, 0.1), FrictionFault(0.0, coulomb=2.0)])
    st.configure(1, params=BASE, faults=[ActuatorFault("valve", 0.0, gain=0.5, bias=1e-5)])
    eff = st.effective()
    np.testing.assert_allclose(eff["cL"], [0.19, 0.19])
    np.testing.assert_allclose(eff["Fc"], [540.0, 270.0])
    np.testing.assert_allclose(eff["valve_gain"], [1.0, 0.5])
    np.testing.assert_allclose(eff["valve_bias"], [0.0, 1e-5])
    for _ in range(3):
        st.step(np.full(2, 2e-4), np.full(2, 80.0))
    np.testing.assert_allclose(st.effective()["cL"], [0.29, 0.19])


def test_reconfigure_restarts_a_plant() -> None:
    st = NHMSStepper(2)
    for i in range(2):
        st.configure(i, params=BASE, valve=2e-4)
    for _ in range(5):
        st.step(np.full(2, 3e-4), np.full(2, 80.0))
    st.configure(1, params=BASE, valve=2e-4, initial_state=(0.1, 0.0, 10.0, 0.0))
    np.testing.assert_array_equal(st.k, [5, 0])
    np.testing.assert_array_equal(st.state[1], [0.1, 0.0, 10.0, 0.0])


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="n must be a positive integer"):
        NHMSStepper(0)
    with pytest.raises(ValueError, match="dt must be"):
        NHMSStepper(2, dt=-1e-3)
    st = NHMSStepper(3)
    for i in range(3):
        st.configure(i, params=BASE, valve=2e-4)
    with pytest.raises(ValueError, match="params must be"):
        st.configure(0, params="Table I")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="faults must"):
        st.configure(0, faults=["leak"])  # type: ignore[list-item]
    s0 = st.state.copy()
    cases = [
        (np.array([2e-4, np.nan, 2e-4]), np.full(3, 80.0), r"valve .* plant 1 got nan"),
        (np.array([2e-4, 0.5, 2e-4]), np.full(3, 80.0), r"not millimetres\); plant 1 got 0.5"),
        (np.array([2e-4, 2e-4]), np.full(3, 80.0), r"valve must hold one command per plant \(3\)"),
        (np.full(3, 2e-4), np.array([80.0, -1.0, 80.0]), r"supply commands .* plant 1 got -1"),
    ]
    for u1, u2, match in cases:
        with pytest.raises(ValueError, match=match):
            st.step(u1, u2)
    np.testing.assert_array_equal(st.state, s0)  # nothing half done
    np.testing.assert_array_equal(st.k, 0)


def test_diverging_plant_leaves_all_plants_unchanged() -> None:
    st = NHMSStepper(3)
    for i in range(3):
        st.configure(i, params=BASE, valve=2e-4)
    st.configure(1, params=BASE, initial_state=(0.0, 0.0, 2e5, 0.0))
    s0 = st.state.copy()
    with pytest.raises(SimulationError, match=r"in run 1 at t = .* s .*pL = "):
        st.step(np.full(3, 2e-4), np.full(3, 80.0))
    np.testing.assert_array_equal(st.state, s0)
    np.testing.assert_array_equal(st.k, 0)
    # The healthy plants still step normally once the bad one is reconfigured.
    st.configure(1, params=BASE, valve=2e-4)
    st.step(np.full(3, 2e-4), np.full(3, 80.0))
    np.testing.assert_array_equal(st.k, 1)
