"""Benchmark of ``nhms reproduce``'s first and second run; not part of the test suite.

Run: ``python -m benchmarks.reproduce [--runs 1]``.

Each round runs ``nhms reproduce --out DIR --quiet`` twice in fresh subprocesses: cold (empty
``NUMBA_CACHE_DIR`` and ``NHMS_CACHE_DIR``, as in a fresh environment, the calibrations
shipped with the package included) and warm (the same directories again). It prints wall
time, CPU time (user + sys of the run and its children, from ``getrusage``) and the load
before and after each run: on a shared machine CPU time is the comparable number. Issue 20's
bars: at most 45 s cold and 20 s warm on 2 quiet cores. It also checks that both runs wrote
the same ``results.json`` (but for the two run-dependent keys) and reports the cache hits.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks._common import machine_header

_RUN_DEPENDENT = ("calibration_cache_hits", "elapsed_s_before_writing")


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(out: Path, env: dict[str, str]) -> dict[str, Any]:
    load0 = os.getloadavg()[0]
    cpu0, t0 = _children_cpu(), time.perf_counter()
    exe = Path(sys.executable).with_name("nhms")
    nhms = [str(exe)] if exe.exists() else [sys.executable, "-m", "nhms_env.cli"]
    cmd = [*nhms, "reproduce", "--out", str(out), "--quiet"]
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    data = json.loads((out / "results.json").read_text())
    return {"wall": wall, "cpu": cpu, "load": (load0, os.getloadavg()[0]), "results": data}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1, help="cold/warm pairs (default 1)")
    args = ap.parse_args(argv)
    print(machine_header())
    print("| round | run | wall [s] | CPU [s] | load before-after | calibration cache hits |")
    print("|---|---|---|---|---|---|")
    for k in range(args.runs):
        with tempfile.TemporaryDirectory(prefix="nhms-bench-reproduce-") as tmp:
            root = Path(tmp)
            env = dict(
                os.environ,
                NUMBA_CACHE_DIR=str(root / "numba"),
                NHMS_CACHE_DIR=str(root / "nhms"),
                MPLBACKEND="Agg",
            )
            runs = {name: _run(root / name, env) for name in ("cold", "warm")}
            for name, r in runs.items():
                lo, hi = r["load"]
                hits = r["results"]["calibration_cache_hits"]
                print(
                    f"| {k} | {name} | {r['wall']:.1f} | {r['cpu']:.1f} | {lo:.2f}-{hi:.2f} "
                    f"| {hits} |"
                )
            a, b = (dict(runs[n]["results"]) for n in ("cold", "warm"))
            for key in _RUN_DEPENDENT:
                a.pop(key), b.pop(key)
            print(f"results.json of the two runs identical: {a == b}")


if __name__ == "__main__":
    main()
