"""Benchmark of the validation package: speed and memory at 1e6 samples, and the verdicts' size.

Run from the repository root:

    python -m benchmarks.bench_validation          # speed, memory, reading (about a minute)
    python -m benchmarks.bench_validation --size   # + Monte Carlo sizes, calibration, power

Speed compares ``validation.validate_residual`` with what a user would write with the same
libraries: the Ljung-Box table from ``acorr_ljungbox`` and the ACF from ``acf(..., fft=False)``
(one dot product per lag), Welch with scipy's defaults and the normality tests called one by
one. Results are recorded in benchmarks/results/validation.md.
"""

from __future__ import annotations

import argparse
import io
import tracemalloc
import warnings
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy
import scipy.signal
import scipy.stats
import statsmodels
from statsmodels.stats.diagnostic import acorr_ljungbox, lilliefors, normal_ad
from statsmodels.tsa.stattools import acf

import validation
from benchmarks import _common
from benchmarks._common import machine_header, rate
from validation import ResidualReport, validate_residual

FS = 1000.0


def best_of(func: Callable[[], object], repeats: int = 3) -> float:
    """Best wall time in seconds over ``repeats`` runs."""
    return _common.best_of(func, repeats).wall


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
        "lag 100, Welch, cumulative periodogram, Anderson-Darling and Shapiro-Wilk, CIs).  \n"
        "alternative = `acorr_ljungbox(x, lags=40)` + `acf(x, nlags=100, fft=False)` + "
        "`welch` + the usual normality tests (D'Agostino-Pearson, Jarque-Bera, Lilliefors, "
        "Anderson-Darling). statsmodels' `acf(fft=False)` (also used inside "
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


def fmt(k: int, n: int) -> str:
    return rate(k, n)


def _previous_normality_pvalue(x: np.ndarray, report: Any) -> float:
    """The alternative normality verdict: Simes over D'Agostino-Pearson, JB, Lilliefors, AD, SW."""
    extra = [
        float(scipy.stats.normaltest(x).pvalue),
        float(scipy.stats.jarque_bera(x).pvalue),
        float(lilliefors(x, dist="norm", pvalmethod="approx")[1]),
    ]
    return float(validation.simes_pvalue([*report.normality.table["pvalue"], *extra]))


def _null_pvalues(n: int, reps: int) -> dict[str, np.ndarray]:
    """p-values of every test and verdict on ``reps`` seeded Gaussian white-noise records."""
    rng = np.random.default_rng(n)
    out: dict[str, list[float]] = {}
    for _ in range(reps):
        x = rng.standard_normal(n)
        r = report_of(x)
        w = r.whiteness
        row = {
            "lb": w.ljung_box_pvalue,
            "cp": w.cumulative_periodogram.pvalue,
            "white": w.pvalue,
            "normal": r.normality.pvalue,
            "joint": r.pvalue,
            "normal_before": _previous_normality_pvalue(x, r),
            "lilliefors": float(lilliefors(x, dist="norm", pvalmethod="approx")[1]),
            "dagostino": float(scipy.stats.normaltest(x).pvalue),
            "jarque_bera": float(scipy.stats.jarque_bera(x).pvalue),
        }
        for test, p in r.normality.table["pvalue"].items():
            row[str(test)] = float(p)
        for key, value in row.items():
            out.setdefault(key, []).append(value)
    return {k: np.asarray(v) for k, v in out.items()}


def _size_table(null: dict[int, dict[str, np.ndarray]], alpha: float) -> None:
    print(f"### alpha = {alpha:g}\n")
    print(
        "| N | R | Ljung-Box | cum. periodogram | **is_white** | **is_normal** | is_normal "
        "before | **is_white_gaussian** | joint before (and) | Spearman LB-CP | Spearman "
        "white-normal |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n, p in null.items():
        reps = p["lb"].size
        rej = {k: int(np.sum(v <= alpha)) for k, v in p.items()}
        before = int(np.sum((p["white"] <= alpha) | (p["normal_before"] <= alpha)))
        rho_lc = scipy.stats.spearmanr(p["lb"], p["cp"]).statistic
        rho_wn = scipy.stats.spearmanr(p["white"], p["normal"]).statistic
        print(
            f"| {n} | {reps} | {fmt(rej['lb'], reps)} | {fmt(rej['cp'], reps)} | "
            f"**{fmt(rej['white'], reps)}** | **{fmt(rej['normal'], reps)}** | "
            f"{fmt(rej['normal_before'], reps)} | **{fmt(rej['joint'], reps)}** | "
            f"{fmt(before, reps)} | {rho_lc:.2f} | {rho_wn:+.3f} |"
        )
    print()


def size() -> None:
    print("## False-rejection rates on Gaussian white noise\n")
    print(
        "Rate [95 % Clopper-Pearson interval] over R seeded records (seed = N). *before* = "
        "the rules this replaces: normality Simes also over Jarque-Bera, D'Agostino-Pearson "
        "and Lilliefors, and the joint verdict `is_white and is_normal`.\n"
    )
    sizes = [(20, 4000), (100, 4000), (1000, 4000), (10_000, 2000), (100_000, 500)]
    null = {n: _null_pvalues(n, reps) for n, reps in sizes}
    for alpha in (0.05, 0.01):
        _size_table(null, alpha)
    print("### Calibration of single p-values: P(p <= level) on the same records\n")
    print("| N | test | 0.01 | 0.025 | 0.05 | 0.10 | 0.20 |")
    print("|---|---|---|---|---|---|---|")
    for n, p in null.items():
        tests = ["lb", "cp", "Anderson-Darling", "Shapiro-Wilk"]
        for test in [*tests, "jarque_bera", "dagostino", "lilliefors"]:
            if test not in p:
                continue
            v = p[test]
            cells = " | ".join(f"{np.mean(v <= lvl):.4f}" for lvl in (0.01, 0.025, 0.05, 0.1, 0.2))
            print(f"| {n} | {test} | {cells} |")
    print()


def _cases() -> list[tuple[str, int, Callable[[np.random.Generator, int], np.ndarray]]]:
    def ar1(phi: float) -> Callable[[np.random.Generator, int], np.ndarray]:
        return lambda g, n: scipy.signal.lfilter([1.0], [1.0, -phi], g.standard_normal(n))

    return [
        ("AR(1), phi = 0.2", 5000, ar1(0.2)),
        ("AR(1), phi = 0.05", 5000, ar1(0.05)),
        ("AR(1), phi = 0.2", 100, ar1(0.2)),
        ("uniform", 1000, lambda g, n: g.uniform(size=n)),
        ("Student-t(3)", 1000, lambda g, n: g.standard_t(3, n)),
        ("Student-t(10)", 1000, lambda g, n: g.standard_t(10, n)),
        ("uniform", 100, lambda g, n: g.uniform(size=n)),
        ("Student-t(3)", 100, lambda g, n: g.standard_t(3, n)),
    ]


def power(alpha: float = 0.05) -> None:
    print("## Power (rejection rates under alternatives, 500 records each)\n")
    print(
        "| alternative | N | is_white | is_normal | is_normal before | is_white_gaussian | "
        "joint before (and) |"
    )
    print("|---|---|---|---|---|---|---|")
    for label, n, gen in _cases():
        rng = np.random.default_rng(n)
        reps = 500
        k = dict.fromkeys(("w", "z", "zb", "j", "jb"), 0)
        for _ in range(reps):
            x = gen(rng, n)
            r = report_of(x)
            zb = _previous_normality_pvalue(x, r) <= alpha
            k["w"] += not r.is_white
            k["z"] += not r.is_normal
            k["zb"] += zb
            k["j"] += not r.is_white_gaussian
            k["jb"] += (not r.is_white) or zb
        cells = " | ".join(fmt(k[c], reps) for c in ("w", "z", "zb", "j", "jb"))
        print(f"| {label} | {n} | {cells} |")
    print()


def _recording(path: Path, n: int) -> None:
    rng = np.random.default_rng(0)
    frame = pd.DataFrame(
        {
            "time": np.arange(n) / FS,
            "pressure": 60.0 + rng.standard_normal(n),
            "valve": 1e-3,
            "supply": 80.0,
            "residual": rng.standard_normal(n),
        }
    )
    if path.suffix == ".parquet":
        frame.to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False)


def _plain_pandas(path: Path) -> None:
    """The alternative: pandas' own parser, no row-naming checks, no time-step check."""
    if path.suffix == ".parquet":
        frame = pd.read_parquet(path, columns=["time", "residual"])
    else:
        frame = pd.read_csv(path, usecols=["time", "residual"])
    frame["residual"].to_numpy(dtype=np.float64)


def reading(n: int) -> None:
    import tempfile

    print(f"## Reading a recording of {n:.0e} rows (time + residual of 5 columns)\n")
    print(
        "ours = `read_columns(path, ['residual'])`: pandas' parser for all-number columns, "
        "the missing-value, boolean and row-naming rules, time column checked (increasing, "
        "uniform). alternative = "
        "`pd.read_csv(usecols=...)` / `pd.read_parquet(columns=...)` with none of those "
        "checks.\n"
    )
    print("| file | ours [s] | alternative [s] | ratio ours/alt |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for suffix in (".csv", ".parquet"):
            path = Path(tmp) / f"rec{suffix}"
            _recording(path, n)
            ours = best_of(partial(validation.read_columns, path, ["residual"]))
            alt = best_of(partial(_plain_pandas, path))
            print(f"| {suffix} | {ours:.3f} | {alt:.3f} | {ours / alt:.1f} |")
    print()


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
    parser.add_argument("--read-rows", type=int, default=1_000_000, help="rows for the reader")
    args = parser.parse_args()
    warnings.simplefilter("error")
    print(machine_header())
    print(
        f"numpy {np.__version__}, scipy {scipy.__version__}, "
        f"statsmodels {statsmodels.__version__}\n"
    )
    speed(args.n, args.alt_sizes)
    reading(args.read_rows)
    if args.size:
        size()
        power()


if __name__ == "__main__":
    main()
