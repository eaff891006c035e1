"""The env defaults are written once (nhms_env/envs/_defaults.py): every signature agrees."""

from __future__ import annotations

import inspect
from typing import Any

import pytest

from nhms_env.envs import (
    NHMSActiveDiagnosisEnv,
    NHMSActiveDiagnosisVectorEnv,
    NHMSEnv,
    NHMSVectorEnv,
    design_input,
)
from nhms_env.envs._defaults import (
    ACTIVE_DEFAULTS,
    NHMS_DEFAULTS,
    PLANT_DEFAULTS,
    VECTOR_DEFAULTS,
    PlantDefaults,
)

_OWN = {"self", "render_mode", "num_envs", "faults", "fault_sampler", "max_episode_steps"}


def _signature_defaults(fn: Any) -> dict[str, Any]:
    return {
        name: p.default
        for name, p in inspect.signature(fn).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


@pytest.mark.parametrize(
    ("fn", "defaults"),
    [
        (NHMSEnv.__init__, NHMS_DEFAULTS),
        (NHMSVectorEnv.__init__, VECTOR_DEFAULTS),
        (NHMSActiveDiagnosisEnv.__init__, ACTIVE_DEFAULTS),
    ],
    ids=["NHMS-v0", "NHMS-v0 vector", "NHMSActiveDiagnosis-v0"],
)
def test_every_env_signature_default_is_the_configs(fn: Any, defaults: PlantDefaults) -> None:
    sig = _signature_defaults(fn)
    fields = defaults.as_dict()
    # no argument without its default in the dataclass, no default the env does not take
    assert set(sig) - _OWN - set(fields) == set()
    missing = set(fields) - set(sig) - ({"horizon"} if defaults is VECTOR_DEFAULTS else set())
    assert missing == set()
    for name, value in fields.items():
        if name in sig:
            assert sig[name] == value, (name, sig[name], value)


def test_the_vector_env_differs_only_in_threads_and_names_its_horizon_max_episode_steps() -> None:
    diff = {k for k, v in NHMS_DEFAULTS.as_dict().items() if VECTOR_DEFAULTS.as_dict()[k] != v}
    assert diff == {"num_threads"}
    assert _signature_defaults(NHMSVectorEnv.__init__)["max_episode_steps"] == NHMS_DEFAULTS.horizon


def test_design_input_takes_the_envs_plant_defaults() -> None:
    sig = _signature_defaults(design_input)
    for name, value in PLANT_DEFAULTS.as_dict().items():
        if name in sig:
            assert sig[name] == value, name
    assert {"dt", "valve", "supply", "valve_range", "supply_range"} <= set(sig)


def test_the_active_envs_built_without_arguments_have_the_defaults() -> None:
    """The native vector env takes **kwargs: the defaults reach it through build_active."""
    for env in (NHMSActiveDiagnosisEnv(), NHMSActiveDiagnosisVectorEnv(2)):
        cfg, st = env.config, env.settings
        assert (cfg.dt, cfg.valve, cfg.supply) == (
            ACTIVE_DEFAULTS.dt, ACTIVE_DEFAULTS.valve, ACTIVE_DEFAULTS.supply
        )  # fmt: skip
        assert (cfg.valve_range, cfg.supply_range) == (
            ACTIVE_DEFAULTS.valve_range, ACTIVE_DEFAULTS.supply_range
        )  # fmt: skip
        assert cfg.energy_weight == ACTIVE_DEFAULTS.energy_weight
        assert cfg.num_threads == ACTIVE_DEFAULTS.num_threads
        assert st.horizon == ACTIVE_DEFAULTS.horizon
        assert st.info_weight == ACTIVE_DEFAULTS.info_weight
        assert st.correct_reward == ACTIVE_DEFAULTS.correct_reward


def test_an_unknown_active_argument_is_named_with_what_is_allowed() -> None:
    with pytest.raises(ValueError, match=r"unknown argument\(s\) \['horizn'\].*horizon"):
        NHMSActiveDiagnosisVectorEnv(1, horizn=10)
