"""Issue 18: the compiled isolator gives today's beliefs and decisions.

The fixture ``data/active_regression.npz`` was recorded by ``data/make_active_regression.py``
with the pure-numpy isolator (main before issue 18); these tests replay the same seeded
episodes (single env and vector env, with and without plant uncertainty) with the current
code.

* Without nuisance (the nominal cases) beliefs and rewards agree to 1e-9 (measured: at most
  1.2e-10; a rebuild now adds its history's sums sample by sample where numpy summed some of
  them pairwise), decisions and the detection, onset and isolation steps exactly.
* With plant uncertainty the nuisance posterior is ill-conditioned (``A`` ~ 2.6e8 and nearly
  rank one at rest against a prior precision of 100: ``M u0`` cancels terms of 1.7e7 to give
  0.05), and the magnitude fit's grid maximum amplifies its rounding: main's own numpy code,
  with its two ``einsum("bij,bj->bi")`` replaced by the same products through ``matmul``,
  moves these beliefs by up to 3.1e-2 (seed 5; 8e-4 to 1.5e-3 for the others), with the
  same decisions. No reimplementation can hold them to 1e-9, so there the test requires every
  step's decision and the detection, onset and isolation steps exactly, and the beliefs to
  0.1 (the compiled code: at most 4.6e-2, seed 5).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

DATA = Path(__file__).with_name("data")


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "_make_active_regression", DATA / "make_active_regression.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


MAKE = _script()
FIXTURE = dict(np.load(DATA / "active_regression.npz"))


def _compare(prefix: str, got: dict[str, np.ndarray]) -> None:
    tol = 1e-9 if "nominal" in prefix else 0.1
    np.testing.assert_allclose(got["belief"], FIXTURE[prefix + "belief"], rtol=0, atol=tol)
    if tol == 1e-9:
        np.testing.assert_allclose(got["reward"], FIXTURE[prefix + "reward"], rtol=0, atol=tol)
    np.testing.assert_array_equal(got["decision"], FIXTURE[prefix + "decision"])
    np.testing.assert_array_equal(got["final"], FIXTURE[prefix + "final"])


@pytest.mark.parametrize("name", ["nominal", "mismatch"])
@pytest.mark.parametrize("seed", MAKE.SEEDS)
def test_single_env_matches_recorded_episodes(name: str, seed: int) -> None:
    _compare(f"single/{name}/{seed}/", MAKE.run_single(name, seed))


@pytest.mark.parametrize("name", ["nominal", "mismatch"])
def test_vector_env_matches_recorded_episodes(name: str) -> None:
    _compare(f"vector/{name}/", MAKE.run_vector(name))


def test_fixture_covers_detections_isolations_and_several_decisions() -> None:
    """The fixture exercises what the rewrite could break: alarms, rebuilds, isolations and
    more than one decided hypothesis."""
    finals = np.stack(
        [v for k, v in FIXTURE.items() if k.startswith("single/") and k.endswith("final")]
    )
    assert (finals[:, 0] > 0).sum() >= 4  # detections after the first sample (onset cases)
    assert (finals[:, 2] >= 0).sum() >= 8  # isolations
    assert len(set(finals[:, 4].tolist())) >= 3  # decided hypotheses


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, (60, 2), elements=st.floats(-4, 4)),
    st.floats(0.0, 1.0),
    st.floats(0.5, 6.0),
)
def test_compiled_cusums_are_detectors_cusum(z: np.ndarray, k: float, h: float) -> None:
    """The isolator's compiled detection CUSUMs follow ``detectors.CUSUM`` (one-sided, the
    four sides z0, -z0, z1, -z1): same alarms, same last zeros, restart after an alarm."""
    from detectors import CUSUM
    from nhms_env.envs._iso_step_kernels import detect

    n = 1
    cus = np.zeros((n, 4))
    last = np.zeros((n, 4), dtype=np.int64)
    onset = np.full(n, -1, dtype=np.int64)
    det_step = np.full(n, -1, dtype=np.int64)
    detected = np.zeros(n, dtype=bool)
    rebuilds = np.zeros(n, dtype=np.int64)
    alarmed = np.zeros(n, dtype=bool)
    ref = [CUSUM(k=k, h=h, two_sided=False) for _ in range(4)]
    ref_last = [0, 0, 0, 0]
    for t, (z0, z1) in enumerate(z):
        detect(
            np.ones(n, dtype=bool), np.array([[z0, z1]]), np.zeros((n, 0, 2)),
            np.zeros((n, 0)), np.zeros((n, 0, 0)), np.ones((n, 2)), np.array([t]), cus, last,
            onset, det_step, detected, rebuilds, k, h, alarmed,
        )  # fmt: skip
        fired = None
        for i, x in enumerate((z0, -z0, z1, -z1)):
            if ref[i].update(x) == 0.0:
                ref_last[i] = t
            if ref[i].alarm and fired is None:
                fired = ref_last[i] + 1
        assert bool(alarmed[0]) == (fired is not None)
        if fired is not None:
            assert onset[0] == fired
            for d in ref:
                d.reset()
            ref_last = [t] * 4
        np.testing.assert_array_equal(last[0], ref_last)
