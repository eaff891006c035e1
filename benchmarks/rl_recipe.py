"""The RL recipe (issue 18, part 3): PPO within the energy budget, paired against random and pulsed.

Run from the repository root (needs the optional extra ``nhms[rl]``):
      python -m benchmarks.rl_recipe --out out_rl                       (the recorded run)
      python -m benchmarks.rl_recipe --timesteps 640 --residual-timesteps 640 --per-class 1 \
          --out out_rl_quick                                             (a smoke run)

Headline cell of benchmarks/active_diagnosis.py: full plant-model mismatch, onset U(0, 0.5) s,
E = 0.006 (mean 0.5 ||a||^2 per step), the env's ``energy_budget`` enforced in every episode.
Trains ``nhms_env.envs.sb3.train_recipe`` (PPO on the pulse schedule: a decision every
``--interval`` steps; training episodes from seeds >= 2**30), optionally the residual recipe
(``residual_at=0.6``: corrections to the pulsed schedule, starting at zero) and the PPO of
``train_ppo`` (raw valve/supply commands every step, same budget), then runs the recipe
(deterministic and stochastic), the others (``--control``: the schedule at PPO's
initialisation, learning rate 0), random and pulsed on the same held-out stratified
seeds (``--per-class`` of each of the 7 classes from ``--seed``): accuracies with 95 %
Clopper-Pearson intervals, exact McNemar counts on the paired episodes, the energy of every
episode. Writes episodes.csv and results.md to --out and prints the tables.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import pandas as pd
import torch
from statsmodels.stats.contingency_tables import mcnemar

from benchmarks._common import uptime
from benchmarks.active_diagnosis import HEAD, env_kwargs
from detectors import clopper_pearson
from nhms_env.envs import make_policy, stratified_seeds
from nhms_env.envs.evaluation import run_episodes


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timesteps", type=int, default=40_000, help="recipe decisions to train")
    ap.add_argument(
        "--residual-timesteps", type=int, default=0, help="residual recipe decisions (0: skip)"
    )
    ap.add_argument(
        "--raw-timesteps", type=int, default=0, help="PPO on raw commands, env steps (0: skip)"
    )
    ap.add_argument(
        "--control",
        action="store_true",
        help="also the schedule at PPO's initialisation (lr 0): what the structure gives alone",
    )
    ap.add_argument("--energy", type=float, default=0.006)
    ap.add_argument("--num-envs", type=int, default=32)
    ap.add_argument("--interval", type=int, default=100)
    ap.add_argument("--algorithm", choices=("ppo", "sac"), default="ppo")
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--per-class", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0, help="first held-out seed tried")
    ap.add_argument("--out", type=Path, default=Path("out_rl_recipe"))
    args = ap.parse_args()
    if args.timesteps < 1 or args.per_class < 1:
        ap.error("--timesteps and --per-class must be >= 1")
    if args.residual_timesteps < 0 or args.raw_timesteps < 0:
        ap.error("--residual-timesteps and --raw-timesteps must be >= 0")
    if not args.energy > 0:
        ap.error("--energy must be > 0")
    return args


def table(df: pd.DataFrame) -> str:
    rows = [
        "| policy | accuracy | 95 % CI | energy mean | energy max | episodes |",
        "|---|---|---|---|---|---|",
    ]
    for name, g in df.groupby("policy", sort=False):
        n, k = len(g), int(g["correct"].sum())
        lo, hi = clopper_pearson(k, n)
        rows.append(
            f"| {name} | {k / n:.3f} | [{lo:.3f}, {hi:.3f}] | {g['energy'].mean():.5f} | "
            f"{g['energy'].max():.6f} | {n} |"
        )
    return "\n".join(rows)


def pairs(df: pd.DataFrame, refs: tuple[str, ...] = ("random", "pulsed")) -> str:
    rows = [
        "| policy | vs | policy only right | other only right | exact McNemar p |",
        "|---|---|---|---|---|",
    ]
    for name, g in df.groupby("policy", sort=False):
        a = g.set_index("seed")["correct"]
        for ref in refs:
            if name in refs and refs.index(name) <= refs.index(ref):
                continue
            b = df[df["policy"] == ref].set_index("seed")["correct"].reindex(a.index)
            only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
            t = [[int((a & b).sum()), only_a], [only_b, int((~a & ~b).sum())]]
            p = mcnemar(t, exact=True).pvalue
            rows.append(f"| {name} | {ref} | {only_a} | {only_b} | {p:.3g} |")
    return "\n".join(rows)


def _train(label: str, notes: list[str], fn: Any) -> Any:
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    notes.append(
        f"{label}: {time.perf_counter() - t:.0f} s wall, {time.process_time() - c:.0f} s CPU; "
        f"then {uptime()}"
    )
    print(notes[-1], flush=True)
    return out


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    from nhms_env.envs.sb3 import SB3Policy, train_ppo, train_recipe

    args.out.mkdir(parents=True, exist_ok=True)
    kw = env_kwargs(*HEAD)
    e = args.energy
    notes = [f"start: {uptime()}"]
    t0 = time.perf_counter()
    common = {
        "energy": e,
        "seed": args.train_seed,
        "num_envs": args.num_envs,
        "interval": args.interval,
        "algorithm": args.algorithm,
    }
    steps = f"{args.algorithm}, {args.num_envs} envs, decision every {args.interval} steps"
    rl = _train(
        f"recipe ({steps}; {args.timesteps} decisions = {args.timesteps * args.interval} "
        "env steps)",
        notes,
        lambda: train_recipe(kw, total_timesteps=args.timesteps, **common),
    )
    rl.model.save(args.out / "recipe_model.zip")
    policies: list[tuple[str, Any]] = [("rl-recipe", rl)]
    stoch = type(rl)(rl.model, horizon=rl.horizon, deterministic=False, **rl.config)
    policies.append(("rl-recipe (stochastic)", stoch))
    if args.residual_timesteps:
        res = _train(
            f"residual recipe on pulsed ({steps}; {args.residual_timesteps} decisions)",
            notes,
            lambda: train_recipe(
                kw, total_timesteps=args.residual_timesteps, residual_at=0.6, **common
            ),
        )
        res.model.save(args.out / "residual_model.zip")
        policies.append(("rl-residual on pulsed", res))
    if args.raw_timesteps:
        raw = _train(
            f"PPO on raw commands (train_ppo, {args.raw_timesteps} env steps)",
            notes,
            lambda: train_ppo(
                kw | {"energy_budget": e}, total_timesteps=args.raw_timesteps, seed=args.train_seed
            ),
        )
        policies.append(("ppo-raw-actions", SB3Policy(raw, energy=e)))
    if args.control:
        lr0 = {"learning_rate": 0.0}
        init = train_recipe(kw, total_timesteps=1, algorithm_kwargs=lr0, **common)
        drawn = type(init)(init.model, horizon=init.horizon, deterministic=False, **init.config)
        policies += [
            ("schedule at init (lr 0)", init),
            ("schedule at init (lr 0, stochastic)", drawn),
        ]
    policies += [(n, make_policy(n, energy=e)) for n in ("random", "pulsed")]
    seeds = stratified_seeds(kw["fault_sampler"], args.per_class, args.seed)
    frames = []
    for name, pol in policies:
        ekw = kw | {"energy_budget": e, "normalize_obs": name == "ppo-raw-actions"}
        d = run_episodes(ekw, pol, seeds, name=name).to_frame()
        d["policy"] = name
        frames.append(d)
        print(f"{name}: accuracy {d['correct'].mean():.3f}", flush=True)
    df = pd.concat(frames, ignore_index=True)
    df.to_csv(args.out / "episodes.csv", index=False)
    notes.append(f"end: {uptime()}; total {time.perf_counter() - t0:.0f} s")
    text = "\n\n".join(["\n".join(notes), table(df), pairs(df)]) + "\n"
    (args.out / "results.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
