"""Compiled replay of the isolator's bank: its rows re-run from sample 0 under the stored
commands (a re-linearisation), with the stepper's own integrator kernel.

:func:`replay` steps all rows sample by sample on the calling thread; :func:`replay_parallel`
spreads the rows over numba's threads, each row through all the samples (rows are
independent, so the outputs are the same bit for bit).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import prange

from .._integrator import step_kernel_serial, step_plant


@numba.njit(cache=True)
def replay(x, k, commands, R, P, seg_t, seg_v, nseg, jseg, h, dt, rtol, atol, status, fail_t, out):
    """Step the replay stepper's rows (``R`` per episode) through the stored ``commands``
    (episodes, >= samples - 1, 2), recording (position, load pressure) of every row at every
    sample in ``out`` (samples, episodes, R, 2): the stepper's own kernel, sample by sample,
    without a Python call per sample (the commands were checked when first applied). Returns
    the first failing row, or -1 (then every row is at the last sample)."""
    n_rows = x.shape[0]
    u1 = np.empty(n_rows)
    u2 = np.empty(n_rows)
    for r in range(n_rows):
        out[0, r // R, r % R, 0] = x[r, 0]
        out[0, r // R, r % R, 1] = x[r, 2]
    for s in range(out.shape[0] - 1):
        for r in range(n_rows):
            u1[r] = commands[r // R, s, 0]
            u2[r] = commands[r // R, s, 1]
        step_kernel_serial(
            x, k, u1, u2, P, seg_t, seg_v, nseg, jseg, h, dt, dt, rtol, atol, status, fail_t
        )
        for r in range(n_rows):
            if status[r] != 0:
                return r
        for r in range(n_rows):
            k[r] += 1
            out[s + 1, r // R, r % R, 0] = x[r, 0]
            out[s + 1, r // R, r % R, 1] = x[r, 2]
    return -1


@numba.njit(cache=True, parallel=True)
def replay_parallel(
    x, k, commands, R, P, seg_t, seg_v, nseg, jseg, h, dt, rtol, atol, status, fail_t, out
):  # fmt: skip
    """:func:`replay` with the rows spread over numba's threads, each row through all the
    samples (rows are independent: the same arithmetic per row, so the same outputs). Returns
    the failing row of the earliest failure (lowest row among equals), or -1."""
    n_rows = x.shape[0]
    S = out.shape[0]
    u1 = np.empty(n_rows)
    u2 = np.empty(n_rows)
    failed_at = np.full(n_rows, S)
    for r in prange(n_rows):
        out[0, r // R, r % R, 0] = x[r, 0]
        out[0, r // R, r % R, 1] = x[r, 2]
        for s in range(S - 1):
            u1[r] = commands[r // R, s, 0]
            u2[r] = commands[r // R, s, 1]
            step_plant(  # int64 like step_kernel's: one compiled step_plant for both
                np.int64(r), x, k, u1, u2, P, seg_t, seg_v, nseg, jseg, h, dt, dt, rtol, atol,
                status, fail_t,
            )  # fmt: skip
            if status[r] != 0:
                failed_at[r] = s
                break
            k[r] += 1
            out[s + 1, r // R, r % R, 0] = x[r, 0]
            out[s + 1, r // R, r % R, 1] = x[r, 2]
    bad = -1
    first = S
    for r in range(n_rows):
        if failed_at[r] < first:
            first = failed_at[r]
            bad = r
    return bad


def _salt_cache() -> None:
    # key the cached kernels by the integrator and model they inline
    import sys

    from detectors._kernels import salt_module

    from .. import _integrator, _schedule, model

    salt_module(sys.modules[__name__], _integrator, model, _schedule)


_salt_cache()
