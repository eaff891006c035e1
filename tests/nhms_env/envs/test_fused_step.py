"""The single active env's one-call step (nhms_env/envs/_fused.py) changes no result.

* Exactly the former code: the digests in data/fused_step_digests.json were recorded with the
  code before the one-call step (a088b91: the step-by-step path and the posterior before its
  grid sum skipped the terms whose exponential is exactly zero) by
  data/make_fused_step_digests.py; the same episodes now give the same bytes (observations,
  rewards, energies, detection and isolation steps, final beliefs).
* Exactly the step-by-step path (``ActiveBatch.step``, what the vector env runs), in the same
  process: observations, rewards, terminations, every info value and its type, and the
  isolator's state after the episode, including after a rejected action.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import pickle
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest

import nhms_env
from nhms_env import FaultSampler
from nhms_env.envs import NHMSActiveDiagnosisEnv

DATA = Path(__file__).with_name("data")


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "_make_fused_step_digests", DATA / "make_fused_step_digests.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MAKE = _script()
RECORDED = json.loads((DATA / "fused_step_digests.json").read_text())
MISMATCH = MAKE.MISMATCH


@pytest.mark.parametrize("i", range(len(MAKE.CASES)))
def test_same_bytes_as_the_former_code(i: int) -> None:
    name, kw, seed, steps, scale = MAKE.CASES[i]
    rec = RECORDED[i]
    assert (rec["case"], rec["seed"]) == (name, seed)
    got = MAKE.run(kw, seed, steps, scale)
    assert {k: MAKE.digest(v) for k, v in got.items()} == rec["digests"], (
        got["belief"].tolist(),
        rec["final_belief"],
    )


def test_the_recorded_episodes_rebuild() -> None:
    # the rebuild path of the one-call step is exercised: every episode of 300 steps or more
    # is re-linearised at samples 100 and 200, and this one also after a detection
    _, kw, seed, steps, scale = MAKE.CASES[0]
    got = MAKE.run(kw, seed, steps, scale)
    assert (got["ints"][:, 0] >= 0).any()


def _raw(env: gym.Env) -> NHMSActiveDiagnosisEnv:
    return cast(NHMSActiveDiagnosisEnv, env.unwrapped)


def _pair(**kw: Any) -> tuple[gym.Env, gym.Env]:
    envs = []
    for fast in (True, False):
        env = gym.make(
            "nhms_env/NHMSActiveDiagnosis-v0", fault_sampler=FaultSampler(onset=(0.0, 0.5)), **kw
        )
        if not fast:
            _raw(env)._fast = None
        envs.append(env)
    assert _raw(envs[0])._fast is not None
    return envs[0], envs[1]


def _same(a: Any, b: Any) -> None:
    assert type(a) is type(b), (a, b)
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b)
    else:
        assert a == b, (a, b)


def _isolator_state(env: gym.Env) -> list[np.ndarray]:
    core = _raw(env)._core
    iso = core.isolator
    return [
        iso.belief, iso.theta_hat, iso.variant_temper, iso.sums.E, iso.sums.A, iso.sums.LS2,
        iso.n_samples, iso.rebuilds, iso.bank.stepper.state, iso.bank.centre, core.plant.pid,
        core.energy, core.obs,
    ]  # fmt: skip


CONFIGS = [
    ({"plant_uncertainty": MISMATCH, "horizon": 700}, 11, lambda a: a),
    (
        {
            "plant_uncertainty": MISMATCH,
            "horizon": 500,
            "energy_budget": 0.004,
            "shaping_gamma": 0.99,
            "normalize_obs": True,
        },
        12,
        lambda a: a.astype(np.float32),
    ),
    ({"horizon": 300, "pid": True}, 13, lambda a: [float(a[0]), float(a[1])]),
    ({"horizon": 300, "plant_uncertainty": MISMATCH}, 14, lambda a: (a * 2).round().astype(int)),
]


@pytest.mark.parametrize("cfg", range(len(CONFIGS)))
def test_one_call_step_equals_the_step_by_step_path(cfg: int) -> None:
    kw, seed, form = CONFIGS[cfg]
    fast, slow = _pair(**kw)
    acts = 0.4 * np.random.default_rng(seed).standard_normal((kw["horizon"], 2))
    for episode in range(2):  # the second reset reuses the bound arrays
        _same(fast.reset(seed=seed + episode), slow.reset(seed=seed + episode))
        for a in acts:
            out_f, out_s = fast.step(form(a)), slow.step(form(a))
            for x, y in zip(out_f, out_s, strict=True):
                _same(x, y)
        assert out_f[2]  # terminated at the horizon
        for x, y in zip(_isolator_state(fast), _isolator_state(slow), strict=True):
            np.testing.assert_array_equal(x, y)


def test_a_rejected_action_changes_nothing() -> None:
    fast, slow = _pair(plant_uncertainty=MISMATCH, horizon=200)
    fast.reset(seed=5)
    slow.reset(seed=5)
    acts = 0.4 * np.random.default_rng(5).standard_normal((200, 2))
    for k, a in enumerate(acts):
        if k in (3, 50):
            for env in (fast, slow):
                with pytest.raises(ValueError, match="must not contain NaN"):
                    env.step(np.array([np.nan, 0.1]))
                with pytest.raises(ValueError, match="must have shape"):
                    env.step(np.zeros(3))
        for x, y in zip(fast.step(a), slow.step(a), strict=True):
            _same(x, y)
    for x, y in zip(_isolator_state(fast), _isolator_state(slow), strict=True):
        np.testing.assert_array_equal(x, y)


def test_info_is_the_plant_info_and_the_isolator_state() -> None:
    # ActiveBatch.info_one builds the dict in one go: the same keys and values as the plant's
    # info_one followed by the isolator's fields
    env = gym.make("nhms_env/NHMSActiveDiagnosis-v0", plant_uncertainty=MISMATCH, horizon=300)
    env.reset(seed=3)
    for _ in range(250):
        *_, info = env.step(np.array([0.3, -0.2]))
    core = _raw(env)._core
    iso = core.isolator
    plant = core.plant.info_one(0)
    assert list(info)[: len(plant)] == list(plant)
    for k, v in plant.items():
        _same(info[k], v)
    assert info["t"] == float(core.plant.stepper.k[0] * core.cfg.dt)
    assert info["decision"] == nhms_env.envs.HYPOTHESES[int(iso.decisions[0])]
    on = iso.onset_step[0]
    assert info["onset_estimate"] == (None if on < 0 else float(on * core.cfg.dt))


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda o: pickle.loads(pickle.dumps(o))])
def test_a_clone_mid_episode_steps_on_its_own_arrays(clone: Callable[[Any], Any]) -> None:
    env = gym.make("nhms_env/NHMSActiveDiagnosis-v0", plant_uncertainty=MISMATCH, horizon=300)
    env.reset(seed=4)
    for _ in range(150):
        env.step(np.array([0.2, 0.1]))
    twin = clone(env)
    for _ in range(150):  # past the re-linearisation at sample 200 and the terminal step
        for x, y in zip(
            env.step(np.array([0.3, -0.1])), twin.step(np.array([0.3, -0.1])), strict=True
        ):
            _same(x, y)
    a = _raw(env)._core.isolator.sums.E
    assert a is not _raw(twin)._core.isolator.sums.E


def test_entry_point_falls_back_to_the_dispatcher_without_numbas_internals() -> None:
    from nhms_env.envs._fused import entry_point

    class Bare:  # a dispatcher-like callable without numba's overloads table
        def __call__(self, x: float) -> float:
            return 2.0 * x

    bare = Bare()
    assert entry_point(bare, (1.0,)) is bare
