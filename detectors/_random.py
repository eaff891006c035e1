"""Seeds for the calibration routines (private): validated, and split per run.

A Monte Carlo run ``i`` always draws from the ``i``-th child of one
:class:`numpy.random.SeedSequence`, so results do not depend on how runs are batched or
on which worker of a Dask cluster computes them.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def seed_sequence(seed: Any, name: str = "seed") -> np.random.SeedSequence:
    """A SeedSequence from None, a non-negative int, a SeedSequence or a Generator.

    A Generator is advanced by one draw (its state seeds the sequence), so passing the
    same Generator twice gives two different, reproducible streams.
    """
    if seed is None:
        return np.random.SeedSequence()
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, np.random.Generator):
        return np.random.SeedSequence(seed.integers(0, 2**63, size=4).tolist())
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool | np.bool_):
        if seed < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {seed}")
        return np.random.SeedSequence(int(seed))
    raise ValueError(
        f"{name} must be None, a non-negative integer, a numpy SeedSequence or a "
        f"numpy.random.Generator, got {seed!r}"
    )


def generator(seed: Any, name: str = "seed") -> np.random.Generator:
    """A Generator from the same inputs as :func:`seed_sequence` (a Generator is used as is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed_sequence(seed, name))
