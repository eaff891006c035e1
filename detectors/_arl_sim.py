"""Simulated in-control runs of a detector (private): the engine of the ARL calibration.

A *run* starts a fresh copy of the detector (``reset()``), feeds it ``run_length`` samples
of in-control noise in chunks and keeps what every calibration question needs, in memory
independent of the run length:

* the records of the running maximum of the statistic (sample index, value), from which the
  first alarm of *any* threshold follows for a ``threshold_crossing`` detector;
* maxima over consecutive base blocks of :data:`BASE` samples (for the tail fit);
* the first sample whose statistic differs from the first one (the end of a warm-up in
  which the statistic is held constant).

For detectors without ``threshold_crossing`` a run is fed at the threshold under study and
stops at its first alarm. Run ``i`` draws from the ``i``-th child of one SeedSequence, so
the result does not depend on batching or on the Dask workers that compute it.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

#: samples per base block (run lengths are rounded up to a multiple of it)
BASE = 64
#: samples per chunk fed to ``run`` (a multiple of BASE)
CHUNK = 1 << 16


class Noise(Protocol):
    """In-control input: ``start(rng)`` gives a state, ``sample(rng, n, state)`` the next n
    samples and the new state (so that a run is one continuous realisation)."""

    def start(self, rng: np.random.Generator) -> Any:
        """State before the first sample."""
        ...

    def sample(self, rng: np.random.Generator, n: int, state: Any) -> tuple[NDArray, Any]:
        """The next ``n`` samples and the state after them."""
        ...


class WhiteNoise:
    """White standard normal input (the calibration default)."""

    def start(self, rng: np.random.Generator) -> Any:
        return None

    def sample(self, rng: np.random.Generator, n: int, state: Any) -> tuple[NDArray, Any]:
        return rng.standard_normal(n), None

    def __repr__(self) -> str:
        return "WhiteNoise()"


@dataclass(frozen=True)
class RunData:
    """What one threshold-free run keeps (see the module docstring)."""

    record_t: NDArray
    record_v: NDArray
    base_max: NDArray
    first_change: int
    length: int


def with_threshold(detector: Any, name: str, value: float) -> Any:
    """A fresh copy of ``detector`` whose threshold parameter ``name`` is ``value``."""
    if hasattr(detector, "clone"):
        return detector.clone(**{name: value})
    new = copy.deepcopy(detector)
    if hasattr(new, "set_params"):
        new.set_params(**{name: value})
    else:
        setattr(new, name, value)
    return new


def never_alarming(detector: Any, name: str) -> Any:
    """``detector`` with its threshold at ``inf`` (or the largest double if it refuses inf)."""
    try:
        return with_threshold(detector, name, math.inf)
    except ValueError:
        return with_threshold(detector, name, float(np.finfo(float).max))


def _statistic(det: Any, x: NDArray) -> NDArray:
    stat = np.asarray(det.run(x).statistic, dtype=float)
    if stat.shape != x.shape or not np.all(np.isfinite(stat)):
        raise ValueError(
            f"{type(det).__name__}.run must return a finite statistic per sample to be "
            "calibrated by simulation"
        )
    return stat


def run_free(detector: Any, rng: np.random.Generator, length: int, noise: Any) -> RunData:
    """One run of a never-alarming detector (``length`` a multiple of BASE)."""
    det = copy.deepcopy(detector)
    det.reset()
    state = noise.start(rng)
    rec_t: list[NDArray] = []
    rec_v: list[NDArray] = []
    maxima: list[NDArray] = []
    best = -math.inf
    first = -1
    first_value = math.nan
    done = 0
    while done < length:
        n = min(CHUNK, length - done)
        x, state = noise.sample(rng, n, state)
        s = _statistic(det, np.ascontiguousarray(x, dtype=float))
        if done == 0:
            first_value = float(s[0])
        if first < 0:
            moved = np.flatnonzero(s != first_value)
            if moved.size:
                first = done + int(moved[0])
        running = np.maximum(np.maximum.accumulate(s), best)
        previous = np.concatenate(([best], running[:-1]))
        rises = np.flatnonzero(running > previous)
        rec_t.append(done + rises)
        rec_v.append(running[rises])
        best = float(running[-1])
        maxima.append(s.reshape(-1, BASE).max(axis=1))
        done += n
    return RunData(
        np.concatenate(rec_t).astype(np.int64),
        np.concatenate(rec_v),
        np.concatenate(maxima),
        length if first < 0 else first,
        length,
    )


def run_to_alarm(detector: Any, rng: np.random.Generator, length: int, noise: Any) -> int:
    """Run length (samples up to and including the first alarm) or -1 if none in ``length``."""
    det = copy.deepcopy(detector)
    det.reset()
    state = noise.start(rng)
    done = 0
    while done < length:
        n = min(CHUNK, length - done)
        x, state = noise.sample(rng, n, state)
        alarm = np.asarray(det.run(np.ascontiguousarray(x, dtype=float)).alarm, dtype=bool)
        hits = np.flatnonzero(alarm)
        if hits.size:
            return done + int(hits[0]) + 1
        done += n
    return -1


def child(root: np.random.SeedSequence, i: int) -> np.random.SeedSequence:
    """The ``i``-th child of ``root`` (as ``root.spawn`` would make it, without spawning)."""
    return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, i))


def run_batch(
    detector: Any, seeds: list[np.random.SeedSequence], length: int, noise: Any, free: bool
) -> list[Any]:
    """The task shipped to a Dask worker: several runs, each from its own seed."""
    runner = run_free if free else run_to_alarm
    return [runner(detector, np.random.default_rng(s), length, noise) for s in seeds]


def simulate(
    detector: Any,
    root: np.random.SeedSequence,
    n_runs: int,
    length: int,
    noise: Any,
    *,
    free: bool = True,
    client: Any = None,
    first_run: int = 0,
) -> list[Any]:
    """Runs ``first_run .. first_run + n_runs - 1`` of the seed tree ``root``."""
    if length % BASE:
        raise ValueError(f"run length must be a multiple of {BASE} samples, got {length}")
    seeds = [child(root, i) for i in range(first_run, first_run + n_runs)]
    if client is None:
        return run_batch(detector, seeds, length, noise, free)
    n_tasks = min(n_runs, max(1, 4 * _n_workers(client)))
    bounds = np.linspace(0, n_runs, n_tasks + 1).astype(int)
    batches = [seeds[a:b] for a, b in itertools.pairwise(bounds) if b > a]
    futures = client.map(
        run_batch,
        [detector] * len(batches),
        batches,
        [length] * len(batches),
        [noise] * len(batches),
        [free] * len(batches),
        pure=False,
    )
    out: list[Any] = []
    for part in client.gather(futures):
        out.extend(part)
    return out


def _n_workers(client: Any) -> int:
    try:
        return max(1, len(client.scheduler_info().get("workers", {})))
    except Exception:  # a client without scheduler information: one task per run batch
        return 1
