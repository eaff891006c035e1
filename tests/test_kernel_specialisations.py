"""No numba kernel is compiled for a literal argument type, nor the integrator's run twice.

A literal argument (``f(x, 0)``, or a loop-carried variable that starts at a literal) makes
numba compile the callee once for ``Literal[int](0)`` and again for ``int64``: for the
integrator's ``advance`` that was about 30 s of a cold ``nhms reproduce``. In a fresh
interpreter with an empty numba cache (a kernel loaded from the cache does not list the
signatures of the kernels it calls), after the simulator, the windowed GLRT and the GLRT
scan have run, no dispatcher of ours holds a signature with a literal type. Slow: it
compiles the integrator cold (about a minute).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

_CODE = """
import gc
import numpy as np
from numba.core.dispatcher import Dispatcher
import detectors
from nhms_env import simulate, simulate_batch

simulate_batch(0.05, valve=1.6e-3, seeds=[0, 1])
simulate_batch(0.05, valve=1.6e-3, seeds=[0, 1], num_threads=1)
# per-run commands, one of them shared, and a single run: the same compiled kernels
simulate_batch(0.05, valve=[1.6e-3, 1.5e-3], seeds=[0, 1])
simulate_batch(0.05, valve=[1.6e-3, 1.5e-3], seeds=[0, 1], num_threads=1)
simulate(0.05, valve=1.6e-3, seed=0)
x = np.random.default_rng(0).standard_normal(400)
detectors.WindowedGLRT(threshold=1e9, window=50).run(x)
detectors.glrt_scan(x[:100])
PACKAGES = ("nhms_env", "detectors")
bad, seen = [], 0
for o in gc.get_objects():
    ours = isinstance(o, Dispatcher) and o.py_func.__module__.split(".")[0] in PACKAGES
    if ours:
        seen += bool(o.signatures)
        for sig in o.signatures:
            if any("Literal" in str(t) for t in sig):
                bad.append(f"{o.py_func.__module__}.{o.py_func.__qualname__}{sig}")
from nhms_env import _integrator
print(len(_integrator._simulate_run.signatures))
kernels = (_integrator.simulate_kernel, _integrator.simulate_kernel_serial)
print(*(len(k.signatures) for k in kernels))
print(seen)
print(bad)
"""


@pytest.mark.slow
def test_no_kernel_is_specialised_on_a_literal(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    out = subprocess.run(
        [sys.executable, "-c", _CODE], capture_output=True, text=True, env=env, timeout=900,
        check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    runs, kernels, seen, bad = out.stdout.strip().splitlines()[-4:]
    assert int(seen) >= 10  # the workload reached the kernels
    assert bad == "[]", bad
    # one run of the integrator's loop serves the parallel and the serial batch kernels
    # (prange's unsigned index is passed as an int64)
    assert int(runs) == 1, runs
    # a shared command row (a read-only broadcast) and per-run rows are one argument type
    assert kernels == "1 1", kernels


_ENV_CODE = """
import gc, pickle
import numpy as np, gymnasium as gym
from numba.core.dispatcher import Dispatcher
import nhms_env

env = gym.make("nhms_env/NHMSActiveDiagnosis-v0")
env.reset(seed=0)
for _ in range(120):
    env.step(np.zeros(2, dtype=np.float32))
copy = pickle.loads(pickle.dumps(env.unwrapped))
copy.reset(seed=1)
for _ in range(120):
    copy.step(np.zeros(2))
venv = gym.make_vec(
    "nhms_env/NHMSActiveDiagnosis-v0", num_envs=3, vectorization_mode="vector_entry_point"
)
venv.reset(seed=0)
for _ in range(120):
    venv.step(np.zeros((3, 2)))
# the model's constants are compiled for the parameter array and for the effective tuple
ON_PURPOSE = {"nhms_env.model.flow_gain", "nhms_env.model.model_constants"}
twice = []
for o in gc.get_objects():
    if isinstance(o, Dispatcher) and o.py_func.__module__.startswith("nhms_env"):
        name = f"{o.py_func.__module__}.{o.py_func.__qualname__}"
        if len(o.signatures) > 1 and name not in ON_PURPOSE:
            twice.append(f"{name}: {[str(s) for s in o.signatures]}")
print(twice)
"""


def test_the_active_envs_compile_each_kernel_once() -> None:
    """The single env (float32 actions), a pickled copy of it and the native vector env call
    every compiled kernel with one argument type. A read-only mask (the isolator's "all
    episodes" array, which a pickled copy gets back writable), a column view of the
    observations or of the commands each made numba compile the isolator's kernels again:
    67 s of CPU for this workload on an empty cache at level 1, 41 s with one type each.
    Run on the suite's cache, where a top-level kernel lists the signatures it was called
    with."""
    out = subprocess.run(
        [sys.executable, "-c", _ENV_CODE], capture_output=True, text=True, timeout=900,
        check=False, env=dict(os.environ, MPLBACKEND="Agg"),
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
