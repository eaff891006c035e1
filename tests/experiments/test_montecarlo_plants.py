"""Plant-model mismatch in the Monte Carlo benchmark: each run's true plant drawn from its own
seed while the residual and the detectors keep the nominal model."""

from __future__ import annotations

import pickle
import subprocess
import sys
import textwrap
from typing import Any

import numpy as np
import pandas as pd
import pytest
import statsmodels.api as sm
from scipy import stats

from nhms_env import PlantUncertainty, leakage_residual, simulate_batch, steady_state
from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark, run_chunk, run_seed
from nhms_env.experiments.montecarlo._checkpoint import fingerprint, load, save
from nhms_env.experiments.montecarlo._chunk import simulate_runs
from nhms_env.experiments.montecarlo._config import tasks
from nhms_env.experiments.scenarios import PAPER, plant_parameters

UNC = {"cL": 0.1, "flow_gain": 0.05}
SMALL: dict[str, Any] = dict(
    runs=4, scenarios="fault_free,leak_step_0.2", detectors="cusum,glr_cusum,ewma"
)
Z999 = stats.norm.ppf(0.9995)  # two-sided 99.9 %


def _equal(a, b) -> None:
    for name in ("runs", "roc", "summary", "arl", "plants"):
        pd.testing.assert_frame_equal(a.to_frame(name), b.to_frame(name))


@pytest.fixture(scope="module")
def uncertain():
    cfg = BenchmarkConfig.from_names(chunk_size=4, plant_uncertainty=UNC, **SMALL)
    return run_benchmark(cfg, workers=1, progress=False)


def test_config_takes_every_form_of_uncertainty() -> None:
    as_text = BenchmarkConfig(plant_uncertainty="cL=0.1,flow_gain=0.05")
    as_map = BenchmarkConfig(plant_uncertainty=UNC)
    assert isinstance(as_text.uncertainty, PlantUncertainty)
    assert as_text.uncertainty == as_map.uncertainty
    assert as_map.drawn_names == ("cL", "flow_gain")
    fixed = BenchmarkConfig(plant_uncertainty=PlantUncertainty(offset={"beta": 0.1}))
    assert fixed.drawn_names == ("beta",)
    # an uncertainty that perturbs nothing is the nominal plant
    assert BenchmarkConfig(plant_uncertainty={"cL": 0.0}).uncertainty is None
    assert BenchmarkConfig().plant_columns == (
        "pressure_std",
        "position_std",
        "train_mean",
        "train_std",
        "valid_fraction",
        "excess_kurtosis",
    )
    bads: tuple[tuple[Any, str], ...] = (
        ({"nope": 0.1}, "unknown name"),
        ("cL=x", "not a number"),
        (3, "mapping"),
    )
    for bad, msg in bads:
        with pytest.raises(ValueError, match=msg):
            BenchmarkConfig(plant_uncertainty=bad)


def test_config_with_uncertainty_pickles() -> None:
    """Workers and checkpoints copy the configuration; PlantUncertainty's read-only mappings
    do not pickle by themselves."""
    cfg = BenchmarkConfig(plant_uncertainty=PlantUncertainty({"cL": 0.1}, {"beta": 0.05}))
    back = pickle.loads(pickle.dumps(cfg))
    assert back.uncertainty == cfg.uncertainty and isinstance(back.uncertainty, PlantUncertainty)
    assert fingerprint(back) == fingerprint(cfg)  # every setting survives


def test_plants_table_holds_each_runs_drawn_plant(uncertain) -> None:
    plants = uncertain.plants
    assert list(plants.columns) == ["scenario", "run", *uncertain.config.plant_columns]
    assert (
        len(plants) == 2 * 4
        and plants.groupby("scenario")["run"].apply(list).tolist() == [[0, 1, 2, 3]] * 2
    )
    # the same draws as the simulator's for the run's own seed
    prm = plant_parameters()
    for j, name in enumerate(["fault_free", "leak_step_0.2"]):
        batch = simulate_batch(
            0.01,
            valve=1.6e-3,
            params=prm,
            noise=PAPER.noise,
            seeds=[run_seed(0, j, i) for i in range(4)],
            plant_uncertainty=UNC,
        )
        mine = plants[plants.scenario == name].reset_index(drop=True)
        expected = batch.plants_frame().reset_index(drop=True)
        pd.testing.assert_frame_equal(mine[list(expected.columns)], expected, check_names=False)
    assert plants["cL"].nunique() == 8  # every run its own plant
    text = uncertain.summary()
    assert "relative sd cL=0.1, flow_gain=0.05" in text and "nominal model" in text
    assert "relative sd cL=0.1, flow_gain=0.05" in uncertain.readme()


def test_chunking_does_not_change_uncertain_results(uncertain) -> None:
    cfg = BenchmarkConfig.from_names(chunk_size=3, plant_uncertainty=UNC, **SMALL)
    _equal(uncertain, run_benchmark(cfg, workers=1, progress=False))


@pytest.mark.slow
def test_process_pool_equals_serial_with_uncertainty(uncertain) -> None:
    cfg = BenchmarkConfig.from_names(chunk_size=2, plant_uncertainty=UNC, **SMALL)
    _equal(uncertain, run_benchmark(cfg, workers=2, progress=False))


@pytest.mark.slow
@pytest.mark.parametrize("processes", [False, True])
def test_dask_equals_local_with_uncertainty(uncertain, processes: bool) -> None:
    import distributed

    cfg = BenchmarkConfig.from_names(chunk_size=1, plant_uncertainty=UNC, **SMALL)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=processes, dashboard_address=None
    ) as cluster:
        res = run_benchmark(cfg, scheduler=cluster.scheduler_address, progress=False)
    _equal(uncertain, res)


def test_without_uncertainty_the_runs_are_the_plain_simulation() -> None:
    """No uncertainty: exactly the simulation and residual of the nominal benchmark, bit for
    bit (the simulator called without plant_uncertainty, as before the option existed)."""
    cfg = BenchmarkConfig.from_names(runs=3, scenarios="leak_step_0.1", detectors="cusum")
    prm = plant_parameters()
    batch = simulate_batch(
        cfg.duration,
        dt=PAPER.dt,
        valve=cfg.valve,
        supply=PAPER.supply,
        faults=list(cfg.scenarios[1].faults),
        params=prm,
        noise=PAPER.noise,
        seeds=[run_seed(0, 1, i) for i in range(3)],
    )
    sim = simulate_runs(cfg, 1, 0, 3)
    for r in range(3):
        ref = leakage_residual(batch.y2[r], batch.u1[r], batch.u2[r], prm, noise_std=0.0963)
        np.testing.assert_array_equal(sim.residual[r], ref.values)
        np.testing.assert_array_equal(sim.valid[r], ref.valid)
    assert all(not d.factors for d in sim.plants)
    exact = BenchmarkConfig.from_names(
        runs=3, scenarios="leak_step_0.1", detectors="cusum", plant_uncertainty={"cL": 0.0}
    )
    np.testing.assert_array_equal(simulate_runs(exact, 1, 0, 3).residual, sim.residual)


def _predicted_mean(c_l: float) -> float:
    """E[r] of the fault-free residual for a true base leakage ``c_l`` at x_v = 2e-4 m.

    The plant rests at its own equilibrium p_L (``steady_state``), so y2 = p_L + noise and
    r = Kq x_v sqrt(p - y2) - c_L,nominal y2 has the mean Delta c_L p_L plus Eq. (28)'s small
    noise bias (Gauss-Hermite quadrature over the noise).
    """
    prm = plant_parameters()
    z, w = np.polynomial.hermite_e.hermegauss(40)
    w = w / w.sum()
    p_l = steady_state(2e-4, PAPER.supply, prm.replace(cL=c_l))[2]
    flow = prm.flow_gain * 2e-4 * np.sum(w * np.sqrt(PAPER.supply - p_l - PAPER.pressure_std * z))
    return float(flow - prm.cL * p_l)


def test_residual_means_spread_as_the_drawn_leakage_predicts() -> None:
    """With c_L uncertain by 10 % the fault-free runs' in-control residual means move by
    Delta c_L p_L each (about 1.5 cm^3/s across runs, 400 times the noise of a 9000-sample
    mean); the nominal model's detectors see that offset. At x_v = 2e-4 m, where the residual
    is valid, so that Eq. (28)'s mean is known in closed form."""
    kw: dict[str, Any] = dict(
        runs=40, scenarios="fault_free", detectors="cusum", valve=2e-4, chunk_size=20
    )
    drawn = run_benchmark(
        BenchmarkConfig.from_names(plant_uncertainty={"cL": 0.1}, **kw), workers=1, progress=False
    ).plants
    nominal = run_benchmark(BenchmarkConfig.from_names(**kw), workers=1, progress=False).plants
    prm = plant_parameters()
    c_l = drawn["cL"].to_numpy()
    s = np.sqrt(np.log1p(0.1**2))  # the log-normal factor exp(s Z - s^2 / 2)
    assert stats.kstest(np.log(c_l / prm.cL) / s + s / 2, "norm").pvalue > 0.001
    pred = np.array([_predicted_mean(c) for c in c_l])
    m = drawn["train_mean"].to_numpy()
    m0 = nominal["train_mean"].to_numpy()
    # first order: Delta c_L p_L explains all but the noise of the mean
    first = (c_l - prm.cL) * np.array(
        [steady_state(2e-4, PAPER.supply, prm.replace(cL=c))[2] for c in c_l]
    )
    assert np.corrcoef(m, first)[0, 1] > 0.999
    fit = sm.OLS(m, sm.add_constant(pred)).fit()
    (a, b), (sa, sb) = fit.params, fit.bse
    assert abs(b - 1.0) < Z999 * sb and abs(a) < Z999 * sa, fit.summary()
    # what is left is the noise of the mean, as without uncertainty (F test, 99.9 %)
    ratio = fit.resid.var(ddof=2) / m0.var(ddof=1)
    n = len(m)
    assert stats.f.ppf(0.0005, n - 2, n - 1) < ratio < stats.f.ppf(0.9995, n - 2, n - 1)
    # and it is the same noise: paired with the nominal runs it cancels (independent noise
    # would leave about twice the nominal variance)
    paired = sm.OLS(m - m0, sm.add_constant(pred - _predicted_mean(prm.cL))).fit()
    assert abs(paired.params[1] - 1.0) < Z999 * paired.bse[1]
    assert paired.resid.var(ddof=2) / (2 * m0.var(ddof=1)) < stats.f.ppf(0.0005, n - 2, n - 1)


def test_checkpoint_keeps_plants_and_names_the_uncertainty(tmp_path) -> None:
    cfg = BenchmarkConfig.from_names(
        runs=2, chunk_size=1, scenarios="fault_free", detectors="cusum", plant_uncertainty=UNC
    )
    assert fingerprint(cfg) != fingerprint(
        BenchmarkConfig.from_names(runs=2, chunk_size=1, scenarios="fault_free", detectors="cusum")
    )
    assert fingerprint(cfg) != fingerprint(BenchmarkConfig.from_names(
        runs=2, chunk_size=1, scenarios="fault_free", detectors="cusum",
        plant_uncertainty=PlantUncertainty(UNC, {"cL": 0.05}),
    ))  # fmt: skip
    chunks = [run_chunk(t) for t in tasks(cfg)[:1]]
    save(tmp_path / "c", cfg, chunks)
    back = load(tmp_path / "c", cfg)
    np.testing.assert_array_equal(back[0]["plants"], chunks[0]["plants"])
    other = BenchmarkConfig.from_names(
        runs=2, chunk_size=1, scenarios="fault_free", detectors="cusum", plant_uncertainty="cL=0.2"
    )
    with pytest.raises(ValueError, match="plant uncertainty"):
        load(tmp_path / "c", other)


@pytest.mark.parametrize("valve", [1.6e-3, 2e-4])
def test_the_residual_the_detectors_see_is_reported(valve: float) -> None:
    """At the default opening the residual is valid on a fraction of a percent of samples and
    far from Gaussian; at 2e-4 m everywhere valid and Gaussian. The summary says which."""
    cfg = BenchmarkConfig.from_names(
        runs=3, scenarios="fault_free", detectors="cusum", valve=valve, chunk_size=3
    )
    res = run_benchmark(cfg, workers=1, progress=False)
    p = res.plants
    n = round((cfg.train[1] - cfg.train[0]) / PAPER.dt)
    kurt_se = np.sqrt(24 / n)  # of the sample excess kurtosis of n Gaussian samples
    if valve == 2e-4:
        assert (p["valid_fraction"] == 1.0).all()
        assert (p["excess_kurtosis"].abs() < 4 * kurt_se).all()
        assert "does not hold" not in res.summary()
    else:
        assert (p["valid_fraction"] < 0.01).all()
        assert (p["excess_kurtosis"] < -0.5).all()  # > 10 standard errors from Gaussian
        assert "does not hold" in res.summary() and "--valve 2e-4" in res.summary()
        assert "does not hold" in res.readme()


def test_chunk_runner_leaves_numba_threads_alone() -> None:
    """The chunk runner saved, set and restored numba's thread count by hand, which started
    numba's threading layer in every worker; it now only selects the serial kernels."""
    code = textwrap.dedent(
        """
        import numba
        from numba.np.ufunc import parallel
        from nhms_env.experiments.montecarlo import BenchmarkConfig, run_chunk
        from nhms_env.experiments.montecarlo._config import tasks
        cfg = BenchmarkConfig.from_names(runs=1, scenarios="fault_free", detectors="cusum")
        run_chunk(tasks(cfg)[0])
        started = parallel._is_initialized
        # (asking numba for its thread count starts the layer, so only afterwards)
        print(started, numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.split() == ["False", "True"], out.stdout + out.stderr


def test_in_control_from_is_checked_and_fingerprinted() -> None:
    with pytest.raises(ValueError, match=r"in_control_from must be one of \('training', 'model'\)"):
        BenchmarkConfig(in_control_from="rig")
    assert fingerprint(BenchmarkConfig(in_control_from="model")) != fingerprint(BenchmarkConfig())


def test_model_calibrated_detectors_false_alarm_where_the_plant_is_off() -> None:
    """Detectors configured from the nominal model (its in-control mean and sd) on plants with
    c_L uncertain by only 2 %: at x_v = 2e-4 m a run's residual is off by delta = (E[r] - mu) /
    sigma model standard deviations (about 0.92 Z). The two-sided CUSUM (k = 0.5, h = 15)
    drifts up by |delta| - k per sample, so every run with |delta| > 0.6 must alarm within its
    8800 monitored samples; a run with |delta| < 0.1 drifts down by >= 0.4 per sample (ARL
    >= 1e6 samples per side by Siegmund's approximation, so P(alarm) < 0.02). Re-calibrated on
    each run's training segment, the same plants raise no more alarms than nominal ones."""
    from nhms_env.experiments.montecarlo._in_control import model_in_control

    kw: dict[str, Any] = dict(
        runs=40, scenarios="fault_free", detectors="cusum", valve=2e-4, chunk_size=20
    )
    cfg = BenchmarkConfig.from_names(plant_uncertainty={"cL": 0.02}, in_control_from="model", **kw)
    res = run_benchmark(cfg, workers=1, progress=False)
    mu, sigma = model_in_control(cfg)
    assert abs(mu - _predicted_mean(plant_parameters().cL)) < 4 * sigma / np.sqrt(50 * 9000)
    delta = (np.array([_predicted_mean(c) for c in res.plants["cL"]]) - mu) / sigma
    alarmed = res.runs["false_alarm"].to_numpy()
    assert alarmed[np.abs(delta) > 0.6].all()
    quiet = np.abs(delta) < 0.1
    assert alarmed[quiet].sum() <= stats.binom.ppf(0.999, quiet.sum(), 0.02)
    assert np.abs(delta).max() > 0.6 and quiet.any()  # both cases occur with this seed
    assert "the nominal model's mean" in res.summary()
    # the same plants, detectors re-calibrated on each run: the mismatch is absorbed
    training = run_benchmark(
        BenchmarkConfig.from_names(plant_uncertainty={"cL": 0.02}, **kw), workers=1, progress=False
    )
    n = len(alarmed)
    assert training.runs["false_alarm"].sum() <= stats.binom.ppf(0.999, n, 0.02)
    assert "each run's own training segment" in training.summary()


def test_model_calibration_does_not_depend_on_chunking() -> None:
    kw: dict[str, Any] = dict(
        runs=3, scenarios="fault_free,leak_step_0.1", detectors="cusum,ewma", valve=2e-4
    )
    one = BenchmarkConfig.from_names(
        in_control_from="model", chunk_size=1, plant_uncertainty=UNC, **kw
    )
    three = BenchmarkConfig.from_names(
        in_control_from="model", chunk_size=3, plant_uncertainty=UNC, **kw
    )
    _equal(
        run_benchmark(one, workers=1, progress=False),
        run_benchmark(three, workers=1, progress=False),
    )
