"""The reproduction: consistency of Figs. 7-9, determinism, outputs, and the paper's numbers
checked against tolerances from our own seed-to-seed spread (docs/reproduction.md)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from detectors import AdaptiveGLRT, detection_metrics
from nhms_env.experiments import (
    PAPER,
    PAPER_VALUES,
    analyse_residual,
    plant_parameters,
    reproduce,
    simulated_case,
)
from nhms_env.experiments._experiment_calibration import (
    CalibratedRun,
    calibrated_experiment,
    calibration_keys,
)
from nhms_env.experiments._shipped_calibrations import SHIPPED_MODE, SHIPPED_VALVE
from nhms_env.experiments.paper import (
    MODEL_EXACT_RIG,
    ExperimentRig,
    ExperimentRun,
    experiment_case,
    holding_pressure,
    validity_ratio,
)
from nhms_env.experiments.reproduce import CALIBRATED_KEYS, RESULT_KEYS

#: The operating point `nhms reproduce` selects with its default grid (docs/reproduction.md).
CHOSEN_VALVE = 1.6e-3
#: one xdist unit with test_reproduce_cache: ``growing_rigs`` reads two of the six
#: calibrations it simulates (``default_calibrations``, tests/experiments/conftest.py)
XDIST_GROUP = "default reproduce calibrations"


@pytest.mark.parametrize("mode", ["sliding", "growing"])
def test_fig7_maximum_is_fig8_at_14_3_s(mode: str) -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal(16000)
    x[14000:] += 0.5
    fa = np.zeros(x.size, bool)
    fa[14000:15000] = True
    r = analyse_residual(x, fa, mode=mode)
    k = round(PAPER.fig7_end / PAPER.dt)
    assert r.numbers["glrt_max"] == pytest.approx(r.glrt[k], rel=1e-9)
    assert r.fig7_times[0] == pytest.approx(13.102)
    assert 13.95 < r.numbers["glrt_argmax_time"] < 14.05


def test_same_seed_same_numbers() -> None:
    a = simulated_case(1.2e-3, [5], ["sliding"])[("sliding", 5)].numbers
    b = simulated_case(1.2e-3, [5], ["sliding"])[("sliding", 5)].numbers
    assert a == b


def test_validity_ratio_grows_with_opening() -> None:
    r = [validity_ratio(v) for v in (2e-4, 1e-3, 1.6e-3)]
    assert r[0] < 0.05 < r[1] < r[2]


@pytest.mark.slow
def test_paper_numbers_within_seed_spread() -> None:
    """The paper's single run lies inside our 3-sd prediction band at the chosen point.

    The band is mean +/- 3 sd over 12 seeds (a ~99.7 % normal prediction interval for one run,
    widened by the sd's own sampling error, a factor of about 1.3 at 12 seeds).
    """
    seeds = list(range(100, 112))
    res = simulated_case(CHOSEN_VALVE, seeds, ["growing"])
    for key in (
        "glrt_max",
        "fixed_threshold_delay",
        "adaptive_detection_delay",
        "adaptive_reversion_time",
    ):
        v = np.array([res[("growing", s)].numbers[key] for s in seeds])
        assert np.isfinite(v).all(), key
        m, sd = v.mean(), v.std(ddof=1)
        assert abs(PAPER_VALUES[key] - m) <= 3 * 1.3 * sd, (key, m, sd)
    fa = [res[("growing", s)].numbers["adaptive_false_alarms"] for s in seeds]
    assert np.mean(fa) < 1.0


def test_rig_draw_is_seeded_and_bounded() -> None:
    nom = plant_parameters()
    rig = ExperimentRig()
    a = rig.draw(nom, np.random.default_rng(7))
    b = rig.draw(nom, np.random.default_rng(7))
    assert a == b
    # 6 sd of a 5 % log-normal: the discharge coefficient cannot leave [0.74, 1.35] x nominal.
    assert 0.74 < a.Cd / nom.Cd < 1.35
    assert MODEL_EXACT_RIG.draw(nom, np.random.default_rng(7)) == nom
    with pytest.raises(ValueError, match="cl_rel_std"):
        ExperimentRig(cl_rel_std=-0.1)
    with pytest.raises(ValueError, match="settle"):
        experiment_case([60.0], 0, rig=ExperimentRig(settle=22.0))


@pytest.mark.slow
def test_experiment_like_case_detects_and_reverts() -> None:
    sp = holding_pressure(CHOSEN_VALVE)
    out = experiment_case([sp], [4, 5], duration=28.0)
    assert [e.seed for e in out] == [4, 5]
    assert out[0].params != out[1].params
    for e in out:
        n = e.analysis.numbers
        # Every rig detects the 0.2 leak and reverts after it (docs/reproduction.md).
        assert 0.0 <= n["adaptive_detection_delay"] < 0.5
        assert 0.0 <= n["adaptive_reversion_time"] < 1.0
        # Detection starts after the discarded settling period.
        assert e.t[0] == pytest.approx(ExperimentRig().settle)
        # The PI loop holds the position: the set point drifts by less than 0.1 mm.
        y = e.y1
        assert abs(y[-1000:].mean() - y[1000:15000].mean()) < 1e-4
    again = experiment_case([sp], [4], duration=28.0)[0].analysis.numbers
    np.testing.assert_equal(again, out[0].analysis.numbers)  # NaN-aware, exact
    frame = out[0].to_frame()
    assert len(frame) == out[0].t.size and {"residual", "g", "alarm"} <= set(frame.columns)
    assert "rig seed 4" in out[0].summary()


@pytest.mark.slow
def test_reproduce_writes_everything(tmp_path) -> None:
    out = tmp_path / "res"
    rep = reproduce(
        out,
        search_seeds=2,
        valves=(1.5e-3, 1.6e-3),
        set_points=(60.0,),
        validation_duration=10.0,
        experiment_seeds=2,
        progress=False,
        calibration_cache=tmp_path / "cache",
    )
    data = json.loads((out / "results.json").read_text())
    assert data["calibration_cache_hits"] == 0
    for k in (*RESULT_KEYS, *CALIBRATED_KEYS):
        assert k in data
    # the calibrated case: the sum over the rigs, seed 0's delays, and the claim itself
    cal = data["experiment"]["calibrated"]
    assert len(cal["runs"]) == 2 and cal["arl0_s"] == 3600.0
    assert data["experiment_calibrated_false_alarms"] == sum(r["false_alarms"] for r in cal["runs"])
    assert data["experiment_calibrated_false_alarms"] == 0
    assert data["experiment_calibrated_detection_delay"] == cal["runs"][0]["detection_delay"]
    assert data["experiment_calibrated_reversion_time"] == cal["runs"][0]["reversion_time"]
    assert cal["runs"][0]["seed"] == data["seeds"][0]
    assert "experiment_calibrated_false_alarms" in rep.summary()
    assert data["glrt_max"] == pytest.approx(rep.results["glrt_max"])
    assert data["operating_point"]["valve_opening_m"] in (1.5e-3, 1.6e-3)
    ex = data["experiment"]
    assert len(ex["runs"]) == 2 * 2  # two rigs x (headline + 60 bar)
    assert ex["set_point_load_pressure_bar"] == pytest.approx(
        holding_pressure(data["operating_point"]["valve_opening_m"])
    )
    for r in ex["runs"]:
        assert r["false_alarms"] == r["false_alarms_pre_fault"] + r["false_alarms_post_fault"]
    for name in (
        "REPORT.md",
        "fig06_residual.png",
        "fig07_glrt_vs_jump_time.png",
        "fig08_glrt_vs_end_time.png",
        "fig09_adaptive.png",
        "fig10_experiment_residual.png",
        "fig11_experiment_detector.png",
        "fig11_experiment_detector_calibrated.png",
        "fig03_05_validation_chosen.png",
        "search.csv",
    ):
        assert (out / name).stat().st_size > 0, name
    text = (out / "REPORT.md").read_text()
    assert "71.53" in text and "Validity ratio" in text
    assert "calibrated h1" in text and "False alarms over the 2 rigs: 0 at the calibrated" in text
    with pytest.raises(ValueError, match="--force"):
        reproduce(out, progress=False)
    # the same run again reads both calibrations from the cache, and nothing else changes
    reproduce(
        tmp_path / "again",
        search_seeds=2,
        valves=(1.5e-3, 1.6e-3),
        set_points=(60.0,),
        validation_duration=10.0,
        experiment_seeds=2,
        progress=False,
        calibration_cache=tmp_path / "cache",
    )
    again = json.loads((tmp_path / "again" / "results.json").read_text())
    assert again["calibration_cache_hits"] == 2
    for run_dependent in ("calibration_cache_hits", "elapsed_s_before_writing"):
        del again[run_dependent], data[run_dependent]
    assert again == data


def _fake_run() -> ExperimentRun:
    z = np.zeros(3)
    fa = np.zeros(16000, bool)
    fa[14000:15000] = True
    case = analyse_residual(np.random.default_rng(0).standard_normal(16000), fa)
    return ExperimentRun(1, 60.0, plant_parameters(), z, z, z, z, z, z.astype(bool), case)


def test_experiment_run_keeps_dict_access_with_a_deprecation_warning() -> None:
    run = _fake_run()
    with pytest.warns(DeprecationWarning, match=r"\.seed instead of \['seed'\]"):
        assert run["seed"] == 1
    with pytest.warns(DeprecationWarning):
        assert run["analysis"] is run.analysis
    with pytest.raises(KeyError):
        run["no such key"]
    with pytest.warns(DeprecationWarning):
        assert "residual" in run and "nope" not in run
    with pytest.warns(DeprecationWarning):
        assert "analysis" in run.keys()


@pytest.fixture(scope="module")
def growing_rigs(
    default_runs: list[ExperimentRun],
    default_calibrations: dict[str, Any],
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[list[ExperimentRun], list[CalibratedRun]]:
    """Rigs 0 and 1 at the chosen point (growing mode), each calibrated with seed 0.

    Built once for the two tests below. They are the default run's rigs 0 and 1 (the chosen
    point is the shipped one), and their calibrations are the ones the session simulated for
    all six (``default_calibrations``; test_reproduce_cache checks them bit for bit), handed
    to :func:`calibrated_experiment` as its ``shipped`` source: rig ``i`` draws from the
    ``i``-th child of ``SeedSequence(seed)`` and its own rig seed, so rigs 0 and 1 calibrated
    alone would be the same calibrations, under the same keys.
    """
    fresh = default_calibrations
    assert CHOSEN_VALVE == SHIPPED_VALVE and SHIPPED_MODE == "growing"
    runs = default_runs[:2]
    assert [r.seed for r in runs] == [0, 1]
    assert set(calibration_keys(runs, mode="growing", seed=0)) <= set(fresh)
    cal = calibrated_experiment(
        runs, mode="growing", seed=0, cache=tmp_path_factory.mktemp("cal"), shipped=fresh.get
    )
    return runs, cal


@pytest.mark.slow
def test_calibrated_threshold_raises_no_false_alarm_on_the_rigs(
    growing_rigs: tuple[list[ExperimentRun], list[CalibratedRun]],
) -> None:
    """h1 calibrated to ARL0 = 1 h on each rig's first 10 s: no false alarm on any rig, where
    the paper's h1 = 10 raises some on each (docs/reproduction.md)."""
    runs, cal = growing_rigs
    for c, r in zip(cal, runs, strict=True):
        assert c.stretch[1] <= PAPER.exp_fault_start
        assert c.calibration.n_samples == 10_000
        # counted again from the alarm itself, not read from the run's numbers
        m = detection_metrics(c.analysis.alarm, r.fault_active, dt=PAPER.dt)
        assert m.false_alarms == c.row()["false_alarms"] == 0
        assert r.analysis.numbers["adaptive_false_alarms"] >= 1
        assert c.h1 > PAPER.exp_h1 and c.h == pytest.approx(c.h1 + 80) and c.h2 == c.h1 / 2
        delay = c.row()["detection_delay"]
        assert np.isfinite(delay) and delay >= r.analysis.numbers["adaptive_detection_delay"]
        assert "calibrated h1" in c.summary() and len(c.to_frame()) == 1


def test_calibration_cache_reads_what_it_stored_and_misses_on_any_change(tmp_path) -> None:
    from nhms_env.experiments import _experiment_cache as cache

    stretch = np.arange(5.0).tobytes()
    key = cache.cache_key("calibrate_threshold", stretch, 3600.0, (1, 2))
    assert cache.load(tmp_path, key) is None
    cache.store(tmp_path, key, {"threshold": 361.5})
    assert cache.load(tmp_path, key) == {"threshold": 361.5}
    assert cache.load(None, key) is None
    # every part of the key matters, and bytes are not confused with their repr
    for other in (
        cache.cache_key("calibrate_threshold", np.arange(1.0, 6.0).tobytes(), 3600.0, (1, 2)),
        cache.cache_key("calibrate_threshold", stretch, 3600.5, (1, 2)),
        cache.cache_key("calibrate_threshold", stretch, 3600.0, (1, 3)),
        cache.cache_key("calibrate_threshold", repr(stretch), 3600.0, (1, 2)),
    ):
        assert other != key and cache.load(tmp_path, other) is None
    # an entry cut short is a miss, and is written again
    entry = next((tmp_path / "calibrations").glob("calibration-*.pkl"))
    entry.write_bytes(entry.read_bytes()[:5])
    assert cache.load(tmp_path, key) is None
    cache.store(tmp_path, key, {"threshold": 361.5})
    assert cache.load(tmp_path, key) == {"threshold": 361.5}
    # only its own entries are there (no temporary file left behind)
    assert [p.name for p in (tmp_path / "calibrations").iterdir()] == [entry.name]


def test_calibration_cache_directory_that_cannot_be_written_costs_only_the_cache(
    tmp_path,
) -> None:
    from nhms_env.experiments import _experiment_cache as cache

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    cache.store(blocker, "k", 1.0)  # no error: the result is kept, the cache is not
    assert cache.load(blocker, "k") is None and blocker.read_text() == "not a directory"


def test_calibrated_experiment_refuses_a_budget_too_small_for_the_tail_fit() -> None:
    with pytest.raises(ValueError, match=r"max_samples must hold 20 to 2000 runs of 54016"):
        calibrated_experiment([_fake_run()], mode="growing", max_samples=5e5)
    with pytest.raises(ValueError, match="max_samples"):
        calibrated_experiment([_fake_run()], mode="growing", max_samples=float("nan"))


@pytest.mark.slow
def test_calibration_interval_covers_a_five_times_longer_measurement(
    growing_rigs: tuple[list[ExperimentRun], list[CalibratedRun]],
) -> None:
    """The 1.3e6-sample design's stated ARL0 interval (240 tail-fit blocks) holds the ARL0
    that 6.5e6 fresh samples (1200 blocks, an independent seed) measure at the calibrated h1
    under the same fitted model (docs/reproduction.md: 6 of 6 rigs)."""
    from detectors import measure_arl0

    cal = growing_rigs[1][0].calibration  # rig 0, seed 0
    assert cal.calibration.n_runs == 24 and cal.calibration.run_length == 54_016
    det = cal.apply(AdaptiveGLRT(PAPER.delta, 1e12, PAPER.gamma0, 10.0, window=PAPER.window,
                                 n0_min=2, mode="growing"))  # fmt: skip
    ref = measure_arl0(
        det, seed=12345, noise=cal.noise, n_runs=120, run_length=54_016, max_samples=6.5e6,
        method="tail-fit",
    )  # fmt: skip
    assert cal.calibration.arl0_low <= ref.arl <= cal.calibration.arl0_high
    # the reference is itself tighter than the interval it checks
    assert ref.ci_high / ref.ci_low < cal.calibration.arl0_high / cal.calibration.arl0_low


def test_reproduce_refuses_a_cache_that_is_not_a_directory_before_running(tmp_path) -> None:
    with pytest.raises(ValueError, match="calibration_cache must be True, False or a directory"):
        reproduce(tmp_path / "out", calibration_cache=3, progress=False)  # type: ignore[arg-type]
    assert not (tmp_path / "out").exists()


def test_cli_no_cache_is_accepted_and_an_occupied_out_still_refused(nhms, tmp_path) -> None:
    out = tmp_path / "res"
    out.mkdir()
    (out / "mine.txt").write_text("not nhms's")
    r = nhms("reproduce", "--out", str(out), "--no-cache", "--quiet")
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "--force" in r.stderr
    assert (out / "mine.txt").read_text() == "not nhms's"
