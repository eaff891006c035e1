"""nhms_env._validate.positive_number and integer, and the callers that used to copy them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nhms_env._validate import integer, positive_number
from nhms_env.envs import PIDConfig
from nhms_env.experiments import reproduce


def test_positive_number_accepts_and_converts() -> None:
    assert positive_number("x", 2) == 2.0 and type(positive_number("x", 2)) is float
    assert positive_number("x", np.float32(0.5)) == 0.5
    assert positive_number("x", np.int64(3), "s") == 3.0
    assert positive_number("x", 0.0, zero=True) == 0.0


@pytest.mark.parametrize(
    ("value", "zero", "match"),
    [
        (0.0, False, r"dt must be finite and > 0 s, got 0.0"),
        (-1e-3, True, r"dt must be finite and >= 0 s, got -0.001"),
        (math.inf, False, "dt must be finite in s"),
        (math.nan, True, "dt must be finite in s"),
        (True, False, "dt must be a real number in s"),
        ("1", False, "dt must be a real number in s"),
        (1 + 0j, False, "dt must be a real number in s, got a complex number"),
        (None, False, "dt must be a real number in s"),
    ],
)
def test_positive_number_names_what_is_wrong(value: object, zero: bool, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        positive_number("dt", value, "s", zero=zero)


def test_integer() -> None:
    assert integer("seed", 0, 0) == 0
    assert type(integer("seed", np.int64(7), 0)) is int
    for bad in (-1, 1.0, True, np.bool_(True), "3", None):
        with pytest.raises(ValueError, match="seed must be an integer >= 0, got"):
            integer("seed", bad, 0)
    with pytest.raises(ValueError, match="search_seeds must be an integer >= 2, got 1"):
        integer("search_seeds", 1, 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": -1.0}, r"PIDConfig.kp must be finite and >= 0, got -1.0"),
        ({"ki": "a"}, "PIDConfig.ki must be a real number"),
        ({"limit": 0.0}, r"PIDConfig.limit must be finite and > 0, got 0.0"),
        ({"tau_d": math.inf}, "PIDConfig.tau_d must be finite"),
        ({"setpoint": "0.1"}, "PIDConfig.setpoint must be a real number or None"),
        ({"setpoint": math.nan}, "PIDConfig.setpoint must be finite in m"),
    ],
)
def test_pid_config_names_the_gain(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PIDConfig(**kwargs)


def test_pid_config_keeps_valid_values_as_floats() -> None:
    limit, setpoint = np.int64(1), np.int32(0)  # numpy scalars, as arrays hand them out
    c = PIDConfig(kp=0, ki=np.float64(0.02), kd=0, limit=limit, setpoint=setpoint)  # type: ignore[arg-type]
    assert (c.kp, c.ki, c.limit, c.setpoint) == (0.0, 0.02, 1.0, 0.0)
    assert all(type(v) is float for v in (c.kp, c.ki, c.kd, c.limit, c.tau_d, c.setpoint))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"seed": -1}, "seed must be an integer >= 0, got -1"),
        ({"search_seeds": 1}, "search_seeds must be an integer >= 2, got 1"),
        ({"experiment_seeds": 2.0}, "experiment_seeds must be an integer >= 2, got 2.0"),
    ],
)
def test_reproduce_names_bad_seed_counts(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        reproduce(None, **kwargs)
