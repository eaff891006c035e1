"""nhms_env._validate (the one number checker) and the callers that used to copy it."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from nhms_env import envs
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


_BAD_NUMBERS = (True, np.bool_(False), "1", b"1", 1 + 0j, np.complex128(1), None, [1.0])


def test_number_accepts_real_scalars_and_applies_the_predicate() -> None:
    from nhms_env._validate import finite_positive, in_unit_interval, number

    assert number("x", np.int64(3), "a number") == 3.0 and type(number("x", 3, "n")) is float
    assert number("x", 10**400, "any", lambda v: True) == math.inf  # int beyond float range
    assert number("p", np.float32(0.25), "in [0, 1]", in_unit_interval) == 0.25
    for bad in (*_BAD_NUMBERS, math.nan, math.inf, 0.0, -1):
        with pytest.raises(ValueError, match=r"^timeout must be a positive number of s, got "):
            number("timeout", bad, "a positive number of s", finite_positive)


def test_whole_number_refuses_bool_float_and_what_the_predicate_refuses() -> None:
    from nhms_env._validate import is_integer, whole_number

    assert type(whole_number("n", np.int32(4))) is int and whole_number("n", 4) == 4
    for bad in (*_BAD_NUMBERS, 2.0, np.float64(2), 0, -3):
        with pytest.raises(ValueError, match=r"^n must be a positive integer, got "):
            whole_number("n", bad)
    with pytest.raises(ValueError, match=r"seed must be in \[0, 4\), got 4"):
        whole_number("seed", 4, "in [0, 4)", lambda v: 0 <= v < 4)
    assert is_integer(np.uint8(1)) and not is_integer(True) and not is_integer(1.0)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (
            lambda: envs.NHMSEnv(regulation_weight=True),
            "regulation_weight must be a finite number >= 0",
        ),
        (
            lambda: envs.NHMSEnv(horizon=2.0),  # type: ignore[arg-type]
            "horizon must be None or a positive number of steps, got 2.0",
        ),
        (lambda: envs.NHMSVectorEnv(True), "num_envs must be a positive integer, got True"),
        (
            lambda: envs.NHMSVectorEnv(1, max_episode_steps=0),
            "max_episode_steps must be a positive integer",
        ),
        (lambda: envs.PulsedPRBSPolicy(True), "energy must be a positive finite number, got True"),
        (
            lambda: envs.PulsedPRBSPolicy(0.1, split=True),
            r"split must be a number in \[0, 1\], got True",
        ),
        (lambda: envs.SinusoidPolicy(energy=-1.0), r"energy must be a finite number >= 0 \(mean"),
        (lambda: envs.PRBSPolicy(period=True), "period must be a positive integer number of steps"),
    ],
)
def test_env_and_policy_checks_name_the_argument(call: Callable[[], object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()
