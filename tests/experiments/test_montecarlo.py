"""Monte Carlo benchmark: seeding independent of chunking, workers and backend."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark, run_seed

SMALL = dict(runs=4, scenarios="fault_free,leak_step_0.2", detectors="cusum,glr_cusum,ewma")


def _frames(res) -> list[pd.DataFrame]:  # type: ignore[no-untyped-def]
    return [res.runs, res.roc, res.summary_table, res.arl]


def _equal(a, b) -> None:  # type: ignore[no-untyped-def]
    for fa, fb in zip(_frames(a), _frames(b), strict=True):
        pd.testing.assert_frame_equal(fa, fb)


@pytest.fixture(scope="module")
def serial():  # type: ignore[no-untyped-def]
    cfg = BenchmarkConfig.from_names(chunk_size=4, **SMALL)
    return run_benchmark(cfg, workers=1, progress=False)


def test_run_seeds_are_distinct() -> None:
    states = {tuple(run_seed(0, j, i).generate_state(2)) for j in range(3) for i in range(50)}
    assert len(states) == 150
    assert (
        run_seed(0, 1, 2).generate_state(4).tolist() == run_seed(0, 1, 2).generate_state(4).tolist()
    )


def test_chunking_does_not_change_results(serial) -> None:  # type: ignore[no-untyped-def]
    cfg = BenchmarkConfig.from_names(chunk_size=3, **SMALL)
    _equal(serial, run_benchmark(cfg, workers=1, progress=False))


def test_tables_are_consistent(serial) -> None:  # type: ignore[no-untyped-def]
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
def test_process_pool_equals_serial(serial) -> None:  # type: ignore[no-untyped-def]
    cfg = BenchmarkConfig.from_names(chunk_size=2, **SMALL)
    _equal(serial, run_benchmark(cfg, workers=2, progress=False))


@pytest.mark.slow
@pytest.mark.parametrize("processes", [False, True])
def test_dask_equals_local(serial, processes: bool) -> None:  # type: ignore[no-untyped-def]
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
