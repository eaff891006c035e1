"""Issue 18 part 2: the energy budget is a hard constraint the active env enforces."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from nhms_env.envs import NHMSActiveDiagnosisEnv, NHMSActiveDiagnosisVectorEnv

H = 30
E = 0.02
ENV = NHMSActiveDiagnosisEnv(horizon=H, energy_budget=E, normalize_obs=True)


def _run(env: NHMSActiveDiagnosisEnv, acts: np.ndarray, seed: int = 0) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for a in acts:
        obs, r, _, _, info = env.step(a)
        out.append((obs, r, info))
    return out


@settings(max_examples=25, deadline=None)
@given(arrays(np.float64, (H, 2), elements=st.floats(-1.5, 1.5)))
def test_no_episode_spends_more_than_the_budget(acts: np.ndarray) -> None:
    steps = _run(ENV, acts)
    # with normalize_obs the commands read as the applied normalised actions (to the
    # rounding of u = valve + valve_range a, about 1e-16)
    applied = np.array([o[2:4] for o, _, _ in steps[1:]])
    spent = 0.5 * (applied**2).sum() / H
    info = steps[-1][2]
    assert info["energy"] <= E
    assert spent <= E * (1 + 1e-12) + 1e-14
    assert spent == pytest.approx(info["energy"], rel=1e-12, abs=1e-14)
    # the remaining fraction in the observation
    for o, _, i in steps:
        assert o[-1] == pytest.approx(max(E - i["energy"], 0.0) / E, abs=1e-12)
    # an action is only ever shrunk along its own direction, never grown
    req = np.clip(acts, -1, 1)
    sq = (req * req).sum(axis=1)
    scale = np.where(sq > 0, (applied * req).sum(axis=1) / np.where(sq > 0, sq, 1.0), 0.0)
    assert (scale >= -1e-9).all() and (scale <= 1 + 1e-9).all()
    np.testing.assert_allclose(applied, req * scale[:, None], atol=1e-12)


def test_overspending_action_is_scaled_to_exactly_what_is_left_then_zero() -> None:
    acts = np.full((H, 2), 0.3)  # cost 0.09 / H per step: the budget lasts 6.67 steps
    steps = _run(ENV, acts)
    cost = 0.5 * 0.18 / H
    k = math.floor(E / cost)  # steps 1..k are applied in full
    energies = [i["energy"] for _, _, i in steps]
    for j in range(1, k + 1):
        np.testing.assert_allclose(steps[j][0][2:4], 0.3, atol=1e-12)
        assert energies[j] == pytest.approx(j * cost, rel=1e-12)
    left = E - k * cost
    a = steps[k + 1][0][2:4]
    assert 0.5 * (a @ a) / H == pytest.approx(left, rel=1e-12)
    np.testing.assert_allclose(a[0], a[1], rtol=1e-12)  # same direction
    assert energies[k + 1] == E
    for j in range(k + 2, H + 1):
        np.testing.assert_array_equal(steps[j][0][2:4], 0.0)
        assert energies[j] == E and steps[j][0][-1] == 0.0


def test_energy_is_reported_without_a_budget_and_a_slack_budget_changes_nothing() -> None:
    rng = np.random.default_rng(3)
    acts = 0.2 * rng.standard_normal((H, 2))
    free = _run(NHMSActiveDiagnosisEnv(horizon=H, normalize_obs=True), acts)
    slack = _run(ENV.__class__(horizon=H, energy_budget=10.0, normalize_obs=True), acts)
    want = 0.5 * (np.clip(acts, -1, 1) ** 2).sum() / H
    assert free[-1][2]["energy"] == pytest.approx(want, rel=1e-12)
    assert free[0][0].shape == (12,) and slack[0][0].shape == (13,)
    for (o1, r1, i1), (o2, r2, i2) in zip(free, slack, strict=True):
        np.testing.assert_array_equal(o1, o2[:12])
        assert r1 == r2 and i1["energy"] == i2["energy"]
        np.testing.assert_array_equal(i1["belief"], i2["belief"])


def test_vector_env_enforces_the_budget_as_the_single_env() -> None:
    n = 3
    rng = np.random.default_rng(5)
    acts = rng.uniform(-1, 1, (H, n, 2))
    venv = NHMSActiveDiagnosisVectorEnv(num_envs=n, horizon=H, energy_budget=E, normalize_obs=True)
    vobs, vinfo = venv.reset(seed=10)
    rec = [(vobs, np.zeros(n), vinfo["energy"])]
    for a in acts:
        vobs, r, term, _, vinfo = venv.step(a)
        rec.append((vobs, r, vinfo["energy"]))
    assert term.all()
    for i in range(n):
        single = _run(ENV, acts[:, i], seed=10 + i)
        for (o, r, e), (so, sr, si) in zip(rec, single, strict=True):
            np.testing.assert_array_equal(o[i], so)
            assert r[i] == sr and e[i] == si["energy"]
    assert (rec[-1][2] <= E).all()


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan, True, "0.1"])
def test_bad_budget_is_a_clear_error(bad: object) -> None:
    with pytest.raises(ValueError, match="energy_budget"):
        NHMSActiveDiagnosisEnv(horizon=H, energy_budget=bad)  # type: ignore[arg-type]
