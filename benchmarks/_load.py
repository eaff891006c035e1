"""A competing multithreaded process for the "busy machine" rows of the benchmarks.

:func:`competing_openmp` starts a second python running a numba ``prange`` loop on numba's
OpenMP layer (GNU OpenMP, default spin-waiting: what a torch training loop or a second
experiment does to the cores) and stops it on exit. It ends by itself after ``limit`` s even
if the benchmark dies. :func:`run_child` runs a measurement snippet in a fresh interpreter, so
that each threading layer is measured in a process of its own (numba picks the layer once).
:func:`busy_machine` runs the default-threads / one-thread / OpenMP cases (``CASES``) quiet and
loaded, and :func:`busy_table` prints them.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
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


#: (label, NUMBA_THREADING_LAYER, num_threads); the second is the one-thread reference and the
#: last the alternative (numba's GNU OpenMP layer on 2 threads).
CASES: tuple[tuple[str, str | None, int | None], ...] = (
    ("nhms default (num_threads=None)", None, None),
    ("1 thread (num_threads=1)", None, 1),
    ("numba omp layer, 2 threads", "omp", 2),
)


@dataclass(frozen=True)
class BusyMachine:
    """Rates per (case label, "quiet"/"loaded"), each case's layer and threads, the loads."""

    rates: dict[tuple[str, str], float]
    info: dict[str, str]
    loads: dict[str, str]


def busy_machine(child: Callable[[int | None], str]) -> BusyMachine:
    """Run ``child(num_threads)`` (code printing JSON with ``rate``, ``layer``, ``threads``) for
    every case of ``CASES``, quiet and beside :func:`competing_openmp`."""
    from benchmarks._common import uptime

    rates: dict[tuple[str, str], float] = {}
    info: dict[str, str] = {}
    loads: dict[str, str] = {}
    for load in ("quiet", "loaded"):
        ctx = competing_openmp() if load == "loaded" else contextlib.nullcontext()
        with ctx:
            loads[load] = uptime()
            for label, layer, threads in CASES:
                r = run_child(child(threads), layer)
                rates[(label, load)] = float(r["rate"])
                info[label] = f"{r['layer']}, {r['threads']} thread(s)"
    return BusyMachine(rates, info, loads)


def busy_table(busy: BusyMachine, unit: str, fmt: str) -> list[str]:
    """The markdown table of :func:`busy_machine`: rates in ``unit`` formatted with ``fmt``,
    and each against one thread."""
    one = CASES[1][0]
    lines = [
        f"| case | layer, threads | quiet {unit} | loaded {unit} | "
        "quiet / 1 thread | loaded / 1 thread |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for label, _, _ in CASES:
        q, lo = busy.rates[(label, "quiet")], busy.rates[(label, "loaded")]
        lines.append(
            f"| {label} | {busy.info[label]} | {q:{fmt}} | {lo:{fmt}} | "
            f"{q / busy.rates[(one, 'quiet')]:.2f}x | {lo / busy.rates[(one, 'loaded')]:.2f}x |"
        )
    return lines
