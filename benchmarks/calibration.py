"""Benchmarks of false-alarm calibration: ours against the alternative, ratio printed.

Run:  python -m benchmarks.calibration              (pfa table, CUSUM, EWMA, windowed GLRT
                                                     at one hour of 1 kHz samples)
      python -m benchmarks.calibration --only pfa   (or cusum, ewma, glrt)

* ``pfa``: realised false-alarm probability of ``threshold_for_pfa`` (asymptotic, default
  candidate range) against the DeLong/Andrews continuous-time tail (the alternative), on the
  same simulated records.
* ``cusum``, ``ewma``: ``threshold_for_arl`` against brute force (bisection on the threshold,
  each step a direct simulation of runs to their first alarm, common random numbers): wall
  time of each, and the ARL0 their thresholds actually give (the Markov chain for CUSUM, an
  independent direct measurement for EWMA).
* ``glrt``: ``threshold_for_arl`` for a windowed GLRT with 1200 candidates at ARL0 = 3.6e6
  samples (one hour at 1 kHz), and the cost brute force would need, from the measured
  throughput of the same detector (running it would take hours).

The machine is shared: the 1-minute load is printed with every section.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from scipy import optimize, special, stats

from benchmarks._common import best_of, load, machine_header
from detectors import (
    CUSUM,
    EWMA,
    WindowedGLRT,
    clopper_pearson,
    glrt_scan,
    measure_arl0,
    threshold_for_pfa,
)
from detectors import _arl_sim as sim
from detectors.arl import cusum_arl
from detectors.calibration import calibrate_arl


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    """Wall time of one call (these calibrations are too slow to repeat) and its result."""
    wall, _, out = best_of(fn, 1)
    return wall, out


def delong_threshold(pfa: float, n: int, lo: int, hi: int) -> float:
    """The alternative approximation: DeLong's tail for the sup of a 2-D Bessel process."""
    t1, t2 = lo / n, hi / n
    span = math.log(t2 * (1 - t1) / (t1 * (1 - t2)))

    def f(c: float) -> float:
        lead = math.exp(math.log(c) - 0.5 * c - math.log(2.0) - special.gammaln(1.0))
        return math.log(lead * ((1 - 2 / c) * span + 4 / c)) - math.log(pfa)

    a = max(float(stats.chi2.isf(pfa, 2)), 4.0)
    b = a
    while f(b) > 0:
        b *= 1.5
    return a if f(a) < 0 else float(optimize.brentq(f, a, b))


def scan_maxima(n: int, runs: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([glrt_scan(rng.standard_normal(n)).max for _ in range(runs)])


def bench_pfa() -> None:
    print(f"\n== threshold_for_pfa, default range [2, N-2], asymptotic ({load()})")
    print(f"{'N':>6} {'records':>8} {'pfa':>6} | {'ours':>8} {'[99% CI]':>17} | {'DeLong':>8}")
    for n, runs in ((100, 40000), (500, 20000), (2000, 10000), (10000, 3000)):
        t, maxima = timed(partial(scan_maxima, n, runs, n))
        for pfa in (0.05, 0.01):
            ours = float(np.mean(maxima > threshold_for_pfa(pfa, n_samples=n)))
            old = float(np.mean(maxima > delong_threshold(pfa, n, 2, n - 2)))
            k = round(ours * runs)
            lo, hi = clopper_pearson(k, runs, 0.99)
            print(f"{n:6d} {runs:8d} {pfa:6.2f} | {ours:8.4f} [{lo:.4f}, {hi:.4f}] | {old:8.4f}")
        print(f"{'':6} simulation {t:.1f} s")


def brute_force(det: Any, name: str, arl0: float, runs: int, seed: int, lo: float, hi: float):
    """Bisection on the threshold, each step `runs` direct runs to the first alarm."""
    root = np.random.SeedSequence(seed)
    length = int(math.ceil(6 * arl0 / sim.BASE) * sim.BASE)
    samples = 0

    def arl_at(h: float) -> float:
        nonlocal samples
        rl = np.array(
            sim.simulate(sim.with_threshold(det, name, h), root, runs, length, sim.WhiteNoise(),
                         free=False)
        )  # fmt: skip
        samples += int(np.where(rl > 0, rl, length).sum())
        return float(np.where(rl > 0, rl, length).mean())

    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if arl_at(mid) >= arl0:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-3 * hi:
            break
    return 0.5 * (lo + hi), samples


def bench_cusum() -> None:
    print(f"\n== threshold_for_arl, two-sided CUSUM k = 0.5 ({load()})")
    for arl0 in (465.0, 1e4):
        t_ours, cal = timed(partial(calibrate_arl, CUSUM(), arl0))
        t_bf, (h_bf, samples) = timed(partial(brute_force, CUSUM(), "h", arl0, 1000, 1, 1.0, 20.0))
        ours = f"ours h = {cal.threshold:.4f} (ARL0 {cusum_arl(0.5, cal.threshold):.1f})"
        brute = f"brute force (1000 runs/step) h = {h_bf:.4f} (ARL0 {cusum_arl(0.5, h_bf):.1f})"
        print(
            f"ARL0 {arl0:g}: {ours} in {t_ours:.3f} s | {brute} in {t_bf:.1f} s, "
            f"{samples:.3g} samples | ratio {t_bf / t_ours:.0f}x"
        )


def bench_ewma() -> None:
    print(f"\n== threshold_for_arl, EWMA(lam=0.1) ({load()})")
    for arl0 in (1e3, 1e5):
        t_ours, cal = timed(partial(calibrate_arl, EWMA(), arl0, seed=1))
        t_bf, (h_bf, samples) = timed(partial(brute_force, EWMA(), "L", arl0, 300, 2, 1.0, 6.0))
        check = {}
        for label, h in (("ours", cal.threshold), ("brute", h_bf)):
            check[label] = measure_arl0(
                EWMA(L=h), seed=9, method="direct", n_runs=2000,
                run_length=int(4 * arl0), max_samples=2000 * 4.1 * arl0,
            )  # fmt: skip
        print(
            f"ARL0 {arl0:g}: ours L = {cal.threshold:.4f} ({cal.method}, {cal.samples:.3g} samples,"
            f" stated ARL0 [{cal.arl0_low:.4g}, {cal.arl0_high:.4g}]) in {t_ours:.1f} s -> "
            f"measured {check['ours'].arl:.4g} [{check['ours'].ci_low:.4g}, "
            f"{check['ours'].ci_high:.4g}] | brute force L = {h_bf:.4f} in {t_bf:.1f} s "
            f"({samples:.3g} samples) -> measured {check['brute'].arl:.4g} | ratio "
            f"{t_bf / t_ours:.1f}x"
        )


def bench_glrt() -> None:
    print(f"\n== threshold_for_arl, WindowedGLRT(window=1200), ARL0 = 3.6e6 samples ({load()})")
    det = WindowedGLRT(window=1200)
    x = np.random.default_rng(0).standard_normal(200_000)
    free = sim.never_alarming(det, "threshold")
    free.reset()
    free.run(x[:5000])
    t_run, _ = timed(lambda: free.reset().run(x))
    rate = x.size / t_run
    t_ours, cal = timed(lambda: calibrate_arl(det, 3.6e6, seed=1))
    print(cal.summary())
    # brute force: bisection of ~15 steps, each 200 runs of ~3.6e6 samples to their alarms
    bf_samples = 15 * 200 * 3.6e6
    print(
        f"ours {t_ours:.1f} s ({cal.samples:.3g} samples, {cal.samples / t_ours:.3g} samples/s) |"
        f" brute force ~{bf_samples:.3g} samples at {rate:.3g} samples/s = "
        f"~{bf_samples / rate / 3600:.0f} h (estimated, not run) | ratio "
        f"~{bf_samples / rate / t_ours:.0f}x ({load()})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("pfa", "cusum", "ewma", "glrt"), action="append")
    args = parser.parse_args()
    chosen = args.only or ["pfa", "cusum", "ewma", "glrt"]
    print(machine_header())
    for name in chosen:
        {"pfa": bench_pfa, "cusum": bench_cusum, "ewma": bench_ewma, "glrt": bench_glrt}[name]()


if __name__ == "__main__":
    main()
