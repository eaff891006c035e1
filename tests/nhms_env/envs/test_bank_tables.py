"""The model bank's row tables (built from per-kind templates) equal what
``NHMSStepper.configure`` compiles for the same rows, so a bank set up either way integrates
bit for bit the same (issue 18: configuring the bank was most of a rebuild's time)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nhms_env.envs._bank import ModelBank
from nhms_env.envs.fault_sampler import DEFAULT_MAGNITUDES
from nhms_env.params import NHMSParameters
from nhms_env.stepper import NHMSStepper

NUISANCE = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1}


def _bank(nuisance: dict[str, float]) -> ModelBank:
    return ModelBank(1, NHMSParameters(), 1e-3, 1e-4, 80.0, nuisance, dict(DEFAULT_MAGNITUDES))


def _configured(bank: ModelBank, centre: np.ndarray, onset: int, theta: np.ndarray):
    ref = NHMSStepper(bank.R, bank.dt)
    for r, (p, fl) in enumerate(bank.row_specs(centre, onset, theta)):
        ref.configure(r, params=p, faults=fl, valve=bank.valve, supply=bank.supply)
    return ref


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),
    st.integers(1, 900),
    st.lists(st.floats(0.2, 3.0), min_size=16, max_size=16),
    st.booleans(),
)
def test_tables_equal_the_compiled_configuration(
    centre: list[float], onset: int, scale: list[float], with_nuisance: bool
) -> None:
    bank = _bank(NUISANCE if with_nuisance else {})
    c = np.array(centre[: bank.D])
    theta = bank.theta0[None].repeat(2, axis=0) * np.reshape(scale, (2, bank.K, 2))
    ref = _configured(bank, c, onset, theta)
    P, seg_t, seg_v, nseg, state = bank.arrays([c], [onset], theta[None])
    np.testing.assert_array_equal(P, ref.P)
    np.testing.assert_array_equal(nseg, ref._nseg)
    np.testing.assert_array_equal(state, ref.state)
    for r in range(bank.R):
        m = int(nseg[r])
        np.testing.assert_array_equal(seg_t[r, :m], ref._seg_t[r, :m])
        np.testing.assert_array_equal(seg_v[r, :m], ref._seg_v[r, :m])
        assert np.isinf(seg_t[r, m:]).all()


def test_a_configured_bank_steps_as_a_compiled_one() -> None:
    """configure (tables + load) and the per-row configure integrate identically."""
    bank = _bank(NUISANCE)
    c = np.array([0.05, -0.02, 0.1])
    bank.configure(0, c, 7)
    ref = _configured(bank, c, 7, bank.theta0[None].repeat(2, axis=0))
    rng = np.random.default_rng(0)
    for _ in range(30):
        v, s = 1e-4 + 3e-5 * rng.standard_normal(), 80.0 + 5.0 * rng.standard_normal()
        bank.step(np.array([v]), np.array([s]))
        ref.step(np.full(bank.R, v), np.full(bank.R, s))
        np.testing.assert_array_equal(bank.stepper.state, ref.state)


def test_invalid_copy_magnitudes_still_raise() -> None:
    """A copy magnitude the schedule's validation refuses (a negative total leakage) raises
    through the template path too."""
    bank = _bank({})
    theta = bank.theta0[None].repeat(2, axis=0).copy()
    theta[0, 0, 0] = -1e3  # leakage: added c_L far below -c_L
    with pytest.raises(ValueError, match="leakage coefficient negative"):
        _configured(bank, np.zeros(0), 5, theta)
    with pytest.raises(ValueError, match="leakage coefficient negative"):
        bank.arrays([np.zeros(0)], [5], theta[None])


@pytest.mark.parametrize(
    ("valve", "supply", "match"),
    [
        (np.nan, 80.0, "valve commands must be finite"),
        (1e-4, -1.0, "supply commands must be finite and in"),
        (0.5, 80.0, "x_v is in metres"),
    ],
)
def test_isolator_step_refuses_bad_commands(valve: float, supply: float, match: str) -> None:
    """The isolator tests its commands once (compiled) and lets the bank skip its own check;
    a bad command still raises the stepper's ValueError, naming the command."""
    from nhms_env import FaultIsolator
    from nhms_env.simulator import SensorNoise

    iso = FaultIsolator(NHMSParameters(), 1e-3, 1e-4, 80.0, SensorNoise(), nuisance={})
    iso.observe(0.0, 0.0)
    iso.step(1e-4, 80.0)  # a good one passes
    with pytest.raises(ValueError, match=match):
        iso.step(valve, supply)


def test_kinds_without_a_template_are_compiled_per_copy() -> None:
    """A kind without a template (e.g. a ramp's several segments) takes the compiled path:
    the tables still equal what configure compiles."""
    bank = _bank(NUISANCE)
    bank._cells = [None] * bank.K  # every kind through compile_schedule
    c = np.array([0.1, 0.0, -0.05])
    theta = bank.theta0[None].repeat(2, axis=0) * 1.3
    ref = _configured(bank, c, 40, theta)
    P, seg_t, seg_v, nseg, state = bank.arrays([c], [40], theta[None])
    np.testing.assert_array_equal(P, ref.P)
    np.testing.assert_array_equal(state, ref.state)
    np.testing.assert_array_equal(nseg, ref._nseg)
    for r in range(bank.R):
        m = int(nseg[r])
        np.testing.assert_array_equal(seg_t[r, :m], ref._seg_t[r, :m])
        np.testing.assert_array_equal(seg_v[r, :m], ref._seg_v[r, :m])
