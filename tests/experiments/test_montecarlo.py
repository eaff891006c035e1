"""Monte Carlo benchmark: seeding independent of chunking, workers and backend."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import pytest

from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark, run_seed

SMALL: dict[str, Any] = dict(
    runs=4, scenarios="fault_free,leak_step_0.2", detectors="cusum,glr_cusum,ewma"
)


def _frames(res) -> list[pd.DataFrame]:
    return [res.runs, res.roc, res.summary_table, res.arl, res.plants]


def _equal(a, b) -> None:
    for fa, fb in zip(_frames(a), _frames(b), strict=True):
        pd.testing.assert_frame_equal(fa, fb)


@pytest.fixture(scope="module")
def serial():
    cfg = BenchmarkConfig.from_names(chunk_size=4, **SMALL)
    return run_benchmark(cfg, workers=1, progress=False)


def test_run_seeds_are_distinct() -> None:
    states = {tuple(run_seed(0, j, i).generate_state(2)) for j in range(3) for i in range(50)}
    assert len(states) == 150
    assert (
        run_seed(0, 1, 2).generate_state(4).tolist() == run_seed(0, 1, 2).generate_state(4).tolist()
    )


def test_chunking_does_not_change_results(serial) -> None:
    cfg = BenchmarkConfig.from_names(chunk_size=3, **SMALL)
    _equal(serial, run_benchmark(cfg, workers=1, progress=False))


def test_tables_are_consistent(serial) -> None:
    roc = serial.roc
    for _, g in roc.groupby(["scenario", "detector"]):
        g = g.sort_values("threshold")
        # First-crossing probabilities can only fall as the threshold rises.
        assert np.all(np.diff(g["p_false_alarm"].to_numpy()) <= 0)
        pd_ = g["p_detect"].to_numpy()
        if np.isfinite(pd_).all():
            assert np.all(np.diff(pd_) <= 0)
    s = serial.summary_table.set_index(["scenario", "detector"])
    # A 0.2 cm^3/s/bar leak at the default operating point is found by the GLR-CUSUM.
    assert s.loc[("leak_step_0.2", "glr_cusum"), "p_detect"] == 1.0
    assert len(serial.runs) == 2 * 4 * 3


@pytest.mark.slow
def test_process_pool_equals_serial(serial) -> None:
    cfg = BenchmarkConfig.from_names(chunk_size=2, **SMALL)
    _equal(serial, run_benchmark(cfg, workers=2, progress=False))


@pytest.mark.slow
@pytest.mark.parametrize("processes", [False, True])
def test_dask_equals_local(serial, processes: bool) -> None:
    import distributed

    cfg = BenchmarkConfig.from_names(chunk_size=1, **SMALL)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=processes, dashboard_address=None
    ) as cluster:
        res = run_benchmark(cfg, scheduler=cluster.scheduler_address, progress=False)
    _equal(serial, res)


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"runs": 0}, "runs"),
        ({"valve": 0.5}, "valve"),
        ({"scenarios": "nope"}, "unknown"),
        ({"detectors": "nope"}, "unknown"),
        ({"monitor_start": 13.5}, "warm-up"),
    ],
)
def test_bad_config(kw: dict, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        BenchmarkConfig.from_names(**kw)


@pytest.mark.parametrize(
    ("args", "name"),
    [(("a", 0, 0), "seed"), ((-1, 0, 0), "seed"), ((0, -1, 0), "scenario"), ((0, 0, 1.5), "run")],
)
def test_run_seed_names_the_bad_argument(args: tuple, name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name} must be a non-negative integer"):
        run_seed(*args)


def test_seeds_accept_numpy_integers() -> None:
    np_: Any = np  # the hints say int; numpy integers are what this test passes
    assert BenchmarkConfig(seed=np_.int64(3), runs=np_.int32(2)).seed == 3
    assert run_seed(np_.int64(3), 0, 1).entropy == 3
    bads: tuple[Any, ...] = ("a", -1, 1.5, None, True)
    for bad in bads:
        with pytest.raises(ValueError, match=r"^seed must be a non-negative integer"):
            BenchmarkConfig(seed=bad)


def test_memory_estimate_refuses_before_any_work() -> None:
    from nhms_env.experiments.montecarlo import MAX_RESULT_BYTES

    cfg = BenchmarkConfig(runs=10)
    per_run = cfg.result_bytes / 10
    assert BenchmarkConfig(runs=cfg.max_runs).result_bytes <= MAX_RESULT_BYTES
    with pytest.raises(ValueError, match=r"needs about .* the limit is 2 GiB"):
        BenchmarkConfig(runs=int(MAX_RESULT_BYTES / per_run) + 1)


def test_duplicate_names_are_refused() -> None:
    with pytest.raises(ValueError, match="'fault_free' is listed twice"):
        BenchmarkConfig.from_names(scenarios="fault_free,fault_free")
    spec = BenchmarkConfig().specs[0]
    with pytest.raises(ValueError, match="listed twice"):
        BenchmarkConfig(detectors=(spec, spec))


def test_result_convention(serial) -> None:
    from matplotlib.figure import Figure

    text = serial.summary()
    assert isinstance(text, str) and serial.summary_text() in text
    assert text.startswith("Monte Carlo benchmark: 4 runs x 2 scenarios x 3 detectors")
    frame = serial.to_frame()
    pd.testing.assert_frame_equal(frame, serial.summary_table)
    frame.loc[0, "runs"] = -1
    assert serial.summary_table.loc[0, "runs"] == 4  # a copy
    for name in ("runs", "roc", "arl", "plants"):
        pd.testing.assert_frame_equal(serial.to_frame(name), getattr(serial, name))
    assert "plant: the nominal model" in text and "valid on" in text
    with pytest.raises(ValueError, match="table must be one of"):
        serial.to_frame("nope")
    for kind in ("roc", "delay", "arl"):
        assert isinstance(serial.plot(kind=kind), Figure)
    fig = Figure()
    ax = fig.subplots()
    assert serial.plot(kind="roc", ax=ax) is fig  # one faulty scenario: drawn into ax
    assert len(ax.lines) == 3
    with pytest.raises(ValueError, match="kind must be one of"):
        serial.plot(kind="pie")
    with pytest.raises(ValueError, match="faulty scenarios"):
        serial.plot(scenario="fault_free")
