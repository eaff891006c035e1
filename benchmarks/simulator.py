"""Benchmark of the NHMS simulator; not part of the test suite.

Run: ``python -m benchmarks.simulator [--ref-horizon 5] [--runs 1024] [--out PATH]``.

1. A 20 s, 1 kHz PRBS scenario (valve changes every sample around 2e-4 m): ``simulate``
   against the way a user would otherwise write it, ``scipy.integrate.solve_ivp`` called once
   per sample (Radau, the scipy stiff solver that stays stable at the dp = 0 singularity;
   rtol and atol equal to ours). Both against ``simulate_reference`` (Radau, rtol = 1e-9,
   piecewise per sample) over the first ``--ref-horizon`` seconds.
2. Batched throughput: ``--runs`` runs of 20 s of the paper scenario (constant valve,
   LeakageFault 14-15 s, base leakage 0.19) with ``simulate_batch``; the time split into
   Python-side preparation, the compiled kernel, and noise/measurement/result assembly.
3. Accuracy on the 20 s leak-step and wide-open-valve scenarios against the Radau reference.
4. Busy machine: ``simulate_batch``'s default threads against one thread, quiet and beside a
   competing OpenMP process the benchmark starts and stops itself; the alternative is numba's
   GNU OpenMP layer on 2 threads.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

import nhms_env._runner as _runner
import nhms_env.simulator as sim
from benchmarks import _load
from benchmarks._common import machine, uptime
from nhms_env import (
    LeakageFault,
    NHMSParameters,
    simulate,
    simulate_batch,
    simulate_reference,
    steady_state,
)
from nhms_env.model import rhs_kernel

BASE = NHMSParameters.with_base_leakage()
DT = 1e-3
DUR = 20.0
N = round(DUR / DT)


def prbs_valve(n: int, seed: int = 1) -> np.ndarray:
    return 2e-4 + 2e-5 * np.sign(np.random.default_rng(seed).standard_normal(n))


def scipy_per_sample(
    valve: np.ndarray,
    supply: float,
    prm: NHMSParameters,
    method: str,
    rtol: float,
    atol: np.ndarray,
) -> np.ndarray:
    """The naive alternative: one solve_ivp call per sample interval, inputs held."""
    P = prm.as_array()
    buf = np.empty(4)
    x = np.array(steady_state(float(valve[0]), supply, prm))
    out = np.empty((4, valve.size))
    out[:, 0] = x
    for k in range(valve.size - 1):
        xv = float(valve[k])

        def f(t: float, s: np.ndarray, xv: float = xv) -> np.ndarray:
            rhs_kernel(s, xv, supply, P, prm.cL, prm.Fc, prm.Fs, prm.sigma2, buf)
            return buf.copy()

        sol = solve_ivp(f, (k * DT, (k + 1) * DT), x, method=method, rtol=rtol, atol=atol)
        x = sol.y[:, -1]
        out[:, k + 1] = x
    return out


_CHILD = """
import json, time
from nhms_env import LeakageFault, NHMSParameters, simulate_batch, _threads
kw = dict(valve=2e-4, params=NHMSParameters.with_base_leakage(),
          faults=[LeakageFault(14.0, 0.1, end=15.0)], num_threads={threads!r})
simulate_batch(0.05, n_runs=2, **kw)
best = float("inf")
for _ in range(2):
    t0 = time.perf_counter()
    simulate_batch(20.0, seeds=list(range({runs})), **kw)
    best = min(best, time.perf_counter() - t0)
print(json.dumps({{"rate": {runs} * 20000 / best, "layer": _threads.threading_layer(),
                  "threads": _threads.resolve_threads({threads!r})}}))
"""


def busy_machine(emit: Any, runs: int) -> None:
    """``simulate_batch``'s default threads against one thread, quiet and beside a competing
    OpenMP process (benchmarks/_load.py), each case in a fresh interpreter."""
    busy = _load.busy_machine(lambda threads: _CHILD.format(runs=runs, threads=threads))
    emit(f"## 4. Busy machine: `simulate_batch` {runs} runs x 20 s, default vs one thread")
    emit()
    quiet, loaded = busy.loads["quiet"], busy.loads["loaded"]
    emit(f"Quiet: {quiet}; loaded (a competing OpenMP process): {loaded}")
    emit()
    for line in _load.busy_table(busy, "run-samples/s", ".3g"):
        emit(line)
    emit()


def errs(states: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    m = ref.shape[1]
    return float(np.abs(states[2, :m] - ref[2]).max()), float(np.abs(states[0, :m] - ref[0]).max())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ref-horizon", type=float, default=5.0, help="PRBS reference horizon, s")
    ap.add_argument("--runs", type=int, default=1024)
    ap.add_argument("--busy-runs", type=int, default=256, help="runs per busy-machine case")
    ap.add_argument(
        "--out", default=os.path.join(os.path.dirname(__file__), "results", "simulator.md")
    )
    ap.add_argument("--busy-only", action="store_true", help="only section 4 (no file written)")
    args = ap.parse_args()
    lines: list[str] = []

    def emit(s: str = "") -> None:
        print(s, flush=True)
        lines.append(s)

    if args.busy_only:
        busy_machine(emit, args.busy_runs)
        return

    info = machine()
    emit("# Simulator benchmark (benchmarks/simulator.py)")
    emit()
    for k, v in info.items():
        emit(f"- {k}: {v}")
    emit()

    # warm-up: numba compilation / cache load
    simulate(0.01, valve=2e-4, params=BASE)
    simulate_batch(0.01, valve=2e-4, params=BASE, n_runs=2)

    # ---------------------------------------------------------------- 1. PRBS, single run
    valve = prbs_valve(N)
    t0 = time.perf_counter()
    for _ in range(3):
        ours = simulate(DUR, valve=valve, params=BASE, noise=None)
    t_ours = (time.perf_counter() - t0) / 3
    # The alternatives: solve_ivp once per sample. LSODA at rtol=1e-6 (atol 10x ours) is the
    # loosest setting of a sweep (rtol 1e-4, 1e-5, 1e-6 for Radau, BDF, LSODA on 0.5 s of this
    # input) that meets the accuracy targets, and the fastest of those; Radau at our own
    # tolerances is what a user would write first.
    naive_cfg = (
        ("LSODA", 1e-6, sim.ATOL),
        ("Radau", sim.RTOL, sim.ATOL),
    )
    naive = {}
    for method, rtol, atol in naive_cfg:
        t0 = time.perf_counter()
        states = scipy_per_sample(valve, 80.0, BASE, method, rtol, atol)
        naive[method] = (time.perf_counter() - t0, states, rtol)
    # Our simulator with a 10x tighter tolerance, to show the speed/accuracy trade-off.
    saved = (_runner.RTOL, _runner.ATOL)
    _runner.RTOL, _runner.ATOL = saved[0] / 10.0, saved[1] / 10.0
    t0 = time.perf_counter()
    for _ in range(3):
        tight = simulate(DUR, valve=valve, params=BASE, noise=None)
    t_tight = (time.perf_counter() - t0) / 3
    _runner.RTOL, _runner.ATOL = saved
    m = round(args.ref_horizon / DT)
    t0 = time.perf_counter()
    ref = simulate_reference(m * DT, valve=valve[:m], params=BASE, method="Radau", rtol=1e-9)
    t_ref = time.perf_counter() - t0
    ours_x = np.vstack([ours.y, ours.v, ours.pL, ours.z])
    tight_x = np.vstack([tight.y, tight.v, tight.pL, tight.z])
    e_ours, e_tight = errs(ours_x, ref), errs(tight_x, ref)
    emit("## 1. 20 s PRBS valve (changes every sample), 1 kHz, one run")
    emit()
    emit("| | wall time [s] | ratio to `simulate` | max abs pL err [bar] | max abs y err [m] |")
    emit("|---|---|---|---|---|")
    emit(
        f"| `simulate` (RTOL={saved[0]:g}) | {t_ours:.4f} | 1 | {e_ours[0]:.2e} | {e_ours[1]:.2e} |"
    )
    emit(
        f"| `simulate` with RTOL={saved[0] / 10:g}, ATOL / 10 | {t_tight:.4f} "
        f"| {t_tight / t_ours:.2f} "
        f"| {e_tight[0]:.2e} | {e_tight[1]:.2e} |"
    )
    for method, (tn, states, rtol) in naive.items():
        e = errs(states, ref)
        emit(
            f"| `solve_ivp` {method} once per sample (rtol={rtol:g}) | {tn:.2f} "
            f"| {tn / t_ours:.0f} | {e[0]:.2e} | {e[1]:.2e} |"
        )
    emit()
    t_fair = naive["LSODA"][0]
    emit(
        f"Speed-up against the fastest per-sample `solve_ivp` that meets the accuracy targets "
        f"(LSODA): **{t_fair / t_ours:.0f}x** (target >= 100x: "
        f"{'met' if t_fair / t_ours >= 100 else 'NOT met'}); against Radau: "
        f"{naive['Radau'][0] / t_ours:.0f}x."
    )
    emit(
        f"Errors against `simulate_reference` (Radau, rtol=1e-9, piecewise per sample) over the "
        f"first {m * DT:g} s of the scenario; that reference took {t_ref:.1f} s."
    )
    emit()

    # ---------------------------------------------------------------- 2. batched throughput
    R = args.runs
    kw: dict[str, Any] = dict(valve=2e-4, params=BASE, faults=[LeakageFault(14.0, 0.1, end=15.0)])
    seeds = list(range(R))
    t0 = time.perf_counter()
    batch = simulate_batch(DUR, seeds=seeds, **kw)
    t_batch = time.perf_counter() - t0
    assert batch.pL.shape == (R, N)
    del batch
    # The same work, split: preparation (one: the runs share every argument), the compiled
    # kernel, and the measurements (noise drawn in threads, written into the result rows).
    t0 = time.perf_counter()
    prep = sim._prepare(DUR, DT, kw["valve"], 80.0, kw["faults"], BASE, None)
    t_prep = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = sim._run_kernel(
        [prep] * R,
        DT,
        sim._stack_rows([prep.u1] * R, shared=True),
        sim._stack_rows([prep.u2] * R, shared=True),
    )
    t_kernel = time.perf_counter() - t0
    rngs = [np.random.default_rng(i) for i in range(R)]
    stds = [(1e-5, 0.0963)] * R
    t0 = time.perf_counter()
    y1, y2 = _runner.measure_runs([prep] * R, out, stds, rngs)
    t_noise = time.perf_counter() - t0
    del out, y1, y2
    rs = R * N
    emit(f"## 2. Batched throughput: {R} runs x {DUR:g} s (paper scenario), `simulate_batch`")
    emit()
    emit("| part | wall time [s] | run-samples/s |")
    emit("|---|---|---|")
    emit(f"| `simulate_batch` total | {t_batch:.2f} | {rs / t_batch:.3g} |")
    emit(f"| preparation (`_prepare`, shared by the runs) | {t_prep:.4f} | |")
    emit(
        f"| compiled kernel alone (`_run_kernel`, parallel) | {t_kernel:.2f} "
        f"| {rs / t_kernel:.3g} |"
    )
    emit(f"| noise + sensor faults (`measure_runs`, threads) | {t_noise:.2f} | |")
    emit()
    emit(
        f"Target >= 5e6 run-samples/s: {'met' if rs / t_batch >= 5e6 else 'NOT met'} "
        f"({rs / t_batch:.3g})."
    )
    emit()
    # The same batch with every run's true plant drawn (its own preparation per run).
    unc = "cL=0.1,flow_gain=0.05,beta=0.1,pressure_std=0.2"
    t0 = time.perf_counter()
    batch = simulate_batch(DUR, seeds=seeds, plant_uncertainty=unc, **kw)
    t_unc = time.perf_counter() - t0
    del batch
    emit(f"With `plant_uncertainty={unc!r}` (a plant drawn per run, {R} preparations):")
    emit(
        f"{t_unc:.2f} s, {rs / t_unc:.3g} run-samples/s, {t_unc / t_batch:.2f}x the time "
        "without uncertainty."
    )
    emit()

    # ---------------------------------------------------------------- 3. accuracy, 20 s
    emit("## 3. Accuracy on 20 s scenarios against Radau rtol=1e-9 (noise-free, base leakage)")
    emit()
    emit("| scenario | max abs pL err [bar] | max abs y err [m] | simulate [s] | reference [s] |")
    emit("|---|---|---|---|---|")
    scenarios: tuple[tuple[str, dict[str, Any]], ...] = (
        (
            "leak step 14-15 s, x_v = 2e-4 m",
            dict(valve=2e-4, faults=[LeakageFault(14.0, 0.1, end=15.0)]),
        ),
        (
            "wide open x_v = 1e-3 m, leak step 14-15 s",
            dict(valve=1e-3, faults=[LeakageFault(14.0, 0.1, end=15.0)]),
        ),
    )
    for name, sc in scenarios:
        t0 = time.perf_counter()
        tr = simulate(DUR, params=BASE, noise=None, **sc)
        ts = time.perf_counter() - t0
        t0 = time.perf_counter()
        rf = simulate_reference(DUR, params=BASE, method="Radau", rtol=1e-9, **sc)
        tref = time.perf_counter() - t0
        e = errs(np.vstack([tr.y, tr.v, tr.pL, tr.z]), rf)
        emit(f"| {name} | {e[0]:.2e} | {e[1]:.2e} | {ts:.3f} | {tref:.1f} |")
    emit()
    emit(f"Targets: pL <= 1e-3 bar, y <= 1e-6 m. Load after the run: {uptime()}")
    emit()
    busy_machine(emit, args.busy_runs)
    with open(args.out, "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
