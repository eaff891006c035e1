"""Compile the analysis' kernels in a second process while ``nhms reproduce`` simulates (private).

In a fresh environment numba compiles every kernel on its first call, one after the other:
the integrator (about 8 s of CPU), then the windowed GLRT, the GLRT scan and the adaptive
GLRT of the analysis (about 11 s), all on one core while the other is idle. :func:`start`
runs :func:`main` in a child process that calls the analysis on a synthetic residual of the
paper's length in both readings of Eq. (40), with the types ``reproduce`` uses, so numba
compiles those kernels into its on-disk cache while the parent compiles the integrator and
simulates; the parent then loads them from the cache. numba writes its cache files by
rename, so two processes compiling the same kernel only duplicate the work. With a warm
cache the child loads the kernels and exits (about 2 s of CPU on the other core).

The child changes nothing but numba's cache: its output is discarded, and :func:`stop`
ends it if it is still running when the reproduction ends.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["main", "start", "stop"]


def start() -> subprocess.Popen[bytes] | None:
    """Start :func:`main` in a child process; None on one core or without numba's JIT."""
    if (os.cpu_count() or 1) < 2 or os.environ.get("NUMBA_DISABLE_JIT", "0") != "0":
        return None
    try:
        return subprocess.Popen(
            [sys.executable, "-m", __name__],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return None


def stop(proc: subprocess.Popen[bytes] | None) -> None:
    """End the child if it is still running, and reap it."""
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def main() -> None:
    """The analysis of one record in both readings (what the search calls after simulating),
    its costliest kernels first: the parent reaches the analysis by its cheap GLRT scan."""
    import numpy as np

    from detectors import AdaptiveGLRT

    from ._analysis import MODES, analyse_residual
    from .scenarios import PAPER as C

    n = round(C.duration / C.dt) + 1
    x = np.random.default_rng(0).standard_normal(n)
    fault = np.zeros(n, dtype=bool)
    fault[round(C.fault_start / C.dt) : round(C.fault_end / C.dt)] = True
    for mode in MODES:
        det = AdaptiveGLRT(C.delta, C.h, C.gamma0, C.h1, C.h1 / 2.0, window=C.window, n0_min=2,
                           mode=mode)  # fmt: skip
        det.run_with_glrt(x)
    for mode in MODES:
        analyse_residual(x, fault, mode=mode)


if __name__ == "__main__":
    main()
