"""Monte Carlo throughput: 1000 runs of the 20 s paper scenario, each simulated, turned into a
residual and run through three detectors (the GLRT pass that feeds both the fixed-threshold and
the adaptive GLRT, CUSUM, GLR-CUSUM), with 1 and 2 local workers.

Target (issue 6): <= 60 s on 2 cores. Run: ``python benchmarks/montecarlo.py [--runs N]``.
Prints ours against the target and the 1 -> 2 worker speed-up; the machine is shared, so the
load average is printed with the timings (copy the output to benchmarks/results/montecarlo.md).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import time

# benchmarks/detectors.py would shadow the detectors package when run as a script.
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(__file__)]

from nhms_env.experiments.montecarlo import BenchmarkConfig, run_benchmark  # noqa: E402
from nhms_env.experiments.scenarios import paper_scenario  # noqa: E402


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "uptime unavailable"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    a = ap.parse_args()
    from nhms_env.experiments.scenarios import Scenario

    scen = (paper_scenario(), Scenario("fault_free"))
    print(
        f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, "
        f"python {platform.python_version()}"
    )
    print(f"date: {datetime.datetime.now().isoformat(timespec='seconds')}")
    times = {}
    # Warm the numba cache and the process pool imports outside the timing.
    run_benchmark(
        BenchmarkConfig.from_names(
            runs=2, scenarios="leak_step_0.1", detectors="glrt_adaptive,cusum,glr_cusum"
        ),
        workers=1,
        progress=False,
    )
    for w in a.workers:
        # The paper scenario and a fault-free set of the same size (P_FA needs it); the
        # per-1000-runs time is the total divided by the number of runs.
        cfg = BenchmarkConfig(
            runs=a.runs,
            scenarios=scen,
            detectors=BenchmarkConfig.from_names(
                detectors="glrt_fixed,glrt_adaptive,cusum,glr_cusum"
            ).detectors,
            chunk_size=25,
        )
        print(f"load before {w} worker(s): {_uptime()}")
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
    print(f"load after: {_uptime()}")
    print(res.summary_text())


if __name__ == "__main__":
    main()
