"""Plant uncertainty: log-normal factors with the stated mean and relative sd, seeded, paired."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from nhms_env import NHMSParameters, PlantUncertainty, plant_seed
from nhms_env.uncertainty import UNCERTAIN_NAMES


def test_factors_have_mean_one_and_the_relative_sd() -> None:
    u = PlantUncertainty({"cL": 0.1, "beta": 0.3})
    rng = np.random.default_rng(0)
    n = 20000
    f = np.array([[d["cL"], d["beta"]] for d in (u.factors(rng) for _ in range(n))])
    for col, r in zip(f.T, (0.1, 0.3), strict=True):
        # mean within a 99.9 % normal interval of the sample mean
        assert abs(col.mean() - 1.0) < 3.29 * r / math.sqrt(n)
        # sd: the sample sd of n draws has a standard error of about sd * sqrt((kurt - 1) / 4n);
        # the log-normal's excess kurtosis at r = 0.3 is ~1.6, so allow 5 standard errors
        se = r * math.sqrt((1.6 + 2.0) / (4 * n))
        assert abs(col.std(ddof=1) - r) < 5 * se
        assert col.min() > 0.0


def test_draw_applies_factors_and_offsets() -> None:
    nominal = NHMSParameters.with_base_leakage()
    u = PlantUncertainty({"flow_gain": 0.05, "pressure_std": 0.2}, offset={"cL": 0.05})
    d = u.draw(np.random.default_rng(1), nominal, 0.0963, 1e-5)
    assert d.params.cL == pytest.approx(0.19 * 1.05, rel=1e-12)
    assert d.params.Cd == pytest.approx(nominal.Cd * d.factors["flow_gain"])
    assert d.params.w == nominal.w and d.params.beta == nominal.beta
    assert d.pressure_std == pytest.approx(0.0963 * d.factors["pressure_std"])
    assert d.position_std == 1e-5
    assert set(d.as_dict()) == {"cL", "flow_gain", "pressure_std"}


def test_parse_forms_and_errors() -> None:
    a = PlantUncertainty.parse("cL=0.1, flow_gain=0.05")
    b = PlantUncertainty.parse({"cL": 0.1, "flow_gain": 0.05})
    assert dict(a.std) == dict(b.std) == {"cL": 0.1, "flow_gain": 0.05}
    assert PlantUncertainty.parse(None).is_exact and not a.is_exact
    assert PlantUncertainty.parse(a) is a
    for bad, needle in (
        ("cL", "NAME=VALUE"),
        ("cL=x", "not a number"),
        ({"leak": 0.1}, "unknown name"),
        ({"cL": -0.1}, "cL"),
        ({"cL": float("nan")}, "cL"),
        ({"cL": "0.1"}, "real number"),
        ({"Cd": 0.1, "flow_gain": 0.1}, "not both"),
        (3.0, "mapping"),
    ):
        with pytest.raises(ValueError, match=needle):
            PlantUncertainty.parse(bad)
    with pytest.raises(ValueError, match="offset"):
        PlantUncertainty(offset={"cL": -1.0})


@given(st.integers(0, 2**32 - 1))
def test_a_names_draw_does_not_depend_on_what_else_is_uncertain(seed: int) -> None:
    one = PlantUncertainty({"cL": 0.1}).factors(np.random.default_rng(seed))
    many = PlantUncertainty({"cL": 0.1, "beta": 0.1, "pressure_std": 0.2}).factors(
        np.random.default_rng(seed)
    )
    assert one["cL"] == many["cL"]


def test_same_seed_same_plant_and_plant_stream_is_separate() -> None:
    u = PlantUncertainty({n: 0.05 for n in UNCERTAIN_NAMES if n not in ("Cd", "Fs", "Fc")})
    ss = np.random.SeedSequence(7, spawn_key=(1, 2))
    a = u.factors(np.random.default_rng(plant_seed(ss)))
    b = u.factors(np.random.default_rng(plant_seed(np.random.SeedSequence(7, spawn_key=(1, 2)))))
    assert a == b
    noise = np.random.default_rng(ss).standard_normal(4)
    plant = np.random.default_rng(plant_seed(ss)).standard_normal(4)
    assert not np.allclose(noise, plant)
    with pytest.raises(ValueError, match="SeedSequence"):
        plant_seed(7)  # type: ignore[arg-type]
