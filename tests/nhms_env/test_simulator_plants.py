"""Per-run plants (issue 12 item 1) and one result convention for trajectories (issue 13
item 5): ``plant_uncertainty`` in simulate/simulate_batch, per-run params and noise, and
Trajectory / BatchTrajectory / Residual with the same fields, tables, summaries and plots."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import pytest
from matplotlib.figure import Figure
from scipy import stats

from nhms_env import (
    BatchTrajectory,
    LeakageFault,
    NHMSParameters,
    PlantDraw,
    PlantUncertainty,
    SensorFault,
    SensorNoise,
    Trajectory,
    friction_residual,
    leakage_residual,
    plant_seed,
    simulate,
    simulate_batch,
)
from nhms_env.trajectory import SIGNALS

BASE = NHMSParameters.with_base_leakage()
UNC = {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2}
KW = dict(valve=2e-4, params=BASE, faults=[LeakageFault(0.1, 0.05, end=0.2)])


def test_batch_run_equals_simulate_with_the_same_uncertainty() -> None:
    b = simulate_batch(0.3, seeds=[3, 4, 5], plant_uncertainty=UNC, **KW)  # type: ignore[arg-type]
    for i, s in enumerate([3, 4, 5]):
        tr = simulate(0.3, seed=s, plant_uncertainty=UNC, **KW)  # type: ignore[arg-type]
        np.testing.assert_array_equal(b.pL[i], tr.pL)
        np.testing.assert_array_equal(b.y2[i], tr.y2)
        assert b.params[i] == tr.params == tr.plant.params  # type: ignore[union-attr]
        assert b.plants[i] == tr.plant


def test_plant_is_drawn_from_plant_seed_of_the_runs_seed_sequence() -> None:
    unc = PlantUncertainty.parse("cL=0.1,beta=0.1,pressure_std=0.2")
    b = simulate_batch(0.05, valve=2e-4, params=BASE, seeds=[7, 8], plant_uncertainty=unc)
    for i, s in enumerate([7, 8]):
        rng = np.random.default_rng(plant_seed(np.random.SeedSequence(s)))
        want = unc.draw(rng, BASE, SensorNoise().pressure_std, SensorNoise().position_std)
        assert b.plants[i] == want
        assert b.params[i] == want.params
    assert b.params[0].cL != b.params[1].cL


def test_noise_is_the_same_normals_with_and_without_uncertainty() -> None:
    # the plant comes from its own stream: the run's noise draws are unchanged, only scaled
    nf = dict(valve=2e-4, params=BASE, seeds=[11, 12])
    exact = simulate_batch(0.2, **nf)  # type: ignore[arg-type]
    drawn = simulate_batch(0.2, plant_uncertainty={"pressure_std": 0.3, "cL": 0.2}, **nf)  # type: ignore[arg-type]
    for i in range(2):
        w_exact = (exact.y2[i] - exact.pL[i]) / SensorNoise().pressure_std
        w_drawn = (drawn.y2[i] - drawn.pL[i]) / drawn.plants[i].pressure_std
        np.testing.assert_allclose(w_exact, w_drawn, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(exact.y1[i] - exact.y[i], drawn.y1[i] - drawn.y[i])
    assert not np.array_equal(exact.pL, drawn.pL)


@pytest.mark.slow
def test_drawn_leakage_factors_follow_the_log_normal_law() -> None:
    # 400 runs: the log-factors of cL are N(-s^2/2, s^2) with s^2 = ln(1 + r^2)
    r = 0.1
    b = simulate_batch(
        0.01, valve=2e-4, params=BASE, seeds=list(range(400)), plant_uncertainty={"cL": r}
    )
    logf = np.log([p.params.cL / BASE.cL for p in b.plants])
    s2 = np.log1p(r * r)
    assert stats.kstest(logf, "norm", args=(-s2 / 2, np.sqrt(s2))).pvalue > 1e-3
    assert len({p.params.cL for p in b.plants}) == 400  # every run its own plant


def test_exact_or_absent_uncertainty_keeps_shared_preparation() -> None:
    b = simulate_batch(0.05, valve=2e-4, params=BASE, n_runs=4)
    assert len({id(p) for p in b._preps}) == 1
    assert all(d.params is BASE and not d.factors for d in b.plants)
    e = simulate_batch(0.05, valve=2e-4, params=BASE, n_runs=4, plant_uncertainty={})
    assert len({id(p) for p in e._preps}) == 1
    u = simulate_batch(0.05, valve=2e-4, params=BASE, n_runs=4, plant_uncertainty={"cL": 0.1})
    assert len({id(p) for p in u._preps}) == 4


def test_per_run_params_and_noise() -> None:
    prms = [BASE, BASE.replace(cL=0.3), BASE.replace(beta=10000.0)]
    noises = [SensorNoise(), None, SensorNoise(pressure_std=0.5)]
    b = simulate_batch(0.1, valve=2e-4, params=prms, noise=noises, seeds=[1, 2, 3])
    for i in range(3):
        tr = simulate(0.1, valve=2e-4, params=prms[i], noise=noises[i], seed=i + 1)
        np.testing.assert_array_equal(b.y2[i], tr.y2)
        assert b.params[i] is prms[i]
    np.testing.assert_array_equal(b.y2[1], b.pL[1])  # noise-free run
    assert b.plants[2].pressure_std == 0.5
    with pytest.raises(ValueError, match="disagree"):
        simulate_batch(0.1, valve=2e-4, params=prms, noise=noises[:2])


def test_uncertainty_needs_one_seed_per_run() -> None:
    g = np.random.default_rng(0)
    with pytest.raises(ValueError, match="plant_uncertainty"):
        simulate_batch(0.05, valve=2e-4, seeds=cast(Any, [g, g]), plant_uncertainty={"cL": 0.1})
    with pytest.raises(ValueError, match="plant_uncertainty"):
        simulate_batch(0.05, valve=2e-4, n_runs=2, plant_uncertainty={"bogus": 0.1})
    # a Generator to spawn from gives each run its own SeedSequence
    b = simulate_batch(
        0.05, valve=2e-4, params=BASE, seeds=np.random.default_rng(1), n_runs=3,
        plant_uncertainty="cL=0.1",
    )  # fmt: skip
    assert len({p.params.cL for p in b.plants}) == 3


def test_plants_frame_lists_the_drawn_values() -> None:
    b = simulate_batch(0.05, valve=2e-4, params=BASE, seeds=[1, 2], plant_uncertainty=UNC)
    df = b.plants_frame()
    assert list(df.index) == [0, 1]
    assert {"cL", "flow_gain", "beta", "pressure_std", "position_std"} <= set(df.columns)
    assert df.loc[1, "cL"] == b.params[1].cL
    assert df.loc[0, "flow_gain"] == pytest.approx(b.params[0].Cd * b.params[0].w)


def test_trajectory_and_batch_share_one_convention() -> None:
    faults = [LeakageFault(0.05, 0.1, end=0.1), SensorFault("pressure", 0.08, bias=1.0)]
    b = simulate_batch(0.15, valve=2e-4, params=BASE, faults=faults, seeds=[0, 1])
    tr = simulate(0.15, valve=2e-4, params=BASE, faults=faults, seed=0)
    for name in (*SIGNALS, "t", "fault_active", "labels", "dt", "n_samples", "duration"):
        a, c = getattr(b, name), getattr(tr, name)
        if name in ("t", "dt", "n_samples", "duration"):
            np.testing.assert_array_equal(a, c)
        else:
            np.testing.assert_array_equal(a[0], c)
    assert b.fault_names[0] == tr.fault_names
    assert b.faults[0] == tr.faults and b.params[0] == tr.params and b.plants[0] == tr.plant
    assert isinstance(tr.summary(), str) and "leakage" in tr.summary()
    assert isinstance(b.summary(), str) and "2 runs" in b.summary()
    df = b.to_frame()
    assert list(df.index.names) == ["run", "t"] and len(df) == 2 * tr.n_samples
    assert (
        np.asarray(df.loc[0].drop(columns="label").values)
        == tr.to_frame().drop(columns="label").values
    ).all()
    assert list(b.to_frame(runs=[1]).index.get_level_values("run").unique()) == [1]
    assert isinstance(b.run(1), Trajectory) and isinstance(b, BatchTrajectory) and len(b) == 2


def test_plots_take_an_axes_and_return_the_figure() -> None:
    tr = simulate(0.05, valve=2e-4, params=BASE, faults=[LeakageFault(0.02, 0.1)], seed=0)
    b = simulate_batch(0.05, valve=2e-4, params=BASE, n_runs=3)
    assert isinstance(tr.plot(), Figure) and isinstance(b.plot(), Figure)
    fig = Figure()
    ax = fig.subplots()
    assert tr.plot(ax=ax) is fig
    assert b.plot(ax=ax, max_runs=2) is fig
    r = leakage_residual(tr.y2, tr.u1, tr.u2, BASE, dt=tr.dt)
    assert isinstance(r.plot(), Figure) and r.plot(ax=ax) is fig


def test_residual_carries_its_time_axis() -> None:
    tr = simulate(0.2, valve=2e-4, params=BASE, seed=0)
    r = leakage_residual(tr.y2, tr.u1, tr.u2, BASE)
    assert r.t_unit == "sample"
    np.testing.assert_array_equal(r.t, np.arange(tr.n_samples))
    r = leakage_residual(tr.y2, tr.u1, tr.u2, BASE, dt=tr.dt)
    assert r.t_unit == "s"
    np.testing.assert_allclose(r.t, tr.t)
    r = leakage_residual(tr.y2, tr.u1, tr.u2, BASE, t=tr.t + 5.0)
    np.testing.assert_array_equal(r.t, tr.t + 5.0)
    assert r.to_frame().index.name == "t" and r.to_frame().index[0] == 5.0
    f = friction_residual(tr.y1, tr.y2, dt=tr.dt, velocity=tr.v, params=BASE)
    np.testing.assert_allclose(f.t, tr.t)
    assert "friction residual" in f.summary() and isinstance(f.summary(), str)
    with pytest.raises(ValueError, match="not both"):
        leakage_residual(tr.y2, tr.u1, tr.u2, BASE, t=tr.t, dt=tr.dt)
    with pytest.raises(ValueError, match=r"\bt\b"):
        leakage_residual(tr.y2, tr.u1, tr.u2, BASE, t=tr.t[::-1])
    with pytest.raises(ValueError, match=r"\bdt\b"):
        leakage_residual(tr.y2, tr.u1, tr.u2, BASE, dt=0.0)


def test_plant_draw_is_public_and_in_the_trajectory() -> None:
    tr = simulate(0.05, valve=2e-4, params=BASE, seed=4, plant_uncertainty={"beta": 0.1})
    assert isinstance(tr.plant, PlantDraw)
    assert tr.plant.params.beta != BASE.beta and tr.params == tr.plant.params
    assert "beta x" in tr.summary()
    with pytest.raises(ValueError, match="plant_uncertainty"):
        simulate(
            0.05,
            valve=2e-4,
            seed=np.random.Generator(np.random.PCG64()),
            plant_uncertainty={"x": 1},
        )
