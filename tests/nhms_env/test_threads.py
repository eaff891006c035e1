"""nhms's kernels and threads: fork-safe, leave other libraries' thread settings alone, and
never start GNU OpenMP by default (nhms_env/_threads.py).

numba picks its threading layer once per process, so each check that depends on the layer
runs in a fresh interpreter.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import subprocess
import sys
import textwrap
from typing import Any, cast

import numba
import numpy as np
import pytest

from nhms_env import NHMSVectorEnv, simulate_batch
from nhms_env._threads import NumbaThreads, launch, resolve_threads

HAS_TORCH = importlib.util.find_spec("torch") is not None


def _has_tbb() -> bool:
    try:
        importlib.metadata.distribution("tbb")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


HAS_TBB = _has_tbb()


def _run(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    full = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    full.update(env)
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=full,
        timeout=300,
        check=False,
    )


_STEP_EVERYTHING = """
    import numpy as np, gymnasium as gym
    import nhms_env
    from nhms_env import simulate_batch
    env = gym.make("nhms_env/NHMS-v0")
    env.reset(seed=0)
    env.step(np.zeros(2))
    act = gym.make("nhms_env/NHMSActiveDiagnosis-v0")
    act.reset(seed=0)
    for _ in range(5):
        act.step(act.action_space.sample())
    venv = gym.make_vec("nhms_env/NHMS-v0", num_envs=8, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    venv.step(np.zeros((8, 2)))
    simulate_batch(0.05, valve=2e-4, n_runs=4, seeds=[0, 1, 2, 3])
"""


@pytest.mark.skipif(not HAS_TORCH, reason="torch is not installed (not a dependency of nhms)")
def test_env_steps_leave_torch_thread_count_alone() -> None:
    # numba's OpenMP layer calls omp_set_num_threads when it starts: set_num_threads(1) would be
    # back to 2 after the first env step (torch already in use, as in a training loop)
    code = "import torch, nhms_env\ntorch.set_num_threads(1)\n"
    code += "assert torch.get_num_threads() == 1\n" + textwrap.dedent(_STEP_EVERYTHING)
    code += "\nprint('torch threads', torch.get_num_threads())\n"
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert "torch threads 1" in out.stdout


def _find_libgomp() -> str | None:
    import ctypes.util

    return ctypes.util.find_library("gomp")


@pytest.mark.skipif(_find_libgomp() is None, reason="no GNU OpenMP runtime on this machine")
def test_env_steps_leave_the_openmp_thread_count_alone() -> None:
    # What torch saw, without torch: numba's OpenMP layer calls omp_set_num_threads on the
    # process's GNU OpenMP runtime when it starts, so a count another library set (here 1)
    # would be replaced by numba's after the first env step.
    code = (
        "import ctypes, ctypes.util\n"
        "gomp = ctypes.CDLL(ctypes.util.find_library('gomp'), mode=ctypes.RTLD_GLOBAL)\n"
        "gomp.omp_set_num_threads(1)\n"
        "assert gomp.omp_get_max_threads() == 1\n"
        + textwrap.dedent(_STEP_EVERYTHING)
        + "\nprint('omp threads', gomp.omp_get_max_threads())\n"
    )
    out = _run(code, NUMBA_NUM_THREADS="2")
    assert out.returncode == 0, out.stderr
    assert "omp threads 1" in out.stdout, out.stdout
    # negative control: forcing numba onto GNU OpenMP with an explicit thread count does
    # change it, so the check above can fail
    forced = code.replace(
        "simulate_batch(0.05, valve=2e-4, n_runs=4, seeds=[0, 1, 2, 3])",
        "simulate_batch(0.05, valve=2e-4, n_runs=4, seeds=[0, 1, 2, 3], num_threads=2)",
    )
    assert forced != code
    out = _run(forced, NUMBA_NUM_THREADS="2", NUMBA_THREADING_LAYER="omp")
    assert out.returncode == 0, out.stderr
    assert "omp threads 2" in out.stdout, out.stdout


def test_fork_started_worker_runs_after_parent_stepped_envs() -> None:
    # A process that used GNU OpenMP cannot fork a child that uses it again; AsyncVectorEnv's
    # default context is fork.
    code = textwrap.dedent(_STEP_EVERYTHING) + textwrap.dedent("""
        import multiprocessing as mp

        def child():
            b = simulate_batch(0.05, valve=2e-4, n_runs=4, seeds=[0, 1, 2, 3])
            assert np.isfinite(b.pL).all()
            e = gym.make_vec(
                "nhms_env/NHMS-v0", num_envs=8, vectorization_mode="vector_entry_point"
            )
            e.reset(seed=0)
            e.step(np.zeros((8, 2)))
            a = gym.make("nhms_env/NHMSActiveDiagnosis-v0")
            a.reset(seed=0)
            a.step(a.action_space.sample())

        p = mp.get_context("fork").Process(target=child)
        p.start()
        p.join(120)
        print("child exit", p.exitcode)
    """)
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert "child exit 0" in out.stdout, out.stdout + out.stderr


def test_openmp_layer_default_starts_no_threading_layer() -> None:
    # With numba forced onto GNU OpenMP the defaults run the serial kernels, which never
    # start a threading layer (so neither torch's thread count nor fork is affected);
    # an explicit num_threads is obeyed.
    code = textwrap.dedent(_STEP_EVERYTHING) + textwrap.dedent("""
        from numba.np.ufunc import parallel
        from nhms_env import _threads
        print("started", parallel._is_initialized, _threads.resolve_threads())
        simulate_batch(0.05, valve=2e-4, n_runs=4, seeds=[0, 1, 2, 3], num_threads=2)
        print("explicit", parallel._is_initialized, _threads.threading_layer())
    """)
    out = _run(code, NUMBA_THREADING_LAYER="omp")
    assert out.returncode == 0, out.stderr
    assert "started False 1" in out.stdout
    if numba.config.NUMBA_NUM_THREADS >= 2:  # type: ignore[attr-defined]
        assert "explicit True omp" in out.stdout


@pytest.mark.skipif(not HAS_TBB, reason="the tbb package is not installed (x86-64 only)")
def test_default_layer_is_tbb_when_installed() -> None:
    # pip's numba does not search the venv's lib/ where the tbb wheel puts libtbb: without
    # nhms loading it by path numba fell back to GNU OpenMP.
    out = _run(
        """
        import nhms_env
        from nhms_env import simulate_batch, _threads
        simulate_batch(0.05, valve=2e-4, n_runs=4, seeds=[0, 1, 2, 3], num_threads=2)
        import numba
        print("layer", numba.threading_layer(), _threads.parallel_is_safe())
        """
    )
    assert out.returncode == 0, out.stderr
    assert "layer tbb True" in out.stdout


def test_numba_threads_restores_the_callers_setting() -> None:
    before = numba.get_num_threads()
    with NumbaThreads(1):
        assert resolve_threads() == 1
        top = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
        assert resolve_threads(top) == top  # an explicit request wins
        assert resolve_threads(top + 5) == top  # capped at numba's pool
        assert numba.get_num_threads() == before  # 1 selects the serial kernels, no call
    assert numba.get_num_threads() == before
    if numba.config.NUMBA_NUM_THREADS >= 2:  # type: ignore[attr-defined]
        numba.set_num_threads(1)
        try:
            ctx = NumbaThreads(2)
            with ctx:
                assert numba.get_num_threads() == 2
                with ctx:  # re-entrant
                    assert resolve_threads() == 2
                assert numba.get_num_threads() == 2
            assert numba.get_num_threads() == 1
        finally:
            numba.set_num_threads(before)


def test_launch_picks_serial_for_one_thread_or_one_item() -> None:
    calls: list[str] = []
    launch(lambda: calls.append("par"), lambda: calls.append("ser"), 10, threads=1)
    launch(lambda: calls.append("par"), lambda: calls.append("ser"), 1, threads=2)
    assert calls == ["ser", "ser"]
    if numba.config.NUMBA_NUM_THREADS >= 2:  # type: ignore[attr-defined]
        launch(lambda: calls.append("par"), lambda: calls.append("ser"), 10, threads=2)
        assert calls[-1] == "par"


def test_launch_hands_out_items_in_chunks_as_threads_come_free() -> None:
    """A parallel launch runs in chunks of about 1/8 of a thread's share (numba's default is
    one block per thread, which left a thread idle while the other finished the costlier
    episodes), and leaves the caller's chunk size as it was."""
    if resolve_threads(2) < 2:
        pytest.skip("numba's thread pool has one thread here: there is no parallel run")
    seen: list[int] = []

    def parallel() -> None:
        seen.append(numba.get_parallel_chunksize())

    before = numba.get_parallel_chunksize()
    for size in (256, 5120, 40, 2):
        launch(parallel, lambda: None, size, threads=2)
    assert seen == [16, 320, 2, 1]
    assert numba.get_parallel_chunksize() == before


def test_serial_and_parallel_kernels_give_identical_results() -> None:
    if resolve_threads(2) < 2:
        pytest.skip("numba's thread pool has one thread here: there is no parallel run")
    kw: dict[str, Any] = dict(valve=2e-4 + 2e-5 * np.sin(np.arange(200) * 0.3), seeds=[*range(6)])
    one = simulate_batch(0.2, num_threads=1, **kw)
    two = simulate_batch(0.2, num_threads=2, **kw)
    np.testing.assert_array_equal(one.pL, two.pL)
    np.testing.assert_array_equal(one.y2, two.y2)
    envs = [NHMSVectorEnv(8, num_threads=k) for k in (1, 2)]
    obs = [e.reset(seed=3)[0] for e in envs]
    a = np.tile([[0.3, -0.2]], (8, 1))
    for _ in range(50):
        obs = [e.step(a)[0] for e in envs]
    np.testing.assert_array_equal(obs[0], obs[1])


def test_num_threads_is_checked() -> None:
    with pytest.raises(ValueError, match="num_threads"):
        simulate_batch(0.05, valve=2e-4, n_runs=2, num_threads=0)
    with pytest.raises(ValueError, match="num_threads"):
        simulate_batch(0.05, valve=2e-4, n_runs=2, num_threads=cast(Any, True))


_TWINS = """
from numba import prange
from numba.np.ufunc import parallel as layer
from nhms_env._threads import compile_twice


def _fill(out):
    for i in prange(out.shape[0]):
        out[i] = 2.0 * i + 1.0


fill, fill_serial = compile_twice(_fill)
"""

_USE_TWINS = """
    import sys, numpy as np
    sys.path.insert(0, {where!r})
    from twins import fill, fill_serial, layer
    a, b = np.zeros(64), np.zeros(64)
    fill_serial(a)
    started_by_serial = bool(layer._is_initialized)
    fill(b)
    hits = [sum(k.stats.cache_hits.values()) for k in (fill, fill_serial)]
    print(started_by_serial, bool(layer._is_initialized), hits, (a == b).all())
"""


def test_compile_twice_keeps_the_two_builds_apart_in_numbas_cache(tmp_path: Any) -> None:
    # numba's cache index has no key for the parallel flag (numba issue 6845): without its
    # own name, the build cached first would be loaded for both in the next process
    (tmp_path / "twins.py").write_text(_TWINS)
    code = _USE_TWINS.format(where=str(tmp_path))
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "NUMBA_NUM_THREADS": "2"}
    cold, warm = _run(code, **env), _run(code, **env)
    assert cold.returncode == 0 and warm.returncode == 0, cold.stderr + warm.stderr
    # only the parallel build starts a threading layer, also when both load from the cache
    assert cold.stdout.split() == ["False", "True", "[0,", "0]", "True"]
    assert warm.stdout.split() == ["False", "True", "[1,", "1]", "True"]
    assert len(list((tmp_path / "cache").rglob("*.nbi"))) == 2
