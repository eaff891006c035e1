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
from typing import Any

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


def _numpy_posterior(iso: Any) -> dict[str, np.ndarray]:
    """The isolator's posterior from its current sums by the numpy reference functions
    (``_posterior``, ``_evidence``), as the isolator computed it before issue 18."""
    from nhms_env.envs import _evidence as ev
    from nhms_env.envs import _posterior as po

    nk = len(iso._grids)
    s = iso.sums
    f = po.Fit(s, -iso.bank.centre, iso._p0_inv, iso._grids)
    usable = iso._usable
    _, _, t_ar = po.temper(s, f, iso.n_samples, usable)
    used = int(iso.n_samples.max()) // iso.block + 1
    blocks = {key: arr[:, :used] for key, arr in iso._blocks.items()}
    sw = ev.sandwich(blocks, s, iso._p0_inv, f.theta, f.delta)
    T = np.maximum(iso.temperature * t_ar[:, None], iso.temperature * sw)
    lbf = np.where(usable, po.log_bayes_factors(f, T, iso._grids, iso._spacing), -np.inf)
    kinds = np.logaddexp(iso._log_w[0] + lbf[:, :nk], iso._log_w[1] + lbf[:, nk:])
    lbf7 = np.concatenate([np.zeros((iso.n, 1)), kinds], axis=1)
    b = po.moderated_softmax(iso._log_prior + lbf7, iso.evidence_error * np.abs(lbf7))
    return {"theta": f.theta, "T": T, "lbf": lbf, "belief": b}


@pytest.mark.parametrize("name", ["nominal", "mismatch"])
def test_compiled_posterior_equals_the_numpy_reference(name: str) -> None:
    """At states along a vector episode (detections and rebuilds included), the compiled
    posterior equals the numpy functions it replaced: to 1e-12 (relative, or absolute for
    values near 0) without nuisance; with it the
    same decisions and beliefs to 0.05 (the nuisance posterior's conditioning, module
    docstring)."""
    from nhms_env.envs import NHMSActiveDiagnosisVectorEnv

    kw = MAKE.case_kwargs(name) | {"horizon": 160}
    env = NHMSActiveDiagnosisVectorEnv(num_envs=4, **kw)
    env.reset(seed=7)
    iso = env._core.isolator
    acts = np.stack([MAKE.actions(7 + i, 160) for i in range(4)], axis=1)
    for k, a in enumerate(acts[:-1]):
        env.step(a)
        if k % 40 != 39:
            continue
        ref = _numpy_posterior(iso)
        got = {"theta": iso.theta_hat, "T": iso.variant_temper, "lbf": iso._lbf}
        got["belief"] = iso.belief
        if name == "nominal":
            for key, v in ref.items():
                np.testing.assert_allclose(got[key], v, rtol=1e-12, atol=1e-12)
        else:
            np.testing.assert_allclose(got["belief"], ref["belief"], atol=0.05)
            np.testing.assert_array_equal(got["belief"].argmax(1), ref["belief"].argmax(1))


def test_parallel_kernels_give_the_serial_results() -> None:
    """numba's threads (the parallel posterior driver) change nothing: the same episode of
    each sub-env bit for bit."""
    from nhms_env.envs import NHMSActiveDiagnosisVectorEnv

    kw = MAKE.case_kwargs("mismatch") | {"horizon": 120}
    acts = np.stack([MAKE.actions(3 + i, 120) for i in range(3)], axis=1)
    runs = []
    for threads in (1, 2):
        env = NHMSActiveDiagnosisVectorEnv(num_envs=3, num_threads=threads, **kw)
        obs, _ = env.reset(seed=3)
        rec = [obs]
        for a in acts:
            rec.append(env.step(a)[0])
        runs.append(np.array(rec))
    np.testing.assert_array_equal(runs[0], runs[1])
