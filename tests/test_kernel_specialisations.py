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
from nhms_env import simulate_batch

simulate_batch(0.05, valve=1.6e-3, seeds=[0, 1])
simulate_batch(0.05, valve=1.6e-3, seeds=[0, 1], num_threads=1)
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
    runs, seen, bad = out.stdout.strip().splitlines()[-3:]
    assert int(seen) >= 10  # the workload reached the kernels
    assert bad == "[]", bad
    # one run of the integrator's loop serves the parallel and the serial batch kernels
    # (prange's unsigned index is passed as an int64)
    assert int(runs) == 1, runs
