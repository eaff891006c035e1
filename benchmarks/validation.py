"""Benchmark of the validation package: speed and memory at 1e6 samples, and the verdicts' size.

Run from the repository root:

    python benchmarks/validation.py            # speed and memory (about a minute)
    python benchmarks/validation.py --size     # + Monte Carlo false-rejection rates (minutes)

Speed compares ``validation.validate_residual`` with what a user would write with the same
libraries: the Ljung-Box table from ``acorr_ljungbox`` and the ACF from ``acf(..., fft=False)``
(one dot product per lag), Welch with scipy's defaults and the normality tests called one by
one. Results are recorded in benchmarks/results/validation.md.
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import platform
import statistics
import sys
import time
import tracemalloc
import warnings
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import scipy
import scipy.signal
import scipy.stats
import statsmodels
from statsmodels.stats.diagnostic import acorr_ljungbox, lilliefors, normal_ad
from statsmodels.tsa.stattools import acf

# This script is called validation.py: its own directory, first on sys.path, would shadow
# the validation package, hence the path fix and the import by name.
_HERE = Path(__file__).parent.resolve()
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
validation: Any = importlib.import_module("validation")
ResidualReport = validation.ResidualReport
validate_residual = validation.validate_residual
_whiteness_1d = importlib.import_module("validation._whiteness")._whiteness_1d
_normality_1d = importlib.import_module("validation._normality")._normality_1d

FS = 1000.0


def best_of(func: Callable[[], object], repeats: int = 3) -> float:
    """Median wall time in seconds over ``repeats`` runs."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def peak_mib(func: Callable[[], object]) -> float:
    """Peak traced allocation (numpy buffers included) in MiB while ``func`` runs."""
    tracemalloc.start()
    tracemalloc.reset_peak()
    func()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def report_of(x: np.ndarray) -> Any:
    report = validate_residual(x, FS)
    assert isinstance(report, ResidualReport)
    return report


def naive_pipeline(x: np.ndarray, lags: int, acf_lags: int) -> None:
    """What a user writes with the same libraries, without thinking about cost."""
    acorr_ljungbox(x, lags=lags)
    acf(x, nlags=acf_lags, fft=False)
    scipy.signal.welch(x, fs=FS)
    scipy.stats.normaltest(x)
    scipy.stats.jarque_bera(x)
    lilliefors(x, dist="norm", pvalmethod="approx")
    normal_ad(x)


def speed(n: int, alt_sizes: list[int]) -> None:
    rng = np.random.default_rng(0)
    print("## Speed\n")
    print(
        "ours = `validate_residual(x, fs)` (Ljung-Box lags 1..ln N from the FFT ACF, ACF to "
        "lag 100, Welch, cumulative periodogram, 4-5 normality tests, CIs).  \n"
        "alternative = `acorr_ljungbox(x, lags=40)` + `acf(x, nlags=100, fft=False)` + "
        "`welch` + the same normality tests. statsmodels' `acf(fft=False)` (also used inside "
        "`acorr_ljungbox`) computes the full autocovariance with `np.correlate`, O(N^2), "
        "whatever the number of lags requested.\n"
    )
    print("| N | ours [s] | alternative [s] | ratio alt/ours |")
    print("|---|---|---|---|")
    t_alt = float("nan")
    for m in alt_sizes:
        x = 1.0 + 0.0963 * rng.standard_normal(m)
        t_ours = best_of(partial(validate_residual, x, FS))
        t_alt = best_of(partial(naive_pipeline, x, 40, 100), repeats=1)
        print(f"| {m:.0e} | {t_ours:.3f} | {t_alt:.2f} | {t_alt / t_ours:.0f} |")
    x = 1.0 + 0.0963 * rng.standard_normal(n)
    t_ours = best_of(lambda: validate_residual(x, FS))
    t_extra = t_alt * (n / alt_sizes[-1]) ** 2
    print(
        f"| {n:.0e} | {t_ours:.3f} | ~{t_extra:.0f} (extrapolated as N^2 from "
        f"{alt_sizes[-1]:.0e}) | ~{t_extra / t_ours:.0f} |"
    )
    t_lags = best_of(lambda: validation.whiteness(x, FS, lags=1000))
    print(f"\nwhiteness with 1000 Ljung-Box lags at N = {n:.0e}: {t_lags:.3f} s.")
    t_plot = best_of(lambda: report_of(x).plot().savefig(io.BytesIO(), format="png"))
    print(f"validate_residual + figure rendered to PNG at N = {n:.0e}: {t_plot:.3f} s.\n")
    data_mib = x.nbytes / 2**20
    print(f"## Memory at N = {n:.0e} (input array {data_mib:.1f} MiB)\n")
    print("| task | peak traced memory [MiB] | peak / input |")
    print("|---|---|---|")
    for label, func in [
        ("validate_residual", lambda: validate_residual(x, FS)),
        ("validate_residual + plot", lambda: report_of(x).plot()),
    ]:
        peak = peak_mib(func)
        print(f"| {label} | {peak:.0f} | {peak / data_mib:.1f} |")
    print()


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


def fmt(k: int, n: int) -> str:
    lo, hi = clopper_pearson(k, n)
    return f"{k / n:.4f} [{lo:.4f}, {hi:.4f}]"


def size(alpha: float = 0.05) -> None:
    print(f"## False-rejection rates on Gaussian white noise, alpha = {alpha:g}\n")
    print("Rate [95 % Clopper-Pearson interval] over R seeded records (seed = N).\n")
    print(
        "| N | R | Ljung-Box (lag ln N) | cumulative periodogram | **is_white (Simes)** | "
        "Bonferroni (whiteness) | **is_normal (Simes)** | Bonferroni (normality) | "
        "single normality tests (min .. max) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n, reps in [(20, 4000), (100, 4000), (1000, 4000), (10_000, 2000)]:
        rng = np.random.default_rng(n)
        lb = cp = w_simes = w_bonf = n_simes = n_bonf = 0
        single = np.zeros(5)
        k_tests = 0
        for _ in range(reps):
            x = rng.standard_normal(n)
            w = _whiteness_1d(x, 1.0, None, alpha, "x")
            z = _normality_1d(x, alpha, "x")
            p_lb, p_cp = w.ljung_box_pvalue, w.cumulative_periodogram.pvalue
            lb += p_lb <= alpha
            cp += p_cp <= alpha
            w_simes += not w.is_white
            w_bonf += 2 * min(p_lb, p_cp) <= alpha
            pz = z.table["pvalue"].to_numpy()
            k_tests = pz.size
            single[:k_tests] += pz <= alpha
            n_simes += not z.is_normal
            n_bonf += k_tests * pz.min() <= alpha
        singles = single[:k_tests] / reps
        print(
            f"| {n} | {reps} | {fmt(lb, reps)} | {fmt(cp, reps)} | **{fmt(w_simes, reps)}** | "
            f"{fmt(w_bonf, reps)} | **{fmt(n_simes, reps)}** | {fmt(n_bonf, reps)} | "
            f"{singles.min():.4f} .. {singles.max():.4f} ({k_tests} tests) |"
        )
    print()


def power() -> None:
    print("## Power\n")
    print("| alternative | N | R | rejected by is_white | rejected by is_normal |")
    print("|---|---|---|---|---|")
    cases: list[tuple[str, int, Callable[[np.random.Generator, int], np.ndarray]]] = [
        (
            "AR(1), phi = 0.2",
            5000,
            lambda g, n: scipy.signal.lfilter([1.0], [1.0, -0.2], g.standard_normal(n)),
        ),
        (
            "AR(1), phi = 0.05",
            5000,
            lambda g, n: scipy.signal.lfilter([1.0], [1.0, -0.05], g.standard_normal(n)),
        ),
        ("uniform", 1000, lambda g, n: g.uniform(size=n)),
        ("Student-t(3)", 1000, lambda g, n: g.standard_t(3, n)),
        ("Student-t(10)", 1000, lambda g, n: g.standard_t(10, n)),
    ]
    for label, n, gen in cases:
        rng = np.random.default_rng(n)
        reps = 500
        w = z = 0
        for _ in range(reps):
            report = validate_residual(gen(rng, n))
            assert isinstance(report, ResidualReport)
            w += not report.is_white
            z += not report.is_normal
        print(f"| {label} | {n} | {reps} | {fmt(w, reps)} | {fmt(z, reps)} |")
    print()


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000, help="samples for the speed test")
    parser.add_argument(
        "--alt-sizes",
        type=int,
        nargs="+",
        default=[10_000, 30_000, 100_000],
        help="record lengths at which the O(N^2) alternative is actually run",
    )
    parser.add_argument("--size", action="store_true", help="also run the Monte Carlo size study")
    args = parser.parse_args()
    warnings.simplefilter("error")
    print(
        f"Machine: {platform.machine()}, {_cpu()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"statsmodels {statsmodels.__version__}; date {time.strftime('%Y-%m-%d')}\n"
    )
    speed(args.n, args.alt_sizes)
    if args.size:
        size()
        power()


if __name__ == "__main__":
    main()
