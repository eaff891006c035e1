"""Running prepared runs through the compiled integrator and the sensors.

The integrator's tolerances live here (one place for the simulator, the stepper and the envs).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import _integrator as _ig
from . import _threads
from ._sim_inputs import Prepared
from .measurement import measure

__all__ = ["ATOL", "RTOL", "SimulationError", "measure_runs", "raise_failure", "run_kernel"]

#: Integrator tolerances (relative; absolute per state y [m], ydot [m/s], pL [bar], z [m]).
#: Chosen from the accuracy study in benchmarks/simulator.py against Radau at rtol=1e-9. The
#: velocity's absolute tolerance is balanced against the pressure's: a local velocity error dv
#: moves pL by (4 beta / Vt) A dv h per step, ~5e-6 bar for 3e-7 m/s at h = 0.3 ms, below the
#: pressure's own 1e-5 bar (1e-7 m/s made the velocity bind and cost 1.3x the steps).
RTOL = 1e-6
ATOL = np.array([1e-8, 3e-7, 1e-5, 1e-8])


class SimulationError(RuntimeError):
    """The integration failed (a diverging or non-finite state); the message names t and x."""


def raise_failure(code: int, t_fail: float, x: np.ndarray, run: int | None = None) -> None:
    """Raise the :class:`SimulationError` of a kernel status ``code`` at ``t_fail`` [s]."""
    where = "" if run is None else f" in run {run}"
    what = "a non-finite or diverging state" if code == _ig.NOT_FINITE else "step size underflow"
    raise SimulationError(
        f"integration failed{where} at t = {t_fail:.9g} s ({what}); state y = {x[0]:.6g} m, "
        f"ydot = {x[1]:.6g} m/s, pL = {x[2]:.6g} bar, z = {x[3]:.6g} m"
    )


def _schedules(preps: Sequence[Prepared]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fault schedules padded to the longest: start times (R, S), rows (R, S, cols), counts."""
    R = len(preps)
    S = max(p.seg_t.size for p in preps)
    seg_t = np.full((R, S), np.inf)
    seg_v = np.zeros((R, S, preps[0].seg_v.shape[1]))
    nseg = np.zeros(R, dtype=np.int64)
    for i, p in enumerate(preps):
        m = p.seg_t.size
        seg_t[i, :m] = p.seg_t
        seg_v[i, :m] = p.seg_v
        nseg[i] = m
    return seg_t, seg_v, nseg


def _kernel_rows(u: np.ndarray) -> np.ndarray:
    """Commands (runs, samples) as the simulation kernel takes them, always one array type
    (read-only, C-contiguous), so that numba compiles it once: a row broadcast over the runs
    is passed as that one row, (1, samples)."""
    if u.shape[0] > 1 and u.strides[0] == 0:
        u = u[:1]
    v = np.ascontiguousarray(u, dtype=np.float64).view()
    v.flags.writeable = False
    return v


def run_kernel(
    preps: Sequence[Prepared],
    dt: float,
    u1: np.ndarray | None = None,
    u2: np.ndarray | None = None,
    *,
    threads: int | None = None,
) -> np.ndarray:
    """States (4, runs, samples); ``u1``/``u2`` may pass the already stacked commands.

    Runs in parallel over :func:`nhms_env._threads.resolve_threads` threads (``threads``
    overrides the default).
    """
    R = len(preps)
    n = preps[0].t.size
    seg_t, seg_v, nseg = _schedules(preps)
    if u1 is None or u2 is None:
        u1 = np.stack([p.u1 for p in preps])
        u2 = np.stack([p.u2 for p in preps])
    u1, u2 = _kernel_rows(u1), _kernel_rows(u2)
    P = np.stack([p.params.as_array() for p in preps])
    x0 = np.stack([p.x0 for p in preps])
    out = _ig.empty_states(R, n)
    status = np.zeros(R, dtype=np.int64)
    fail_t = np.zeros(R)
    _threads.launch(
        _ig.simulate_kernel, _ig.simulate_kernel_serial, R,
        x0, u1, u2, P, seg_t, seg_v, nseg, dt, dt, RTOL, ATOL, out, status, fail_t,
        threads=threads,
    )  # fmt: skip
    bad = np.flatnonzero(status)
    if bad.size:
        r = int(bad[0])
        k = min(int(fail_t[r] / dt) + 1, n - 1)
        raise_failure(int(status[r]), float(fail_t[r]), out[:, r, k], r if R > 1 else None)
    return out


def measure_runs(
    preps: Sequence[Prepared],
    states: np.ndarray,
    stds: Sequence[tuple[float, float] | None],
    rngs: Sequence[np.random.Generator],
    *,
    threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Measured position and pressure (runs, samples) of ``states`` (4, runs, samples).

    numpy's generators release the GIL while filling, so threads share the noise work. Runs
    drawing from one Generator form one task, in run order, so its draws stay deterministic;
    the thread count follows nhms's kernels (a Monte Carlo worker pinned to one core stays on
    one).
    """
    R, n = states.shape[1], states.shape[2]
    y1 = _ig.empty_rows(R, n)
    y2 = _ig.empty_rows(R, n)

    def one(runs: list[int]) -> None:
        for i in runs:
            p = preps[i]
            measure(p.t, p.faults, states[0, i], states[2, i], stds[i], rngs[i], y1[i], y2[i])

    tasks: dict[int, list[int]] = {}
    for i, g in enumerate(rngs):
        tasks.setdefault(id(g), []).append(i)
    workers = min(len(tasks), _threads.resolve_threads(threads))
    if workers <= 1:
        one(list(range(R)))
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(one, tasks.values()))
    return y1, y2
