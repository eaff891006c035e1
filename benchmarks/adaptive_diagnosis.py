"""Closed loop against open loop: AdaptiveDesignPolicy vs pulsed on paired held-out seeds.

Run from the repository root (about 4 min per cell and policy at 90 per class on a loaded
2-core machine):
      python -m benchmarks.adaptive_diagnosis --per-class 90 --start 8000000 --cells head,late,hard

Cells (all E = 0.006 with ``energy_budget=0.006``, full random mismatch of the headline cell
unless said): ``head`` onset U(0, 0.5) s; ``late`` onset U(0, 0.8) s (the adaptive policy
gets ``latest_onset=0.8``); ``hard`` c_L 20 %, flow gain 10 %, beta 20 %, onset U(0, 0.5) s.
Both policies run the same stratified seeds from ``--start`` (disjoint from the development
seeds 50000+); exact McNemar on the discordant pairs, 95 % Clopper-Pearson intervals.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from benchmarks.active_diagnosis import ONSETS, env_kwargs, mcnemar_table
from detectors import clopper_pearson
from nhms_env import PlantUncertainty
from nhms_env.envs import AdaptiveDesignPolicy, pulsed_at, run_episodes
from nhms_env.envs.design import _stratified_seeds

E = 0.006
HARD = {"cL": 0.2, "flow_gain": 0.1, "beta": 0.2, "pressure_std": 0.2}


def cell_kwargs(cell: str) -> tuple[dict, float]:
    """Env arguments of a cell and the latest onset the adaptive policy must cover (s)."""
    ONSETS.setdefault("U(0, 0.8) s", (0.0, 0.8))
    if cell == "head":
        kw, latest = env_kwargs("all (random)", "random U(0, 0.5) s"), 0.5
    elif cell == "late":
        kw, latest = env_kwargs("all (random)", "U(0, 0.8) s"), 0.8
    elif cell == "hard":
        kw, latest = env_kwargs("all (random)", "random U(0, 0.5) s"), 0.5
        kw["plant_uncertainty"] = PlantUncertainty(std=HARD)
    else:
        raise ValueError(f"unknown cell {cell!r}; choose head, late or hard")
    kw["energy_budget"] = E
    return kw, latest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-class", type=int, default=90)
    ap.add_argument("--start", type=int, default=8_000_000)
    ap.add_argument("--cells", default="head,late,hard")
    ap.add_argument("--out", type=Path, default=Path("out_adaptive"))
    args = ap.parse_args()
    if args.per_class < 1:
        ap.error("--per-class must be >= 1")
    args.out.mkdir(parents=True, exist_ok=True)
    for cell in args.cells.split(","):
        kw, latest = cell_kwargs(cell)
        seeds = _stratified_seeds(kw["fault_sampler"], 1e-3, args.per_class, args.start)
        parts = []
        pols = (
            ("pulsed", pulsed_at(E)),
            ("adaptive", AdaptiveDesignPolicy(E, latest_onset=latest)),
        )
        for name, pol in pols:
            df = run_episodes(kw, pol, seeds).to_frame()
            df["policy"], df["cell"] = name, cell
            parts.append(df)
            n, k = len(df), int(df["correct"].sum())
            lo, hi = clopper_pearson(k, n)
            print(
                f"{cell} {name}: {k}/{n} = {k / n:.3f} [{lo:.3f}, {hi:.3f}], "
                f"max energy {df['energy'].max():.17g}",
                flush=True,
            )
        both = pd.concat(parts, ignore_index=True)
        both.to_csv(args.out / f"episodes_{cell}.csv", index=False)
        print(mcnemar_table(both, "adaptive").to_string(index=False), flush=True)


if __name__ == "__main__":
    main()
