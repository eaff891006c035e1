"""NHMSParameters: Table I defaults, validation naming the field, presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhms_env import EXPERIMENT_BASE_LEAKAGE, PARAMETER_NAMES, NHMSParameters

TABLE_I = {
    "M": 41.0,
    "k": 11400.0,
    "d": 200.0,
    "A": 946.0,
    "beta": 12665.0,
    "Vt": 782.0,
    "rho": 900.0,
    "w": 7.0,
    "Cd": 0.65,
    "cL": 0.0,
    "sigma0": 5880.0,
    "sigma1": 108.0,
    "sigma2": 500.0,
    "Fc": 270.0,
    "Fs": 500.0,
    "vs": 0.05,
}


def test_defaults_are_table_one() -> None:
    prm = NHMSParameters()
    assert PARAMETER_NAMES == tuple(TABLE_I)
    for name, value in TABLE_I.items():
        assert getattr(prm, name) == value, name
    np.testing.assert_array_equal(prm.as_array(), np.array(list(TABLE_I.values())))


def test_derived_gains() -> None:
    prm = NHMSParameters()
    # Eq. (1) times 50/3: 6000 sqrt(10) * 50/3 = 1e5 sqrt(10).
    assert prm.flow_gain == pytest.approx(1e5 * math.sqrt(10) * 0.65 * 7 / math.sqrt(900))
    assert prm.pressure_gain == pytest.approx(4 * 12665 / 782)


@pytest.mark.parametrize("name", PARAMETER_NAMES)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -1.0])
def test_every_field_rejects_non_physical(name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=rf"NHMSParameters\.{name}\b"):
        NHMSParameters(**{name: bad})


@pytest.mark.parametrize("name", PARAMETER_NAMES)
def test_zero_only_where_physical(name: str) -> None:
    # Zero spring, damping, leakage and bristle damping/viscosity are physical; a zero mass,
    # area, bulk modulus, Coulomb force (g = 0 in Eq. 13) etc. is not.
    may_be_zero = {"k", "d", "cL", "sigma1", "sigma2"}
    if name in may_be_zero:
        assert getattr(NHMSParameters(**{name: 0.0}), name) == 0.0
    else:
        with pytest.raises(ValueError, match=rf"NHMSParameters\.{name}\b"):
            NHMSParameters(**{name: 0.0})


@pytest.mark.parametrize("bad", ["1", None, True, [1.0]])
def test_non_numbers_rejected(bad: object) -> None:
    with pytest.raises(ValueError, match=r"NHMSParameters\.M"):
        NHMSParameters(M=bad)  # type: ignore[arg-type]


def test_stiction_below_coulomb_rejected() -> None:
    with pytest.raises(ValueError, match=r"Fs.*Fc"):
        NHMSParameters(Fs=200.0)
    assert NHMSParameters(Fs=270.0).Fs == 270.0  # Fs == Fc is allowed (no Stribeck dip)


def test_values_coerced_to_float() -> None:
    prm = NHMSParameters(M=41, k=np.float32(11400))  # type: ignore[arg-type]
    assert type(prm.M) is float and type(prm.k) is float


def test_frozen() -> None:
    prm = NHMSParameters()
    with pytest.raises(AttributeError):
        prm.M = 1.0  # type: ignore[misc]


def test_replace_validates_and_copies() -> None:
    prm = NHMSParameters()
    q = prm.replace(M=50.0, cL=0.3)
    assert (q.M, q.cL) == (50.0, 0.3)
    assert prm.M == 41.0
    with pytest.raises(ValueError, match="unknown NHMSParameters field"):
        prm.replace(mass=1.0)
    with pytest.raises(ValueError, match=r"NHMSParameters\.cL"):
        prm.replace(cL=-0.1)


def test_with_base_leakage() -> None:
    assert EXPERIMENT_BASE_LEAKAGE == 0.19
    # 0.9 L/min at ~80 bar (docs/MODEL.md#base-leakage): 0.9 * 50/3 / 80 = 0.1875 cm^3/s/bar.
    assert 0.9 * 50 / 3 / 80 == pytest.approx(EXPERIMENT_BASE_LEAKAGE, abs=0.003)
    prm = NHMSParameters.with_base_leakage()
    assert prm.cL == EXPERIMENT_BASE_LEAKAGE
    assert prm.replace(cL=0.0) == NHMSParameters()
    q = NHMSParameters.with_base_leakage(0.5, M=60.0)
    assert (q.cL, q.M) == (0.5, 60.0)
    with pytest.raises(ValueError, match=r"NHMSParameters\.cL"):
        NHMSParameters.with_base_leakage(-0.1)
