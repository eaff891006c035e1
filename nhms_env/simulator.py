"""Simulation of the NHMS with fault schedules, sensor noise and plant-model mismatch.

Sampling convention: samples at ``t_k = k dt`` for ``k = 0 .. n-1`` with ``n = duration / dt``;
the commands ``u1[k]`` (valve, m) and ``u2[k]`` (supply, bar) are held over ``[t_k, t_k + dt)``
(zero-order hold, as a digital controller applies them); ``y1[k]``, ``y2[k]`` measure the state
at ``t_k``. ``u1``, ``u2`` in a :class:`Trajectory` are the commands as applied to the actuators
(before actuator faults); the valve opening and supply pressure the plant actually saw are
``x_v`` and ``p``.

Sizes are checked before anything is allocated: a run is at most :data:`MAX_DURATION` s, and
a call may allocate at most :data:`MEMORY_LIMIT` bytes (an estimate from the number of
samples; the message gives both).

This module holds the two entry points; the work is in :mod:`nhms_env._sim_inputs` (checks
and preparation), :mod:`nhms_env._batch_args` (per-run arguments), :mod:`nhms_env._runner`
(kernel and sensors), :mod:`nhms_env.trajectory` (results) and :mod:`nhms_env.reference`.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import MappingProxyType
from typing import Any

import numpy as np

from . import _batch_args as _ba
from ._runner import ATOL, RTOL, SimulationError, measure_runs, raise_failure, run_kernel
from ._sim_inputs import (
    BATCH_ARRAYS,
    MAX_DURATION,
    MEMORY_LIMIT,
    SIMULATE_ARRAYS,
    SUPPLY_LIMIT,
    VALVE_LIMIT,
    InputLike,
    Prepared,
    check_memory,
    check_noise,
    check_time,
    fault_mask,
    make_rng,
    prepare,
    prepare_checked,
)
from ._validate import positive_integer
from .faults import Fault
from .measurement import SensorNoise, measure
from .params import NHMSParameters
from .reference import simulate_reference
from .trajectory import SIGNALS, BatchTrajectory, Trajectory, derived, stack_rows
from .uncertainty import PlantDraw, PlantUncertainty, plant_seed

__all__ = [
    "ATOL",
    "MAX_DURATION",
    "MEMORY_LIMIT",
    "RTOL",
    "SIGNALS",
    "SUPPLY_LIMIT",
    "VALVE_LIMIT",
    "BatchTrajectory",
    "SensorNoise",
    "SimulationError",
    "Trajectory",
    "simulate",
    "simulate_batch",
    "simulate_reference",
]

#: The default measurement noise (Sec. V's pressure noise).
_DEFAULT_NOISE = SensorNoise()

SeedLike = int | np.random.Generator | np.random.SeedSequence | None

# Names the envs and benchmarks have imported from this module.
_raise_failure = raise_failure
_run_kernel = run_kernel
_stack_rows = stack_rows
_derived = derived
_Prepared = Prepared


def _prepare(
    duration: float,
    dt: float,
    valve: InputLike,
    supply: InputLike,
    faults: object,
    params: object,
    initial_state: object,
) -> Prepared:
    return prepare(duration, dt, valve, supply, faults, params, initial_state)


def _measure(
    prep: Prepared,
    y: np.ndarray,
    pL: np.ndarray,
    noise: SensorNoise | None,
    rng: np.random.Generator,
    y1: np.ndarray,
    y2: np.ndarray,
) -> None:
    stds = None if noise is None else (noise.position_std, noise.pressure_std)
    measure(prep.t, prep.faults, y, pL, stds, rng, y1, y2)


def _plant(
    uncertainty: object, ss: np.random.SeedSequence | None, prm: NHMSParameters, noise: Any
) -> PlantDraw:
    std = (0.0, 0.0) if noise is None else (noise.pressure_std, noise.position_std)
    if uncertainty is None:
        return PlantDraw(prm, std[0], std[1], MappingProxyType({}))
    unc = PlantUncertainty.parse(uncertainty)
    if ss is None:
        raise ValueError(
            "plant_uncertainty draws the plant from the run's seed: seed must be an int, a "
            "SeedSequence or a Generator made from one"
        )
    return unc.draw(np.random.default_rng(plant_seed(ss)), prm, *std)


def simulate(
    duration: float,
    *,
    dt: float = 1e-3,
    valve: InputLike,
    supply: InputLike = 80.0,
    faults: Sequence[Fault] = (),
    params: NHMSParameters | None = None,
    noise: SensorNoise | None = _DEFAULT_NOISE,
    seed: SeedLike = None,
    initial_state: Sequence[float] | np.ndarray | None = None,
    plant_uncertainty: PlantUncertainty | Any = None,
) -> Trajectory:
    """Simulate the NHMS, Eqs. (1)-(14), with faults and measurement noise.

    Parameters
    ----------
    duration : float
        Length of the run, s; a whole number (>= 2) of samples, at most :data:`MAX_DURATION`.
    dt : float
        Sample interval, s (default 1 ms, the test rig's 1 kHz).
    valve : float, array or callable
        Valve opening command u1, m: a constant, one value per sample, or a function of time
        (called with the array of sample times, or per sample if it only takes scalars).
        Must lie in [-1e-2, 1e-2] m.
    supply : float, array or callable
        Supply pressure command u2, bar, in [0, 1000].
    faults : sequence of Fault
        :class:`LeakageFault`, :class:`FrictionFault`, :class:`SensorFault`,
        :class:`ActuatorFault` or a kind of your own (a :class:`Fault` subclass declaring
        ``target`` and ``mode``, docs/faults.md); overlapping faults compose.
    params : NHMSParameters, optional
        Plant parameters (default Table I; note ``cL = 0``, see
        :meth:`NHMSParameters.with_base_leakage`). With ``plant_uncertainty`` the nominal
        model around which the true plant is drawn.
    noise : SensorNoise or None
        Measurement noise; None gives noise-free measurements.
    seed : int, SeedSequence or Generator, optional
        Seeds the noise (and the plant draw); the same seed gives bit-identical results.
    initial_state : (y, ydot, pL, z), optional
        Default: the rest equilibrium of the inputs (and active faults) at t = 0, z = 0.
    plant_uncertainty : PlantUncertainty, mapping or str, optional
        Anything :meth:`PlantUncertainty.parse` takes (e.g. ``{"cL": 0.1}`` or
        ``"cL=0.1,beta=0.1"``). The true plant (parameters and noise levels) is drawn from
        ``plant_seed`` of the run's SeedSequence, so the noise is the same standard normals
        with and without uncertainty, scaled by the drawn noise levels. The draw is
        ``Trajectory.plant``; ``Trajectory.params`` is the simulated (true) plant.

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError
        On bad input or a simulation too large to allocate (nothing is simulated); the
        message names the argument.
    SimulationError
        If the state diverges or becomes non-finite; names the time and the state.
    """
    h, n = check_time(duration, dt)
    check_memory("simulate", 1, n, SIMULATE_ARRAYS)
    nz = check_noise(noise)
    rng, ss = make_rng(seed)
    nominal = prepare(duration, dt, valve, supply, faults, params, initial_state)
    plant = _plant(plant_uncertainty, ss, nominal.params, nz)
    prep = nominal
    if plant.params is not nominal.params:
        x0 = None if initial_state is None else nominal.x0
        prep = prepare_checked(
            nominal.t, h, nominal.u1, nominal.u2, nominal.faults, plant.params, x0
        )
    states = run_kernel([prep], h, threads=1)
    stds = None if nz is None else (plant.position_std, plant.pressure_std)
    y1, y2 = measure_runs([prep], states, [stds], [rng], threads=1)
    return Trajectory(
        t=prep.t,
        y=states[0, 0],
        v=states[1, 0],
        pL=states[2, 0],
        z=states[3, 0],
        y1=y1[0],
        y2=y2[0],
        u1=prep.u1,
        u2=prep.u2,
        **derived(prep),
        faults=prep.faults,
        fault_mask=fault_mask(prep.faults, prep.t),
        params=prep.params,
        dt=h,
        fault_names=tuple(f.label for f in prep.faults),
        plant=plant,
    )


def simulate_batch(
    duration: float,
    *,
    dt: float = 1e-3,
    valve: InputLike | Sequence[InputLike],
    supply: InputLike | Sequence[InputLike] = 80.0,
    faults: Sequence[Fault] | Sequence[Sequence[Fault]] = (),
    params: NHMSParameters | Sequence[NHMSParameters] | None = None,
    noise: SensorNoise | Sequence[SensorNoise | None] | None = _DEFAULT_NOISE,
    seeds: Sequence[int | np.random.SeedSequence] | np.ndarray | np.random.Generator | None = None,
    n_runs: int | None = None,
    initial_state: Sequence[float] | np.ndarray | None = None,
    plant_uncertainty: PlantUncertainty | Any = None,
    num_threads: int | None = None,
) -> BatchTrajectory:
    """Simulate many independent runs at once (compiled, parallel over runs).

    Every argument may be given once for all runs or as a per-run list: ``valve`` and
    ``supply`` as a list of per-run inputs or a (runs, samples) array, ``faults`` as a list of
    fault lists, ``params`` as a list of :class:`NHMSParameters`, ``noise`` as a list of
    :class:`SensorNoise` (or None), ``initial_state`` as a (runs, 4) array, ``seeds`` as one
    seed per run (or one Generator, whose ``spawn(runs)`` children seed the runs). Run ``i``
    equals ``simulate(..., seed=seeds[i])`` with that run's arguments, bit for bit (with the
    same ``plant_uncertainty``). A flat list of ``n_samples`` numbers is one input per sample
    shared by all runs; give per-run inputs as a (runs, samples) array or a list of per-run
    inputs. Runs that share every argument (the same objects) share one preparation.

    Parameters
    ----------
    n_runs : int, optional
        Number of runs when no argument is per-run (then ``seeds`` must have that length or be
        None, which draws fresh entropy).
    plant_uncertainty : PlantUncertainty, mapping or str, optional
        As in :func:`simulate`: run ``i``'s true plant is drawn around its ``params`` and
        ``noise`` from ``plant_seed`` of run ``i``'s SeedSequence (so seeds must be one int,
        SeedSequence or Generator per run, or a Generator to spawn from, or None).
    num_threads : int, optional
        Threads of the compiled kernel and the noise; default: numba's thread count where its
        threading layer is TBB, else 1 (see :mod:`nhms_env._threads`).

    Returns
    -------
    BatchTrajectory
        Arrays shaped (runs, samples); ``plants[i]`` is run ``i``'s :class:`PlantDraw` (no
        factors without uncertainty), ``params[i]`` its simulated (true) plant.

    Raises
    ------
    ValueError
        On bad input or a batch too large to allocate (checked before anything runs).
    SimulationError
        If a run's state diverges; names the run.
    """
    h, n = check_time(duration, dt)
    args = {
        "valve": valve,
        "supply": supply,
        "faults": faults,
        "params": params,
        "noise": noise,
        "initial_state": initial_state,
    }
    b = _ba.resolve(n, args, seeds, n_runs)
    check_memory("simulate_batch", b.n_runs, n, BATCH_ARRAYS + 2 * _ba.per_run_commands(b))
    if num_threads is not None:
        positive_integer("num_threads", num_threads, "None or a positive int")
    unc = None if plant_uncertainty is None else PlantUncertainty.parse(plant_uncertainty)
    t = np.arange(n) * h
    _ba.check_values(b, t)
    rngs, seed_seqs = _ba.run_rngs(b)  # bad seeds fail before the integration
    plants = _ba.draw_plants(b, unc, seed_seqs)
    preps = _ba.prepare_runs(b, t, h, plants)
    # A shared command is one read-only row broadcast over the runs, not R copies.
    u1 = stack_rows([p.u1 for p in preps], shared="valve" not in b.lists)
    u2 = stack_rows([p.u2 for p in preps], shared="supply" not in b.lists)
    states = run_kernel(preps, h, u1, u2, threads=num_threads)
    stds = _ba.measurement_stds(b, plants)
    y1, y2 = measure_runs(preps, states, stds, rngs, threads=num_threads)
    return BatchTrajectory(
        t=t,
        y=states[0],
        v=states[1],
        pL=states[2],
        z=states[3],
        y1=y1,
        y2=y2,
        u1=u1,
        u2=u2,
        faults=tuple(p.faults for p in preps),
        params=tuple(p.params for p in preps),
        dt=h,
        _preps=tuple(preps),
        plants=tuple(plants),
    )
