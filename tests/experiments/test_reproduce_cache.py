"""The calibrations shipped for the default ``nhms reproduce`` (docs/reproduction.md): they are
those of the default run, read only for exactly their inputs, and (slow) simulating them
again gives the shipped results bit for bit."""

from __future__ import annotations

import dataclasses
import json
import lzma
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nhms_env.experiments import _shipped_calibrations as shipped
from nhms_env.experiments._experiment_calibration import calibrated_experiment, calibration_keys

#: one xdist unit with test_reproduce, which reads two of the six fresh calibrations
#: (``default_calibrations``, tests/experiments/conftest.py)
XDIST_GROUP = "default reproduce calibrations"


def test_the_shipped_calibrations_are_the_default_runs(default_runs: list[Any]) -> None:
    """Fails when a change to detectors, the experiment-like case or numpy/scipy makes the
    shipped file stale (recompute it: ``python -m nhms_env.experiments._shipped_calibrations``)."""
    from nhms_env.experiments.reproduce import DEFAULT_SET_POINTS, DEFAULT_VALVES

    assert shipped.SHIPPED_SET_POINTS == DEFAULT_SET_POINTS
    assert shipped.SHIPPED_VALVE in DEFAULT_VALVES
    assert [r.seed for r in default_runs] == list(range(6))
    keys = calibration_keys(default_runs, mode=shipped.SHIPPED_MODE)
    assert set(keys) == shipped.keys(), (
        "stale: run python -m nhms_env.experiments._shipped_calibrations"
    )
    # any other input is a miss: the target, the seed, the reading, the stretch
    for other in (
        calibration_keys(default_runs, mode=shipped.SHIPPED_MODE, arl0=3000.0),
        calibration_keys(default_runs, mode=shipped.SHIPPED_MODE, seed=1),
        calibration_keys(default_runs, mode="sliding"),
        calibration_keys(default_runs, mode=shipped.SHIPPED_MODE, stretch=9.0),
    ):
        assert not set(other) & shipped.keys()


def test_shipped_calibrations_are_read_only_where_asked(
    default_runs: list[Any], tmp_path: Path
) -> None:
    cache = tmp_path / "cache"
    got = calibrated_experiment(
        default_runs, mode=shipped.SHIPPED_MODE, cache=cache, shipped=shipped.load, workers=1
    )
    assert all(c.cached for c in got)
    assert not cache.exists()  # read from the package, nothing copied into the cache
    for c, key in zip(got, calibration_keys(default_runs, mode=shipped.SHIPPED_MODE), strict=True):
        cal = shipped.load(key)
        assert cal is not None and c.calibration is cal
        # the analysis at the shipped h1 is this run's own, and the claim holds
        assert c.h1 == cal.threshold > 10.0
        assert c.row()["false_alarms"] == 0
        low, high = c.row()["simulation_arl0_low_s"], c.row()["simulation_arl0_high_s"]
        assert low <= 3600.0 <= high


def _fields(cal: Any) -> Any:
    if dataclasses.is_dataclass(cal) and not isinstance(cal, type):
        return dataclasses.asdict(cal)
    return vars(cal)


@pytest.mark.slow
def test_simulating_the_shipped_calibrations_again_gives_them_bit_for_bit(
    default_calibrations: dict[str, Any], tmp_path: Path
) -> None:
    """The six calibrations simulated again (:func:`shipped.compute`, once per session)
    equal the shipped ones, and :func:`shipped.write` stores them as they are."""
    fresh = default_calibrations
    assert set(fresh) == shipped.keys()
    for key, cal in fresh.items():
        np.testing.assert_equal(_fields(cal), _fields(shipped.load(key)))
    path = tmp_path / "again.pkl.xz"
    assert shipped.write(path, fresh) == fresh
    with lzma.open(path, "rb") as f:
        stored = pickle.load(f)
    assert set(stored) == set(fresh)
    for key, cal in stored.items():
        np.testing.assert_equal(_fields(cal), _fields(fresh[key]))


@pytest.mark.slow
def test_first_reproduce_reads_the_shipped_calibrations(
    nhms: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``nhms reproduce`` with an empty calibration cache (a fresh environment) reads all
    six, writes none into the cache, and keeps the calibrated case's claims."""
    monkeypatch.setenv("NHMS_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "res"
    r = nhms("reproduce", "--out", str(out), "--quiet", timeout=1800.0)
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "results.json").read_text())
    assert data["calibration_cache_hits"] == 6
    assert not (tmp_path / "cache").exists()
    assert data["experiment_calibrated_false_alarms"] == 0
    for run in data["experiment"]["calibrated"]["runs"]:
        assert run["simulation_arl0_low_s"] <= 3600.0 <= run["simulation_arl0_high_s"]
