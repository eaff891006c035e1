"""Warm import time of each package: lazy ``import X`` against importing what it exports.

Run: ``python -m benchmarks.imports [--repeats 7]`` from the repository root.

Each measurement is a fresh interpreter (the files are in the OS cache after the first, so
"warm") timing ``import X`` with ``time.perf_counter`` inside the child, best of N. The
alternative is the eager ``__init__``: ``import X`` followed by importing every submodule
its ``__all__`` names come from (``X._WHERE``), which is what ``import X`` cost before the
names were loaded on first use. Printed: both times, their ratio, and the heavy libraries
each leaves in ``sys.modules``. Target: ``import X`` <= 0.5 s for every package.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from benchmarks._common import machine_header, ratio_row

PACKAGES = ("detectors", "validation", "nhms_env", "nhms_env.experiments")
TARGET_S = 0.5

#: Libraries that ``import X`` must not load (tests/test_lazy_imports.py asserts the same).
HEAVY = (
    "gymnasium",
    "pandas",
    "scipy.stats",
    "statsmodels",
    "matplotlib",
    "numba",
    "distributed",
    "faultdiagnosistoolbox",
)

_CHILD = """
import importlib, json, sys, time
t0 = time.perf_counter()
package = importlib.import_module({package!r})
if {eager!r}:
    for module in sorted(set(package._WHERE.values())):
        importlib.import_module("." + module, {package!r})
elapsed = time.perf_counter() - t0
heavy = [m for m in {heavy!r} if m in sys.modules]
print(json.dumps({{"seconds": elapsed, "heavy": heavy}}))
"""


def import_time(package: str, eager: bool) -> tuple[float, list[str]]:
    """Seconds to import ``package`` (eagerly: with all its exporting submodules) in a fresh
    interpreter, and the heavy libraries it loaded."""
    code = _CHILD.format(package=package, eager=eager, heavy=HEAVY)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"importing {package} failed:\n{out.stderr[-2000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return float(result["seconds"]), list(result["heavy"])


def best_import_time(package: str, eager: bool, repeats: int) -> tuple[float, list[str]]:
    """The smallest of ``repeats`` fresh-interpreter import times (one untimed warm-up first)."""
    import_time(package, eager)
    runs = [import_time(package, eager) for _ in range(repeats)]
    return min(r[0] for r in runs), runs[-1][1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="fresh interpreters per case")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    print("# Import times (benchmarks/imports.py)")
    print(machine_header())
    print(f"best of {args.repeats} fresh interpreters; ratio = lazy / eager (lower is better)")
    for package in PACKAGES:
        lazy, lazy_heavy = best_import_time(package, False, args.repeats)
        eager, eager_heavy = best_import_time(package, True, args.repeats)
        print(ratio_row(f"import {package} (s)", lazy, eager, "s", width=28))
        verdict = "met" if lazy <= TARGET_S else "NOT met"
        print(f"    target <= {TARGET_S} s: {verdict}; heavy loaded: lazy {lazy_heavy or 'none'}")
        print(f"    eager loads {eager_heavy}")


if __name__ == "__main__":
    main()
