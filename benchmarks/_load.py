"""A competing multithreaded process for the "busy machine" rows of the benchmarks.

:func:`competing_openmp` starts a second python running a numba ``prange`` loop on numba's
OpenMP layer (GNU OpenMP, default spin-waiting: what a torch training loop or a second
experiment does to the cores) and stops it on exit. It ends by itself after ``limit`` s even
if the benchmark dies. :func:`run_child` runs a measurement snippet in a fresh interpreter, so
that each threading layer is measured in a process of its own (numba picks the layer once).
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

_COMPETITOR = """
import sys, time
import numpy as np
from numba import njit, prange

@njit(parallel=True)
def work(a):
    s = 0.0
    for i in prange(a.size):
        s += np.sin(a[i])
    return s

a = np.ones(20000)
work(a)
print("ready", flush=True)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    work(a)
"""


@contextlib.contextmanager
def competing_openmp(limit: float = 900.0) -> Iterator[subprocess.Popen[str]]:
    """A busy OpenMP process beside the benchmark, running while the block runs."""
    env = dict(os.environ, NUMBA_THREADING_LAYER="omp")
    proc = subprocess.Popen(
        [sys.executable, "-c", _COMPETITOR, str(limit)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        if proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the competing OpenMP process did not start")
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_child(code: str, layer: str | None = None, timeout: float = 900.0) -> dict[str, Any]:
    """Run ``code`` (which prints one JSON object as its last line) in a fresh python, with
    ``NUMBA_THREADING_LAYER=layer`` if given; returns the object."""
    env = dict(os.environ)
    if layer is not None:
        env["NUMBA_THREADING_LAYER"] = layer
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"benchmark child failed:\n{out.stderr[-2000:]}")
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result
