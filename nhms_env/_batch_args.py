"""``simulate_batch``'s arguments: which are per run, how many runs, seeds, plants, and the
preparations that runs sharing every argument share."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from ._schedule import check_faults
from ._sim_inputs import (
    SUPPLY_LIMIT,
    VALVE_LIMIT,
    Prepared,
    check_initial_state,
    check_noise,
    check_params,
    input_array,
    make_rng,
    prepare_checked,
)
from ._validate import positive_integer
from .faults import Fault
from .measurement import SensorNoise
from .params import NHMSParameters
from .uncertainty import PlantDraw, PlantUncertainty, plant_seed

#: The arguments that may be given once for all runs or as a per-run list.
PER_RUN = ("valve", "supply", "faults", "params", "noise", "initial_state")


def _single_input(v: Any, n: int) -> bool:
    if callable(v):
        return True
    # A list mixing constants, arrays and callables is per-run (np.ndim cannot take it).
    if isinstance(v, list | tuple) and any(callable(e) or np.ndim(e) > 0 for e in v):
        return False
    if np.ndim(v) == 0:
        return True
    arr = np.asarray(v, dtype=object)
    return arr.ndim == 1 and arr.size == n and not any(callable(e) or np.ndim(e) for e in arr)


def _single_faults(v: Any) -> bool:
    v = list(v) if v is not None and not isinstance(v, Fault | str | bytes) else v
    return v is None or isinstance(v, Fault | str | bytes) or all(isinstance(f, Fault) for f in v)


def _single_initial_state(v: Any) -> bool:
    if v is None:
        return True
    try:
        nd = np.ndim(v)
    except (TypeError, ValueError):
        return True  # not array-like: check_initial_state names the problem
    if nd == 2:
        return False
    return True


def _single(name: str, v: Any, n: int) -> bool:
    if name in ("valve", "supply"):
        return _single_input(v, n)
    if name == "faults":
        return _single_faults(v)
    if name == "params":
        return v is None or isinstance(v, NHMSParameters) or isinstance(v, str | bytes)
    if name == "noise":
        return v is None or isinstance(v, SensorNoise) or isinstance(v, str | bytes)
    return _single_initial_state(v)


def _as_list(name: str, v: Any) -> list[Any]:
    try:
        return list(v)
    except TypeError:
        raise ValueError(
            f"{name} must be one value for all runs or a list with one per run, got {v!r:.60}"
        ) from None


@dataclass
class BatchArgs:
    """The resolved arguments: ``single`` holds the shared ones, ``lists`` the per-run ones."""

    n_runs: int
    single: dict[str, Any]
    lists: dict[str, list[Any]]
    seeds: list[Any] | None
    spawn_from: np.random.Generator | None

    def pick(self, name: str, i: int) -> Any:
        vals = self.lists.get(name)
        return self.single[name] if vals is None else vals[i]


def _seed_list(seeds: Any) -> tuple[list[Any] | None, np.random.Generator | None]:
    if isinstance(seeds, np.random.Generator):
        return None, seeds
    if seeds is None:
        return None, None
    if isinstance(seeds, str | bytes) or np.ndim(seeds) == 0:
        raise ValueError(
            "seeds must be a sequence with one seed per run, a Generator (whose spawn() seeds "
            f"the runs) or None, got {seeds!r:.40}"
        )
    return list(np.atleast_1d(np.asarray(seeds, dtype=object))), None


def resolve(n: int, args: dict[str, Any], seeds: Any, n_runs: Any) -> BatchArgs:
    """Split ``args`` (the :data:`PER_RUN` arguments) into shared and per-run, and count runs."""
    lists = {k: _as_list(k, v) for k, v in args.items() if not _single(k, v, n)}
    single = {k: v for k, v in args.items() if k not in lists}
    seed_list, spawn_from = _seed_list(seeds)
    sizes = {k: len(v) for k, v in lists.items()}
    if seed_list is not None:
        sizes["seeds"] = len(seed_list)
    if n_runs is not None:
        sizes["n_runs"] = positive_integer("n_runs", n_runs)
    if not sizes:
        raise ValueError("simulate_batch needs n_runs, seeds or a per-run argument list")
    if len(set(sizes.values())) != 1:
        raise ValueError(f"per-run arguments disagree on the number of runs: {sizes}")
    R = next(iter(sizes.values()))
    if R < 1:
        raise ValueError(f"simulate_batch needs at least one run (n_runs or seeds), got {sizes}")
    return BatchArgs(R, single, lists, seed_list, spawn_from)


def run_rngs(
    b: BatchArgs,
) -> tuple[list[np.random.Generator], list[np.random.SeedSequence | None]]:
    """Each run's noise Generator and the SeedSequence it came from."""
    if b.spawn_from is not None:
        seeds: list[Any] = list(b.spawn_from.spawn(b.n_runs))  # independent children
    elif b.seeds is None:
        seeds = list(np.random.SeedSequence().spawn(b.n_runs))
    else:
        seeds = b.seeds
    pairs = [make_rng(sd, f" (seeds[{i}])") for i, sd in enumerate(seeds)]
    return [g for g, _ in pairs], [s for _, s in pairs]


def _check_one(name: str, value: Any, t: np.ndarray, label: str) -> Any:
    """``value`` of argument ``name`` checked and converted (``label`` names it in errors)."""
    if name == "valve":
        return input_array(label, value, t, -VALVE_LIMIT, VALVE_LIMIT, "m")
    if name == "supply":
        return input_array(label, value, t, 0.0, SUPPLY_LIMIT, "bar")
    if name == "faults":
        return check_faults(value)
    if name == "params":
        return check_params(value, label)
    if name == "noise":
        return check_noise(value, label)
    return check_initial_state(value, label)


def check_values(b: BatchArgs, t: np.ndarray) -> None:
    """Check every argument once: a shared one once (a shared callable is called once, so
    every run gets the same command row), a per-run list entry by entry (distinct objects
    once; the message names the run)."""
    for name in PER_RUN:
        if name in b.single:
            b.single[name] = _check_one(name, b.single[name], t, name)
        else:
            seen: dict[int, Any] = {}
            out = []
            for i, v in enumerate(b.lists[name]):
                if id(v) not in seen:
                    try:
                        seen[id(v)] = _check_one(name, v, t, name)
                    except ValueError as exc:
                        raise ValueError(f"{exc} (in {name}[{i}], run {i})") from None
                out.append(seen[id(v)])
            b.lists[name] = out


def _nominal_draw(params: NHMSParameters, noise: SensorNoise | None) -> PlantDraw:
    stds = (0.0, 0.0) if noise is None else (noise.pressure_std, noise.position_std)
    return PlantDraw(params, stds[0], stds[1], MappingProxyType({}))


def draw_plants(
    b: BatchArgs,
    uncertainty: PlantUncertainty | None,
    seed_seqs: Sequence[np.random.SeedSequence | None],
) -> list[PlantDraw]:
    """Each run's true plant: drawn from ``plant_seed`` of its SeedSequence, or nominal."""
    if uncertainty is None:
        cache: dict[tuple[int, int], PlantDraw] = {}
        out = []
        for i in range(b.n_runs):
            prm, nz = b.pick("params", i), b.pick("noise", i)
            key = (id(prm), id(nz))
            if key not in cache:
                cache[key] = _nominal_draw(prm, nz)
            out.append(cache[key])
        return out
    if any(s is None for s in seed_seqs) or len({id(s) for s in seed_seqs}) < len(seed_seqs):
        raise ValueError(
            "plant_uncertainty draws each run's plant from the run's own seed: seeds must give "
            "one int, SeedSequence or Generator (made from a SeedSequence) per run, not one "
            "Generator shared by several runs"
        )
    draws = []
    for i, ss in enumerate(seed_seqs):
        nz = b.pick("noise", i)
        nominal = _nominal_draw(b.pick("params", i), nz)
        rng = np.random.default_rng(plant_seed(ss))  # type: ignore[arg-type]
        draws.append(
            uncertainty.draw(rng, nominal.params, nominal.pressure_std, nominal.position_std)
        )
    return draws


def prepare_runs(
    b: BatchArgs, t: np.ndarray, dt: float, plants: Sequence[PlantDraw]
) -> list[Prepared]:
    """One preparation per distinct combination of arguments (runs share it)."""
    prepared: dict[tuple[int, ...], Prepared] = {}
    preps = []
    for i in range(b.n_runs):
        prm = plants[i].params
        picked = [b.pick(k, i) for k in ("valve", "supply", "faults", "initial_state")]
        key = (*(id(v) for v in picked), id(prm))
        if key not in prepared:
            u1, u2, fl, x0 = picked
            prepared[key] = prepare_checked(t, dt, u1, u2, fl, prm, x0)
        preps.append(prepared[key])
    return preps


def measurement_stds(b: BatchArgs, plants: Sequence[PlantDraw]) -> list[tuple[float, float] | None]:
    """Each run's (position [m], pressure [bar]) noise sd, None for noise-free runs."""
    return [
        None if b.pick("noise", i) is None else (d.position_std, d.pressure_std)
        for i, d in enumerate(plants)
    ]


def per_run_commands(b: BatchArgs) -> int:
    """How many command rows each run owns (0-2; a shared command is one broadcast row)."""
    return sum(name in b.lists for name in ("valve", "supply"))
