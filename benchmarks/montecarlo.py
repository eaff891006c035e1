"""Monte Carlo throughput: 1000 runs of the 20 s paper scenario and 1000 fault-free runs, each
simulated, turned into a residual and run through four detectors (the windowed-GLRT pass that
feeds both the fixed-threshold and the adaptive GLRT, CUSUM, GLR-CUSUM).

Target: <= 60 s per 1000 runs on 2 cores. Run:
``python -m benchmarks.montecarlo [--runs N] [--workers 1 2] [--baseline DIR --repeats R]``.

Plant-model mismatch: ``--plant-uncertainty cL=0.1,flow_gain=0.05 [--valve V]
[--in-control-from training|model] [--out DIR]`` runs the full benchmark (every scenario and
detector) twice on the same seeds, once on the nominal plant and once with each run's plant
drawn, and prints what the mismatch does to the detectors at their nominal thresholds: P_FA
(Clopper-Pearson 95 %), ARL0 (95 %), P_D per fault, each nominal vs mismatched, with the
paired (same noise) discordant runs and McNemar's exact p. ``--compare NOMINAL_DIR
MISMATCH_DIR`` compares two existing ``nhms benchmark --out`` directories instead.

Prints ours against the target and the 1 -> 2 worker speed-up. With ``--baseline DIR`` (a
source tree of another version, e.g. ``git worktree add /tmp/main main``) the same benchmark
runs with both versions in fresh processes, alternately, and the script prints the time
ratio and whether the summary tables agree digit for digit. The machine is shared, so the
load average is printed with the timings (copy the output to benchmarks/results/montecarlo.md).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks._common import machine_header, rate, uptime
from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark
from nhms_env.experiments.scenarios import Scenario, paper_scenario

ROOT = Path(__file__).resolve().parents[1]
DETECTORS = "fixed_threshold_glrt,adaptive_glrt,cusum,glr_cusum"

# Runs in a fresh interpreter with one version's code first on sys.path; the API it uses
# (from_names, BenchmarkConfig(runs, scenarios, detectors, chunk_size), summary_text) is
# common to the versions compared.
_TIMED = f"""
import json, sys, time
from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark
from nhms_env.experiments.scenarios import Scenario, paper_scenario
runs, workers = int(sys.argv[1]), int(sys.argv[2])
warm = BenchmarkConfig.from_names(runs=2, scenarios="leak_step_0.1", detectors={DETECTORS!r})
run_benchmark(warm, workers=1, progress=False)
cfg = BenchmarkConfig(runs=runs, scenarios=(paper_scenario(), Scenario("fault_free")),
                      detectors=BenchmarkConfig.from_names(detectors={DETECTORS!r}).detectors,
                      chunk_size=25)
t0, c0 = time.perf_counter(), time.process_time()
res = run_benchmark(cfg, workers=workers, progress=False)
print(json.dumps({{"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
                  "summary": res.summary_text()}}))
"""


def _config(runs: int) -> BenchmarkConfig:
    return BenchmarkConfig(
        runs=runs,
        scenarios=(paper_scenario(), Scenario("fault_free")),
        detectors=BenchmarkConfig.from_names(detectors=DETECTORS).detectors,
        chunk_size=25,
    )


def _timed(tree: Path, runs: int, workers: int) -> dict[str, object]:
    """Time the benchmark with the code of ``tree`` in a fresh process."""
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as cwd:  # keep the current directory off sys.path
        out = subprocess.run(
            [sys.executable, "-c", _TIMED, str(runs), str(workers)],
            capture_output=True,
            text=True,
            env=env,
            cwd=cwd,
            check=True,
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _compare(baseline: Path, runs: int, workers: int, repeats: int) -> None:
    times: dict[str, list[float]] = {"ours": [], "baseline": []}
    cpu: dict[str, list[float]] = {"ours": [], "baseline": []}
    tables: dict[str, str] = {}
    for i in range(repeats):
        for name, tree in (("ours", ROOT), ("baseline", baseline)):
            print(f"load before {name} #{i + 1}: {uptime()}", flush=True)
            r = _timed(tree, runs, workers)
            times[name].append(float(r["seconds"]))  # type: ignore[arg-type]
            cpu[name].append(float(r["cpu_seconds"]))  # type: ignore[arg-type]
            tables[name] = str(r["summary"])
            print(f"  {name}: {times[name][-1]:.1f} s wall, {cpu[name][-1]:.1f} s CPU", flush=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(
        f"{2 * runs} runs on {workers} worker(s), median of {repeats}: ours {med['ours']:.1f} s, "
        f"baseline {med['baseline']:.1f} s; baseline / ours = {med['baseline'] / med['ours']:.2f}x"
    )
    if workers == 1:
        # in-process: the process's CPU time is the work, whatever else the machine runs
        c = {k: statistics.median(v) for k, v in cpu.items()}
        print(
            f"CPU time, median: ours {c['ours']:.1f} s, baseline {c['baseline']:.1f} s; "
            f"baseline / ours = {c['baseline'] / c['ours']:.2f}x"
        )
    same = tables["ours"] == tables["baseline"]
    print(f"summary tables digit for digit: {'identical' if same else 'DIFFERENT'}")
    if not same:
        for a, b in zip(tables["ours"].splitlines(), tables["baseline"].splitlines(), strict=False):
            if a != b:
                print(f"  ours     {a}\n  baseline {b}")


def _ci(k: int, n: int) -> str:
    return rate(k, n, digits=3)


def _paired(a: pd.Series, b: pd.Series) -> str:
    """Discordant runs (a only / b only) and McNemar's exact p of paired 0/1 outcomes."""
    from statsmodels.stats.contingency_tables import mcnemar

    x, y = a.to_numpy(dtype=bool), b.to_numpy(dtype=bool)
    table = [[int((x & y).sum()), int((x & ~y).sum())], [int((~x & y).sum()), int((~x & ~y).sum())]]
    p = mcnemar(table, exact=True).pvalue if table[0][1] + table[1][0] else 1.0
    return f"{table[0][1]:>3}/{table[1][0]:<3} p={p:.2g}"


def _arl(row: Any) -> str:
    return f"{row.arl_s:.4g} s [{row.ci_low_s:.4g}, {row.ci_high_s:.4g}]"


def compare_plants(nominal: Path, mismatch: Path) -> None:
    """Print what the mismatch does at the nominal thresholds (two ``--out`` directories)."""
    runs = {k: pd.read_csv(d / "runs.csv") for k, d in (("nom", nominal), ("mis", mismatch))}
    arl = {
        k: pd.read_csv(d / "arl.csv").set_index("detector")
        for k, d in (("nom", nominal), ("mis", mismatch))
    }
    for k, d in (("nominal", nominal), ("mismatch", mismatch)):
        print(f"{k}: {(d / 'summary.txt').read_text().splitlines()[1]}")
    key = ["scenario", "run", "detector"]
    both = runs["nom"].merge(runs["mis"], on=key, suffixes=("_nom", "_mis"), validate="1:1")
    ff = both[both.scenario == "fault_free"]
    print(
        "\nIn control (fault-free runs), nominal thresholds; "
        "paired = runs alarmed only nominal / only with mismatch"
    )
    print(
        f"{'detector':<15} {'P_FA nominal':<22} {'P_FA mismatch':<22} {'paired':<16} "
        "ARL0 nominal -> mismatch"
    )
    for det, g in ff.groupby("detector", sort=False):
        n = len(g)
        a, b = g.false_alarm_nom, g.false_alarm_mis
        print(
            f"{det:<15} {_ci(int(a.sum()), n):<22} {_ci(int(b.sum()), n):<22} "
            # str(det): the groupby key's type made mypy try every overload of .loc (4 s)
            f"{_paired(a, b):<16} {_arl(arl['nom'].loc[str(det)])} -> "
            f"{_arl(arl['mis'].loc[str(det)])}"
        )
    print("\nDetection probability at the nominal threshold (P_D nominal -> mismatch, paired)")
    for (sc, name), g in both[both.scenario != "fault_free"].groupby(
        ["scenario", "detector"], sort=False
    ):
        n = len(g)
        a, b = g.delay_s_nom.notna(), g.delay_s_mis.notna()
        print(
            f"{sc!s:<22} {name!s:<15} {_ci(int(a.sum()), n):<22} -> {_ci(int(b.sum()), n):<22} "
            f"{_paired(a, b)}"
        )


def _plant_run(a: argparse.Namespace) -> None:
    from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark

    out = Path(a.out or tempfile.mkdtemp(prefix="nhms_plants_"))
    out.mkdir(parents=True, exist_ok=True)
    dirs = {}
    for name, unc in (("nominal", None), ("mismatch", a.plant_uncertainty)):
        cfg = BenchmarkConfig(
            runs=a.runs, valve=a.valve, plant_uncertainty=unc, in_control_from=a.in_control_from
        )
        print(f"load before {name}: {uptime()}", flush=True)
        t0 = time.perf_counter()
        run_benchmark(cfg, out=out / name, force=True, workers=max(a.workers), progress=False)
        print(
            f"  {name}: {time.perf_counter() - t0:.1f} s on {max(a.workers)} worker(s)", flush=True
        )
        dirs[name] = out / name
    print(f"load after: {uptime()}")
    compare_plants(dirs["nominal"], dirs["mismatch"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--plant-uncertainty", default=None, metavar="NAME=SD,...")
    ap.add_argument("--valve", type=float, default=1.6e-3)
    ap.add_argument("--in-control-from", choices=("training", "model"), default="training")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR")
    ap.add_argument("--compare", type=Path, nargs=2, default=None, metavar="DIR")
    a = ap.parse_args()
    print(machine_header())
    if a.compare is not None:
        compare_plants(*a.compare)
        return
    if a.plant_uncertainty is not None:
        _plant_run(a)
        return
    if a.baseline is not None:
        _compare(a.baseline.resolve(), a.runs, max(a.workers), a.repeats)
        return
    times = {}
    # Warm the numba cache and the process pool imports outside the timing.
    run_benchmark(
        BenchmarkConfig.from_names(runs=2, scenarios="leak_step_0.1", detectors=DETECTORS),
        workers=1,
        progress=False,
    )
    for w in a.workers:
        cfg = _config(a.runs)
        print(f"load before {w} worker(s): {uptime()}")
        t0 = time.perf_counter()
        res = run_benchmark(cfg, workers=w, progress=False)
        times[w] = time.perf_counter() - t0
        n = 2 * a.runs
        print(
            f"workers={w}: {n} runs (paper scenario + fault-free, 20 s each) in "
            f"{times[w]:.1f} s = {1e3 * times[w] / n:.1f} ms/run; per 1000 runs "
            f"{times[w] * 1000 / n:.1f} s (target 60 s)"
        )
    if 1 in times and 2 in times:
        print(f"speed-up 1 -> 2 workers: {times[1] / times[2]:.2f}x")
    print(f"load after: {uptime()}")
    print(res.summary_text())


if __name__ == "__main__":
    main()
