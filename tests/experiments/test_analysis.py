"""The paper analysis of several records at once (``analyse_residuals``) is the serial loop of
``analyse_residual``, bit for bit, on two threads and on one."""

from __future__ import annotations

import dataclasses

import numpy as np

from nhms_env._threads import NumbaThreads
from nhms_env.experiments._analysis import CaseResult, analyse_residual, analyse_residuals
from nhms_env.experiments.scenarios import PAPER


def _jobs() -> list[dict]:
    n = round(PAPER.duration / PAPER.dt) + 1
    rng = np.random.default_rng(20261224)
    fault = np.zeros(n, dtype=bool)
    fault[round(PAPER.fault_start / PAPER.dt) : round(PAPER.fault_end / PAPER.dt)] = True
    jobs = []
    for i, mode in enumerate(["sliding", "growing", "growing"]):
        x = rng.standard_normal(n) * (1.0 + i) + 3.0 * fault  # a mean jump during the fault
        jobs.append({"x": x, "fault_active": fault, "mode": mode, "h1": 10.0 + 5 * i})
    return jobs


def _same(a: CaseResult, b: CaseResult) -> None:
    for f in dataclasses.fields(CaseResult):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y or all(  # NaN delays (a missed detection) compare by identity
                (x[k] == y[k]) or (x[k] != x[k] and y[k] != y[k]) for k in x
            ), f.name


def test_threads_give_the_serial_results_in_order() -> None:
    jobs = _jobs()
    serial = [analyse_residual(**job) for job in jobs]
    for together in (analyse_residuals(jobs), analyse_residuals(jobs[::-1])[::-1]):
        assert len(together) == len(jobs)
        for a, b in zip(serial, together, strict=True):
            _same(a, b)
    with NumbaThreads(1):
        for a, b in zip(serial, analyse_residuals(jobs), strict=True):
            _same(a, b)
    assert analyse_residuals([]) == []
