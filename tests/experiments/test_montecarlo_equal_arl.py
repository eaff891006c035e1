"""Detectors compared at equal in-control ARL: ``nhms benchmark --arl0 SECONDS`` and
``BenchmarkConfig(arl0_s=...)``."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

import detectors
from nhms_env.experiments.montecarlo import (
    EQUAL_ARL_COLUMNS,
    MAX_ARL0_S,
    BenchmarkConfig,
    DetectorCalibration,
    EqualARL,
    StatisticNoise,
    benchmark_detectors,
    calibrate_detectors,
    run_benchmark,
)
from nhms_env.experiments.montecarlo._equal_arl import calibration_target
from nhms_env.experiments.montecarlo._resolve import resolve_all

HERE = Path(__file__).parent
COLUMNS = [
    "scenario",
    "detector",
    "threshold",
    "arl0_target_s",
    "arl0_measured_s",
    "arl0_low_s",
    "arl0_high_s",
    "detection_probability",
    "mean_delay_s",
]
#: A small CLI benchmark: the plain CUSUM (Markov chain) and a third-party detector.
CLI = ["--runs", "3", "--scenarios", "leak_step_0.2", "--workers", "1", "--quiet"]
CLI += ["--detectors", "cusum,mc_plugins:Shewhart", "--arl0", "0.5", "--arl0-samples", "4e5"]
#: z of a two-sided 99.9 % normal interval
Z999 = float(stats.norm.ppf(0.9995))


#: the plugins, then the tree under test: the processes a test starts run the same nhms code
_PATH = os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH", "")) if p)


@pytest.fixture
def plugins(monkeypatch):
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", _PATH)
    import mc_plugins

    return mc_plugins


@pytest.fixture(scope="module")
def seeded_cli_runs(nhms, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The small CLI benchmark at seeds 3, 3 and 4 (``--out`` a, b, c), run once for the two
    tests below: the table and files of a run, and what its seed fixes. Run ``a`` goes
    through the real ``nhms`` console script; ``b`` and ``c`` through the same command line
    in this process (``nhms_env.cli.main``), which skips two interpreter start-ups, and
    makes the same-seed check compare the installed entry point with the in-process one."""
    from nhms_env.cli import main

    root = tmp_path_factory.mktemp("seeded")
    outs = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PYTHONPATH", _PATH)
        mp.syspath_prepend(str(HERE))
        for name, seed in (("a", "3"), ("b", "3"), ("c", "4")):
            args = ["benchmark", "--out", str(root / name), *CLI, "--seed", seed]
            if name == "a":
                run = nhms(*args)
                assert run.returncode == 0, run.stderr
            else:
                assert main(args) == 0
            outs[name] = root / name
    return outs


def test_columns_files_and_a_third_party_row(seeded_cli_runs: dict[str, Path]) -> None:
    out = seeded_cli_runs["a"]
    csv = pd.read_csv(out / "equal_arl.csv")
    parquet = pd.read_parquet(out / "equal_arl.parquet")
    assert list(csv.columns[:9]) == COLUMNS == EQUAL_ARL_COLUMNS
    assert list(parquet.columns) == list(csv.columns)
    assert set(csv["detector"]) == {"cusum", "mc_plugins:Shewhart"}
    assert len(csv) == 4  # 2 detectors x (leak_step_0.2 + the added fault_free)
    assert (csv["arl0_target_s"] == 0.5).all()
    faulty = csv[csv["scenario"] == "leak_step_0.2"]
    assert faulty["detection_probability"].between(0, 1).all()
    assert csv[csv["scenario"] == "fault_free"]["detection_probability"].isna().all()
    assert (out / "equal_arl.png").stat().st_size > 0
    assert "Equal in-control ARL" in (out / "summary.txt").read_text()
    assert "## Detectors at equal in-control ARL" in (out / "README.md").read_text()
    # the calibrated thresholds are points of the ROC table, with the same P_D
    roc = pd.read_csv(out / "roc.csv")
    for _, r in faulty.iterrows():
        hit = roc[(roc.detector == r.detector) & (roc.scenario == r.scenario)]
        hit = hit[np.isclose(hit.threshold, r.threshold, rtol=1e-12, atol=0)]
        assert len(hit) == 1 and hit.p_detect.iloc[0] == r.detection_probability


def test_same_seed_identical_table_other_seed_not(seeded_cli_runs: dict[str, Path]) -> None:
    tables = [(seeded_cli_runs[n] / "equal_arl.csv").read_bytes() for n in ("a", "b", "c")]
    assert tables[0] == tables[1]
    assert tables[0] != tables[2]  # Shewhart's simulated calibration follows the seed


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ("0", "--arl0"),
        ("-5", "--arl0"),
        ("nan", "--arl0"),
        ("inf", "--arl0"),
        ("1e309", "--arl0"),
        ("hour", "--arl0"),
        ("1e300", "--arl0"),
        (str(10 * MAX_ARL0_S), "--arl0"),
        ("1e-9", "--arl0"),
    ],
)
def test_bad_arl0_is_one_line_and_writes_nothing(
    nhms, tmp_path: Path, snapshot, value: str, needle: str
) -> None:
    before = snapshot(tmp_path)
    run = nhms("benchmark", "--out", str(tmp_path / "b"), "--runs", "2", "--arl0", value)
    run.assert_user_error(needle)
    assert snapshot(tmp_path) == before


def test_arl0_samples_alone_and_bad_budget(nhms, tmp_path: Path, snapshot) -> None:
    before = snapshot(tmp_path)
    nhms("benchmark", "--out", str(tmp_path / "b"), "--arl0-samples", "1e6").assert_user_error(
        "--arl0"
    )
    args = ["benchmark", "--out", str(tmp_path / "b"), "--arl0", "1", "--arl0-samples"]
    nhms(*args, "10").assert_user_error("arl0_max_samples")
    assert snapshot(tmp_path) == before


def test_arl0_within_warm_up_is_a_user_error(nhms, tmp_path: Path, snapshot) -> None:
    """The windowed GLRT cannot alarm in its first 1200 samples: ARL0 = 0.5 s is refused
    before any run, naming the detector (given by its former name, named by the registry's)."""
    before = snapshot(tmp_path)
    args = ["benchmark", "--out", str(tmp_path / "b"), "--runs", "2", "--quiet", "--workers"]
    args += ["1", "--detectors", "glrt_fixed", "--arl0", "0.5", "--arl0-samples", "2e5"]
    nhms(*args).assert_user_error("fixed_threshold_glrt", "warm-up")
    assert snapshot(tmp_path) == before


def test_cusum_threshold_is_threshold_for_arl() -> None:
    """The benchmark's CUSUM (k = 0.5, given mu0/sigma per run) calibrated to one hour at
    1 kHz is exactly threshold_for_arl of the CUSUM under its in-control model (mu0 = 0,
    sigma = 1 on white standard normal input), and its ARL0 is the chain's (exact)."""
    for arl0_s in (3600.0, 0.5):
        cfg = BenchmarkConfig.from_names(detectors="cusum", arl0_s=arl0_s)
        (cal,) = calibrate_detectors(cfg)
        expected = detectors.threshold_for_arl(detectors.CUSUM(k=0.5), arl0_s * 1000.0)
        assert cal.threshold == expected
        assert cal.measured.method == "markov-chain"
        assert math.isclose(cal.measured.arl, arl0_s * 1000.0, rel_tol=1e-6)


def test_third_party_threshold_against_its_exact_arl(plugins) -> None:
    """Shewhart |z| > h has ARL0 = 1 / (2 Phi(-h)) exactly: the calibrated h lies in the
    calibration's own threshold interval around the exact one, and the measured interval
    covers the exact ARL0 of the calibrated h."""
    cfg = BenchmarkConfig.from_names(
        detectors="mc_plugins:Shewhart", arl0_s=0.4, arl0_max_samples=6e5, seed=1
    )
    (cal,) = calibrate_detectors(cfg)
    exact_h = float(stats.norm.isf(1.0 / (2 * 400.0)))
    assert cal.calibration.threshold_low <= exact_h <= cal.calibration.threshold_high
    true_arl = 1.0 / (2.0 * float(stats.norm.sf(cal.threshold)))
    assert cal.measured.ci_low <= true_arl <= cal.measured.ci_high


@settings(max_examples=25, deadline=None)
@given(
    cuts=st.lists(st.integers(1, 700), min_size=1, max_size=4),
    seed=st.integers(0, 2**32 - 1),
)
def test_statistic_noise_equals_the_benchmark_chain(cuts: list[int], seed: int) -> None:
    """The adaptive GLRT's calibration input, sampled in any pieces, is exactly Eq. (41) of
    the windowed GLRT statistic of the whole stream, as the benchmark computes it per run;
    and the hysteresis on it is the paper's AdaptiveGLRT."""
    specs = benchmark_detectors(window=50)
    spec = next(s for s in specs if s.name == "adaptive_glrt")
    det, noise = calibration_target(spec, resolve_all(specs))
    assert isinstance(noise, StatisticNoise)
    rng = np.random.default_rng(seed)
    state = noise.start(rng)
    parts = []
    for n in cuts:
        x, state = noise.sample(rng, n, state)
        parts.append(x)
    got = np.concatenate(parts)
    white = np.random.default_rng(seed).standard_normal(got.size)
    glrt = detectors.WindowedGLRT(window=50, threshold=100.0).run(white).statistic
    ref = detectors.adaptive_cusum(glrt, delta=50.0, h=90.0, gamma0=30.0)
    assert np.array_equal(got, ref)
    paper = detectors.AdaptiveGLRT(window=50, h1=det.h1).run(white)
    assert np.array_equal(paper.statistic, det.run(got).statistic)


def _covers(cal) -> bool:
    """The measured 95 % interval covers the target, widened by the calibration's own
    99.9 % sampling error in log ARL (read from its 95 % interval at the threshold)."""
    c = cal.calibration
    spread = math.log(c.arl0_high / c.arl0_low) / 2.0 * Z999 / 1.96
    lo, hi = cal.measured.ci_low * math.exp(-spread), cal.measured.ci_high * math.exp(spread)
    return lo <= c.arl0_target <= hi


@pytest.mark.slow
def test_measured_interval_covers_the_target_at_short_arl0(plugins) -> None:
    """At ARL0 = 2 s (2000 samples; the GLRTs with a 100-sample window) every simulated
    detector is calibrated and measured by direct simulation (hundreds of alarms each): the
    measured interval covers the target within the calibration's own sampling error."""
    cfg = BenchmarkConfig.from_names(
        detectors="glrt_fixed,glrt_adaptive,glr_cusum,ewma,variance_cusum,mc_plugins:Shewhart",
        window=100,
        arl0_s=2.0,
        arl0_max_samples=2e6,
    )
    for cal in calibrate_detectors(cfg, workers=2):
        assert cal.calibration.method == "direct", cal.name
        assert cal.measured.method in ("geometric", "exponential-censored"), cal.name
        assert cal.measured.n_alarms >= 100, cal.name
        assert _covers(cal), (cal.name, cal.calibration.summary(), cal.measured.summary())


@pytest.mark.slow
def test_non_crossing_detector_by_search_and_refused_at_operational_rates(
    plugins, nhms, tmp_path: Path
) -> None:
    """A detector without threshold_crossing is calibrated by search (run at each trial
    threshold) and run again at the calibrated threshold; at one hour the search would need
    ~1e11 samples, refused in one line."""
    cfg = BenchmarkConfig.from_names(
        runs=3,
        scenarios="leak_step_0.2",
        detectors="mc_plugins:ShewhartPerThreshold,mc_plugins:Shewhart",
        arl0_s=0.03,
        arl0_max_samples=1e6,
    )
    res = run_benchmark(cfg, workers=1, progress=False)
    assert res.equal_arl is not None
    per, crossing = res.equal_arl.calibrations
    assert per.calibration.method == "search" and crossing.calibration.method == "direct"
    true_arl = 1.0 / (2.0 * float(stats.norm.sf(per.threshold)))
    assert per.measured.ci_low <= true_arl <= per.measured.ci_high
    table = res.to_frame("equal_arl")
    assert len(table[table.detector == "mc_plugins:ShewhartPerThreshold"]) == 2
    args = ["benchmark", "--out", str(tmp_path / "b"), "--runs", "2", "--quiet"]
    args += ["--detectors", "mc_plugins:ShewhartPerThreshold", "--arl0", "3600"]
    nhms(*args).assert_user_error("ShewhartPerThreshold", "max_samples")


@pytest.mark.slow
def test_dask_and_processes_equal_in_process(plugins) -> None:
    import distributed

    cfg = BenchmarkConfig.from_names(
        runs=2,
        chunk_size=1,
        scenarios="leak_step_0.2",
        detectors="cusum,ewma,mc_plugins:Shewhart",
        arl0_s=0.5,
        arl0_max_samples=4e5,
    )
    serial = run_benchmark(cfg, workers=1, progress=False).to_frame("equal_arl")
    pool = run_benchmark(cfg, workers=2, progress=False).to_frame("equal_arl")
    pd.testing.assert_frame_equal(serial, pool)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        dask = run_benchmark(cfg, scheduler=cluster.scheduler_address, progress=False)
    pd.testing.assert_frame_equal(serial, dask.to_frame("equal_arl"))


def test_result_object_follows_the_convention(plugins) -> None:
    from matplotlib.figure import Figure

    cfg = BenchmarkConfig.from_names(
        runs=2, scenarios="leak_step_0.2", detectors="cusum", arl0_s=0.5
    )
    res = run_benchmark(cfg, workers=1, progress=False)
    eq = res.equal_arl
    assert eq is not None
    assert list(eq.to_frame().columns[:9]) == COLUMNS
    assert isinstance(eq.plot(), Figure) and isinstance(res.plot(kind="equal_arl"), Figure)
    assert "cusum: h = " in eq.summary() and eq.summary() in res.summary()
    plain = run_benchmark(
        BenchmarkConfig.from_names(runs=2, scenarios="leak_step_0.2", detectors="cusum"),
        workers=1,
        progress=False,
    )
    assert plain.equal_arl is None
    with pytest.raises(ValueError, match="equal_arl"):
        plain.to_frame("equal_arl")
    with pytest.raises(ValueError, match="arl0_s"):
        plain.plot(kind="equal_arl")


def test_plot_of_a_measurement_without_alarms_draws_its_bound_silently() -> None:
    """A measured ARL0 of inf (no alarm in the measurement, as the adaptive GLRT at one
    hour) is drawn as its lower bound, without numpy warnings about inf - inf."""
    import warnings

    cal = detectors.ARLCalibration("d", "h", 1.0, 1e3, 1e3, 9e2, 1.1e3, 0.9, 1.1, 0.95, "direct")
    never = detectors.ARLEstimate(math.inf, 2e3, math.inf, 0.95, 400, 0, "exponential-censored")
    table = pd.DataFrame(columns=EQUAL_ARL_COLUMNS)
    eq = EqualARL(1.0, 1000.0, (DetectorCalibration("d", cal, never),), table)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = eq.plot()
    ax = fig.axes[1]
    assert [tuple(line.get_ydata()) for line in ax.lines if line.get_marker() == "^"] == [(2.0,)]


def test_worker_dying_during_calibration_is_an_incomplete_benchmark(
    plugins, tmp_path: Path, monkeypatch
) -> None:
    """A calibration worker killed (OOM killer, kill -9) is reported as a lost benchmark
    (nothing kept, nothing written), not as an internal error."""
    from nhms_env.experiments.montecarlo import BenchmarkIncompleteError

    monkeypatch.setenv("NHMS_MC_GATE", f"kill:{tmp_path}:3")
    cfg = BenchmarkConfig.from_names(
        runs=2,
        scenarios="leak_step_0.2",
        detectors="cusum,mc_plugins:Gate",
        arl0_s=0.5,
        arl0_max_samples=2e5,
    )
    out = tmp_path / "b"
    with pytest.raises(BenchmarkIncompleteError, match="while calibrating") as info:
        run_benchmark(cfg, out=out, workers=2, progress=False)
    assert info.value.finished == 0 and info.value.checkpoint is None
    assert not out.exists() and not (tmp_path / "b.checkpoint").exists()
