"""Issue 18 part 3: the RL recipe (``nhms_env.envs.sb3.train_recipe``) runs, keeps every
episode within its budget, is seed-reproducible, and its reward telescopes as documented
(optional extra ``nhms[rl]``; skipped with a reason when stable-baselines3 is missing)."""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path

import numpy as np
import pytest

from nhms_env import FaultSampler

pytest.importorskip("stable_baselines3", reason="optional extra nhms[rl] not installed")

from nhms_env.envs import make_policy, run_episodes
from nhms_env.envs.sb3 import PulseSchedulePolicy, PulseScheduleVecEnv, train_recipe

KW = {"horizon": 100, "fault_sampler": FaultSampler(onset=(0.0, 0.03))}
E = 0.01


def _train(seed: int = 0, **kw: object) -> PulseSchedulePolicy:
    # 2 rollouts of 4 episodes x 5 decisions: PPO updates twice
    return train_recipe(KW, energy=E, total_timesteps=40, seed=seed, num_envs=4, interval=20, **kw)  # type: ignore[arg-type]


def _params(pol: PulseSchedulePolicy) -> list[np.ndarray]:
    return [v.detach().numpy().copy() for v in pol.model.policy.state_dict().values()]


def test_recipe_trains_within_budget_and_is_seed_reproducible(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tempdir = tmp_path / "tempdir"  # SB3's default logger would leave SB3-<time> folders here
    tempdir.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tempdir))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    a, b, c = _train(0), _train(0), _train(1)
    assert list(tempdir.glob("SB3-*")) == []  # (torch may keep its one cache folder there)
    for x, y in zip(_params(a), _params(b), strict=True):
        np.testing.assert_array_equal(x, y)  # same seed, same model
    assert any(not np.array_equal(x, y) for x, y in zip(_params(a), _params(c), strict=True))
    seeds = list(range(8))
    # the env without its own budget: the policy keeps it by itself, in every episode
    drawn = PulseSchedulePolicy(
        a.model, energy=E, horizon=100, deterministic=False, **a.model.nhms_recipe
    )
    for pol in (a, copy.deepcopy(a), drawn):
        r = run_episodes(KW, pol, seeds)
        assert (r.energy <= E * (1 + 1e-9)).all()
        again = run_episodes(KW, pol, seeds[3:])  # seeded per episode, whatever the batch
        np.testing.assert_array_equal(r.energy[3:], again.energy)
        np.testing.assert_array_equal(r.belief[3:], again.belief)
    # saved and loaded through the registry's sb3:PATH.zip, the schedule comes with it
    path = tmp_path / "recipe.zip"
    a.model.save(path)
    loaded = make_policy(f"sb3:{path}", energy=E, horizon=100)
    assert isinstance(loaded, PulseSchedulePolicy) and loaded.config == a.config
    np.testing.assert_array_equal(
        run_episodes(KW, loaded, seeds).energy, run_episodes(KW, a, seeds).energy
    )


def test_residual_recipe_starts_at_the_pulsed_schedule() -> None:
    """At zero correction the residual recipe fires its one pulse at ``residual_at``."""
    pol = _train(0, residual_at=0.06, algorithm_kwargs={"learning_rate": 0.0})
    q = copy.deepcopy(pol)
    q.reset(3)
    obs = np.zeros(13)
    obs[4:11] = 1 / 7
    a = np.array([q.act(obs, k) for k in range(100)])
    energy = 0.5 * (a * a).sum(axis=1)
    assert energy.argmax() == 60 and energy[60:65].min() > 10 * energy[:60].max()
    assert energy.sum() / 100 <= E * (1 + 1e-9)


def test_reward_telescopes_to_the_documented_return() -> None:
    """Episode return = correct_reward 1[correct] + belief_weight (b_T(truth) - b_0(truth))."""
    venv = PulseScheduleVecEnv(
        3, KW | {"energy_budget": E}, {"energy": E, "interval": 20}, seed=4, belief_weight=0.5
    )
    obs0 = venv.reset()
    rng = np.random.default_rng(0)
    total = np.zeros(3)
    for _ in range(5):
        venv.step_async(rng.uniform(-1, 1, (3, 2)))
        _, rew, done, infos = venv.step_wait()
        total += rew
    assert done.all()
    for i, info in enumerate(infos):
        t = info["true_hypothesis"]
        expect = float(info["correct"]) + 0.5 * (info["terminal_observation"][t] - obs0[i, t])
        assert total[i] == pytest.approx(expect, abs=1e-5)
        assert info["energy"] <= E * (1 + 1e-9)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"energy": 0.0}, "energy"),
        ({"interval": 30}, "interval"),
        ({"residual_at": 0.5}, "residual_at"),
        ({"algorithm": "dqn"}, "algorithm"),
    ],
)
def test_bad_arguments_are_refused(kw: dict, match: str) -> None:
    args = {"energy": E, "total_timesteps": 40, "num_envs": 2, "interval": 20} | kw
    with pytest.raises(ValueError, match=match):
        train_recipe(KW, **args)
