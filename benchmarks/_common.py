"""What every benchmark script needs: timing, the machine and its load, intervals, ratio rows.

Run the scripts from the repository root as modules (``python -m benchmarks.bench_detectors``),
so that ``benchmarks`` is importable and nothing shadows the packages.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Best:
    """The best (smallest) wall and CPU time, in s, over the repeats, and the last result.

    Unpacks as ``wall, cpu, result = best_of(...)``.
    """

    wall: float
    cpu: float
    result: Any

    def __iter__(self) -> Iterator[Any]:
        return iter((self.wall, self.cpu, self.result))


def best_of(
    fn: Callable[[], Any], repeats: int = 3, setup: Callable[[], Any] | None = None
) -> Best:
    """Time ``fn`` ``repeats`` times (``setup``, untimed, runs before each); keep the best.

    The minimum, not the median: on a shared machine the noise only ever adds time.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    wall, cpu = [], []
    out = None
    for _ in range(repeats):
        if setup is not None:
            setup()
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return Best(min(wall), min(cpu), out)


def uptime() -> str:
    """``uptime``'s line (load averages), or the 1-minute load where ``uptime`` is missing."""
    try:
        return subprocess.run(
            ["uptime"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        return f"load average: {os.getloadavg()[0]:.2f} (uptime unavailable)"


def load() -> str:
    """The 1-minute load average, ``"load 1.23"``, for lines printed between sections."""
    return f"load {os.getloadavg()[0]:.2f}"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine() -> dict[str, str]:
    """Cores, CPU, Python, date and load: the header every benchmark prints."""
    return {
        "cores (nproc)": str(os.cpu_count()),
        "cpu": cpu_model(),
        "python": platform.python_version(),
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "uptime": uptime(),
    }


def machine_header() -> str:
    """:func:`machine` as one ``key: value`` line per entry."""
    return "\n".join(f"{k}: {v}" for k, v in machine().items())


def rate(k: int, n: int, digits: int = 4, confidence: float = 0.95) -> str:
    """``k / n [low, high]`` with the Clopper-Pearson interval."""
    from detectors import clopper_pearson

    lo, hi = clopper_pearson(k, n, confidence)
    return f"{k / n:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def ratio_row(
    name: str, ours: float, alt: float, unit: str, target: float | None = None, width: int = 44
) -> str:
    """One comparison line: ours, the alternative, ``ours / alt`` and the target if any.

    ``unit`` is a rate (higher is better) when a ``target`` is given.
    """
    line = f"{name:<{width}s} ours {ours:10.4g} {unit}  alternative {alt:10.4g} {unit}"
    line += f"  ratio {ours / alt:8.3g}x"
    if target is not None:
        line += f"  target {target:.3g} {unit}: {'met' if ours >= target else 'NOT met'}"
    return line
