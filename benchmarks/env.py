"""Throughput of NHMS-v0 (ours vs gymnasium.vector.SyncVectorEnv) and of NHMSActiveDiagnosis-v0.

Run:  python -m benchmarks.env [--steps 20000] [--vec-steps 400] [--num-envs 256]
      python -m benchmarks.env --active-only   (the active env against NHMS-v0, same run)

Measures env.step through gymnasium.make (TimeLimit, OrderEnforcing, PassiveEnvChecker
included) and the native vector env (vectorization_mode="vector_entry_point") beside
SyncVectorEnv over the same env. Times are best-of-3 wall clock (time.perf_counter) of the
steps alone, the reset before each repeat untimed and reported on its own; one more row times
2400 steps at the registered episode length (2000), so the NEXT_STEP autoresets it implies
are inside the timed steps. The machine is shared, so `uptime` is printed before and after.
Actions are a smooth two-tone perturbation (a realistic diagnosis input) and, for the single
env, also zero (plant at rest).

Active env (issue 18): NHMSActiveDiagnosis-v0 in the benchmark's headline cell (full plant
mismatch c_L 10 %, flow gain 5 %, beta 10 %, pressure noise 20 %; onset U(0, 0.5) s; a
1000-step episode, so the isolator's re-linearisations at samples 100-900 and at each
detection are inside the timed steps) under a small two-tone perturbation, through
gymnasium.make and as the native vector env, each next to NHMS-v0 measured in the same run;
the ratios are the targets (>= 0.25x single, >= 0.1x vector).

Busy machine: the native vector env's default threads against one thread, on a quiet machine
and beside a competing OpenMP process that the benchmark starts and stops itself
(benchmarks/_load.py), each case in a fresh interpreter; the alternative is numba's GNU OpenMP
layer on 2 threads. nhms's default must never be slower than one thread, loaded or not.
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np

import nhms_env  # noqa: F401  (registers the envs)
from benchmarks import _load
from benchmarks._common import best_of, machine_header, uptime

TARGET_SINGLE = 2e4
TARGET_VECTOR = 2e6
#: issue 18: the active env's throughput against NHMS-v0's in the same run
TARGET_ACTIVE_SINGLE = 0.25
TARGET_ACTIVE_VECTOR = 0.1
ACTIVE_CELL: dict[str, Any] = {
    "plant_uncertainty": {"cL": 0.1, "flow_gain": 0.05, "beta": 0.1, "pressure_std": 0.2},
}


_CHILD = """
import json, time
import numpy as np, gymnasium as gym
import nhms_env
from nhms_env import _threads
n, steps, threads = {n}, {steps}, {threads!r}
venv = gym.make_vec("nhms_env/NHMS-v0", num_envs=n, vectorization_mode="vector_entry_point",
                    max_episode_steps=10**9, num_threads=threads)
k = np.arange(steps)[:, None] * 1e-3
a = np.concatenate([np.sin(2 * np.pi * 3 * k), np.sin(2 * np.pi * 2 * k + 1.0)], axis=1)
acts = np.repeat(a[:, None, :], n, axis=1)
venv.reset(seed=0)
for x in acts[:20]:
    venv.step(x)
best = float("inf")
for _ in range(3):
    venv.reset(seed=0)
    t0 = time.perf_counter()
    for x in acts:
        venv.step(x)
    best = min(best, time.perf_counter() - t0)
print(json.dumps({{"rate": n * steps / best, "layer": _threads.threading_layer(),
                  "threads": _threads.resolve_threads(threads)}}))
"""


def busy_machine(n: int, steps: int) -> None:
    """Print the default-vs-one-thread table, quiet and beside a competing OpenMP process."""
    busy = _load.busy_machine(lambda threads: _CHILD.format(n=n, steps=steps, threads=threads))
    for load, line in busy.loads.items():
        print(f"uptime ({load}): {line}")
    print()
    print(f"Busy machine: native vector x{n}, {steps} steps, best of 3 (fresh process per case)")
    print()
    print("\n".join(_load.busy_table(busy, "env-steps/s", ",.0f")))


def actions(steps: int, n: int | None) -> np.ndarray:
    k = np.arange(steps)[:, None] * 1e-3
    a = np.concatenate([np.sin(2 * np.pi * 3 * k), np.sin(2 * np.pi * 2 * k + 1.0)], axis=1)
    return a if n is None else np.repeat(a[:, None, :], n, axis=1)


def single(steps: int, zero: bool) -> float:
    env = gym.make("nhms_env/NHMS-v0", horizon=None)
    acts = np.zeros((steps, 2)) if zero else actions(steps, None)
    env.reset(seed=0)
    for a in acts[:200]:
        env.step(a)

    def run() -> None:
        for a in acts:
            env.step(a)

    return steps / best_of(run, setup=lambda: env.reset(seed=0)).wall


def vector(
    mode: str, n: int, steps: int, num_threads: int | None = 1, episode: int = 10**9
) -> tuple[float, float]:
    """(env-steps/s of ``step`` alone, seconds per full ``reset`` of the n sub-envs).

    With ``episode`` shorter than ``steps`` the timed steps include the autoresets that the
    episode length implies (NEXT_STEP: inside ``step``).
    """
    kw: dict[str, Any] = {"num_threads": num_threads} if mode == "vector_entry_point" else {}
    venv = gym.make_vec(
        "nhms_env/NHMS-v0", num_envs=n, vectorization_mode=mode, max_episode_steps=episode, **kw
    )
    acts = actions(steps, n)
    venv.reset(seed=0)
    for a in acts[:20]:
        venv.step(a)

    def run() -> None:
        for a in acts:
            venv.step(a)

    rate = n * steps / best_of(run, setup=lambda: venv.reset(seed=0)).wall
    t_reset = best_of(lambda: venv.reset(seed=0)).wall
    venv.close()
    return rate, t_reset


def _active_kwargs() -> dict[str, Any]:
    from nhms_env import FaultSampler

    return {**ACTIVE_CELL, "fault_sampler": FaultSampler(onset=(0.0, 0.5))}


def active_single(steps: int = 1000) -> float:
    """Steps/s of gym.make("nhms_env/NHMSActiveDiagnosis-v0") over one episode of ``steps``."""
    env = gym.make("nhms_env/NHMSActiveDiagnosis-v0", horizon=steps, **_active_kwargs())
    acts = 0.1 * actions(steps, None)
    env.reset(seed=0)
    for a in acts[:50]:
        env.step(a)

    def run() -> None:
        for a in acts:
            env.step(a)

    return steps / best_of(run, setup=lambda: env.reset(seed=0)).wall


def active_vector(n: int, steps: int, num_threads: int | None) -> float:
    """Env-steps/s of the active native vector env (``steps`` of 1000-step episodes)."""
    venv = gym.make_vec(
        "nhms_env/NHMSActiveDiagnosis-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        num_threads=num_threads,
        **_active_kwargs(),
    )
    acts = 0.1 * actions(steps, n)
    venv.reset(seed=0)
    for a in acts[:20]:
        venv.step(a)

    def run() -> None:
        for a in acts:
            venv.step(a)

    rate = n * steps / best_of(run, repeats=2, setup=lambda: venv.reset(seed=0)).wall
    venv.close()
    return rate


def active_rows(n: int, steps: int, vec_steps: int) -> None:
    """The active env against NHMS-v0, measured in the same run, with the ratios."""
    print(f"uptime before: {uptime()}")
    base_single = single(steps, False)
    act_single = active_single()
    base_vec, _ = vector("vector_entry_point", n, 400, None)
    act_vec = active_vector(n, vec_steps, None)
    print(f"uptime after:  {uptime()}")
    rows = [
        ("gym.make, single env", base_single, act_single, TARGET_ACTIVE_SINGLE),
        (f"native vector x{n}, numba's threads", base_vec, act_vec, TARGET_ACTIVE_VECTOR),
    ]
    print()
    print("| what | NHMS-v0 (env-)steps/s | NHMSActiveDiagnosis-v0 | ratio | target | meets |")
    print("|---|---:|---:|---:|---:|---|")
    for name, base, act, target in rows:
        ok = "yes" if act / base >= target else "no"
        print(f"| {name} | {base:,.0f} | {act:,.0f} | {act / base:.4f}x | {target}x | {ok} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="single-env steps per repeat")
    ap.add_argument("--vec-steps", type=int, default=400, help="vector steps per repeat")
    ap.add_argument("--sync-steps", type=int, default=40, help="SyncVectorEnv steps per repeat")
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--busy-steps", type=int, default=400, help="steps per busy-machine case")
    ap.add_argument(
        "--busy-only", action="store_true", help="only the busy-machine (threads) table"
    )
    ap.add_argument(
        "--active-only", action="store_true", help="only the active env against NHMS-v0"
    )
    ap.add_argument(
        "--active-vec-steps", type=int, default=200, help="active vector steps per repeat"
    )
    args = ap.parse_args()
    if args.busy_only:
        busy_machine(args.num_envs, args.busy_steps)
        return
    if args.active_only:
        print(machine_header())
        active_rows(args.num_envs, args.steps, args.active_vec_steps)
        return
    print(machine_header())
    print(f"numpy {np.__version__}, gymnasium {gym.__version__}")
    n = args.num_envs
    s_zero = single(args.steps, True)
    s_pert = single(args.steps, False)
    sync_rate, sync_reset = vector("sync", n, args.sync_steps)
    vec1, reset1 = vector("vector_entry_point", n, args.vec_steps, 1)
    vecn, resetn = vector("vector_entry_point", n, args.vec_steps, None)
    # the registered episode length (2000 steps), so one autoreset of every sub-env is timed
    veca, _ = vector("vector_entry_point", n, 2400, None, episode=2000)
    print(f"uptime after:  {uptime()}")
    rows = [
        ("gym.make NHMS-v0, plant at rest (zero action)", s_zero, TARGET_SINGLE, None),
        ("gym.make NHMS-v0, two-tone perturbation", s_pert, TARGET_SINGLE, None),
        (f"SyncVectorEnv x{n} (same env)", sync_rate, None, None),
        (f"native vector x{n}, 1 numba thread", vec1, TARGET_VECTOR, vec1 / sync_rate),
        (f"native vector x{n}, all numba threads", vecn, TARGET_VECTOR, vecn / sync_rate),
        (
            f"native vector x{n}, all threads, 2400 steps incl. autoreset (episodes of 2000)",
            veca,
            TARGET_VECTOR,
            veca / sync_rate,
        ),
    ]
    print()
    print("| what | env-steps/s | target | meets | vs SyncVectorEnv |")
    print("|---|---:|---:|---|---:|")
    for name, rate, target, ratio in rows:
        t = "" if target is None else f"{target:.0e}"
        ok = "" if target is None else ("yes" if rate >= target else "no")
        r = "" if ratio is None else f"{ratio:.1f}x"
        print(f"| {name} | {rate:,.0f} | {t} | {ok} | {r} |")
    print()
    print(
        f"reset of all {n} sub-envs (untimed above): SyncVectorEnv {sync_reset * 1e3:.1f} ms, "
        f"native 1 thread {reset1 * 1e3:.1f} ms, all threads {resetn * 1e3:.1f} ms "
        f"({resetn / n * 1e6:.0f} us per sub-env)"
    )
    print()
    active_rows(n, args.steps, args.active_vec_steps)
    print()
    busy_machine(n, args.busy_steps)


if __name__ == "__main__":
    main()
