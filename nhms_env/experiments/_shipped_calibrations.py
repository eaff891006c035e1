"""The default ``nhms reproduce``'s six rig calibrations, shipped with the package (private).

A fresh environment has an empty calibration cache (:mod:`._experiment_cache`), and the six
calibrations of the experiment-like case are 7.8e6 simulated samples through the windowed
GLRT, about 40 s of CPU: the larger part of a first ``nhms reproduce``. Their results ship in
``_data/reproduce_calibrations.pkl.xz``, stored under the cache's own keys
(:func:`._experiment_cache.cache_key`: the stretch's bytes, the detector's parameters, ARL0,
fs, the seed, the design, the source of the ``detectors`` package and the numpy/scipy
versions). A change to any of them, or a platform whose simulation differs in one bit of the
stretch, is a miss, and the run simulates that calibration as before: a shipped result is
read only for exactly the inputs it was computed from.

``python -m nhms_env.experiments._shipped_calibrations`` recomputes the file (after a change
to ``detectors`` or to the experiment-like case, or a new numpy/scipy). The tests check
that the file holds the default run's keys (tests/experiments/test_reproduce_cache.py) and,
slow, that simulating the calibrations again gives the shipped results.
"""

from __future__ import annotations

import functools
import lzma
import pickle
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from ._experiment import ExperimentRun

__all__ = [
    "SHIPPED_FILE",
    "SHIPPED_MODE",
    "SHIPPED_SET_POINTS",
    "SHIPPED_VALVE",
    "compute",
    "default_runs",
    "keys",
    "load",
    "write",
]

#: The shipped calibrations (a dict from cache key to the calibration), lzma-compressed.
SHIPPED_FILE = Path(__file__).parent / "_data" / "reproduce_calibrations.pkl.xz"
#: The operating point the default search chooses (docs/reproduction.md): 1.6 mm, growing.
SHIPPED_VALVE = 1.6e-3
SHIPPED_MODE = "growing"
#: ``reproduce.DEFAULT_SET_POINTS`` (stepped together with the headline rigs; a test checks
#: that they agree: importing ``reproduce`` here would close an import cycle).
SHIPPED_SET_POINTS: tuple[float, ...] = (60.0,)


@functools.cache
def _entries() -> dict[str, Any]:
    try:
        with lzma.open(SHIPPED_FILE, "rb") as f:
            data = pickle.load(f)
    except (OSError, lzma.LZMAError, pickle.UnpicklingError, EOFError, AttributeError,
            ImportError, TypeError):  # fmt: skip
        return {}
    return data if isinstance(data, dict) else {}


def load(key: str) -> Any | None:
    """The shipped calibration stored under ``key``, or None."""
    return _entries().get(key)


def keys() -> frozenset[str]:
    """The keys of the shipped calibrations."""
    return frozenset(_entries())


def default_runs() -> list[ExperimentRun]:
    """The headline rigs of the default ``nhms reproduce`` (seeds 0-5 at the set point that
    the shipped operating point holds), simulated as ``reproduce`` simulates them (with the
    sensitivity set points, which are stepped together with them)."""
    from ._experiment import experiment_case, holding_pressure

    sp = holding_pressure(SHIPPED_VALVE)
    runs = experiment_case([sp, *SHIPPED_SET_POINTS], list(range(6)), mode=SHIPPED_MODE)
    return [r for r in runs if r.set_point == sp]


def compute(runs: Sequence[ExperimentRun] | None = None) -> dict[str, Any]:
    """Simulate the default run's six calibrations: cache key -> calibration.

    ``runs`` are :func:`default_runs`'s, when the caller has simulated them already (the
    tests share one simulation of them); by default they are simulated here.
    """
    from ._experiment_calibration import calibrated_experiment, calibration_keys

    runs = default_runs() if runs is None else list(runs)
    found = calibrated_experiment(runs, mode=SHIPPED_MODE, cache=None)
    names = calibration_keys(runs, mode=SHIPPED_MODE)
    return {k: c.calibration for k, c in zip(names, found, strict=True)}


def write(path: Path = SHIPPED_FILE, data: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Store ``data`` (default: :func:`compute`'s, simulated now) in ``path``; return it."""
    data = compute() if data is None else dict(data)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with lzma.open(tmp, "wb", preset=9) as f:
        pickle.dump(data, f, protocol=pickle.HIGHEST_PROTOCOL)
    tmp.replace(path)
    _entries.cache_clear()
    return data


if __name__ == "__main__":
    for key, cal in write().items():
        print(f"{key[:16]}  h1 = {cal.threshold:.6g}")
    print(f"wrote {SHIPPED_FILE}")
