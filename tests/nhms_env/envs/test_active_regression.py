"""Issue 18: the compiled isolator gives today's beliefs and decisions (to 1e-9).

The fixture ``data/active_regression.npz`` was recorded by ``data/make_active_regression.py``
with the pure-numpy isolator (main before issue 18); these tests replay the same seeded
episodes (single env and vector env, with and without plant uncertainty) with the current
code.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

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
    np.testing.assert_allclose(got["belief"], FIXTURE[prefix + "belief"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["reward"], FIXTURE[prefix + "reward"], rtol=0, atol=1e-9)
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
